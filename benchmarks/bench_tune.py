"""``flexsat tune`` on the examples: seconds to a feasible design, candidates, final objective.

Each case is tuned by :func:`flexsat.tune.tune` with its budget (default 120 s) and seed 0,
beside the one-pass design of its ``[design]`` (the requirements it fails):

- ``eosat``: examples/eosat.toml as shipped (its ``[requirements]`` and ``[tune]``);
- ``minisat``: examples/minisat.toml plus its ``[design]`` step requirements as
  ``[requirements]`` (on the configured 0.1 rad step), mu RS < 1 and a disk margin >= 0.5 at
  the wheels;
- ``paper``: examples/paper.toml, its Table 4 eigenvalues kept within 2 % (``[tune]
  eigenvalue_tolerance = 0.02``) and its Table 3 decoupling rules kept, none of the tuned
  design's couplings above the one-pass design's largest (``decoupling = "keep"``), with mu
  RS < 1, a disk margin >= 0.5 at the wheels and the panel damping kept;
  the case also reports the tuned eigenvalues' largest relative distance from Table 4 and the
  largest EA Table 3 coupling, tuned beside one-pass.

    python benchmarks/bench_tune.py [--budget S] [--cases eosat minisat paper] [--json]

``--json`` prints one document ``{"cases": {NAME: {"feasible", "seconds",
"seconds_to_feasible", "candidates", "objective", "one_pass_failures": [...]}}}`` (paper adds
``"table4_distance"`` and ``"table3_coupling": {"one_pass", "tuned"}``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from flexsat import study as studies
from flexsat.design import design
from flexsat.tune import tune

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

EXTRA = {
    "eosat": "",
    "minisat": """
[requirements]
roll = { settling_time = 100.0, overshoot = 0.05 }
pitch = { settling_time = 120.0, overshoot = 0.05 }
yaw = { settling_time = 80.0, overshoot = 0.05 }
max_mu_rs = 1.0
min_disk_margin = 0.5
disk_margin_location = "input"
""",
    "paper": """
[requirements]
max_mu_rs = 1.0
min_disk_margin = 0.5
disk_margin_location = "input"
min_damping = "keep"

[tune]
eigenvalue_tolerance = 0.02
decoupling = "keep"
""",
}


def _case(name: str, folder: Path, budget: float) -> dict:
    config = folder / f"{name}.toml"
    config.write_text((EXAMPLES / f"{name}.toml").read_text() + EXTRA[name])
    loaded = studies.load(config)
    result = tune(loaded, budget=budget, seed=0, progress_mode="silent")
    one_pass = result.one_pass
    out = {
        "feasible": result.feasible,
        "seconds": result.seconds,
        "seconds_to_feasible": result.seconds_to_feasible,
        "candidates": len(result.candidates),
        "objective": result.best.objective,
        "one_pass_failures": [r.name for r in one_pass.verdict.failed]
        if one_pass.verdict is not None
        else [one_pass.error],
        "blocking": [r.name for r in result.blocking],
    }
    if name == "paper":
        table4 = loaded.design.eigenvalues
        tuned = result.design_options.eigenvalues
        out["table4_distance"] = max(
            abs(complex(tuned[a]) - complex(table4[a])) / abs(complex(table4[a])) for a in table4
        )
        sc = loaded.spacecraft
        out["table3_coupling"] = {
            key: float(max(c.ea for c in design(sc, options, pole_placement=False).decoupling))
            for key, options in (("one_pass", loaded.design), ("tuned", result.design_options))
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=120.0, help="seconds per case")
    parser.add_argument("--cases", nargs="+", default=["paper", "minisat", "eosat"])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cases = {}
    with tempfile.TemporaryDirectory() as folder:
        for name in args.cases:
            print(f"bench_tune: {name} ...", file=sys.stderr, flush=True)
            cases[name] = _case(name, Path(folder), args.budget)
    if args.json:
        print(json.dumps({"cases": cases}, default=float))
        return
    print(f"{'case':8} {'feasible':>8} {'to feasible':>11} {'seconds':>8} {'cand.':>6} objective")
    for name, c in cases.items():
        first = c["seconds_to_feasible"]
        shown = "-" if first is None else f"{first:.1f}"
        print(
            f"{name:8} {c['feasible']!s:>8} {shown:>11} {c['seconds']:8.1f} {c['candidates']:6d} "
            f"{c['objective']:.4g}   one-pass fails: {', '.join(c['one_pass_failures']) or '-'}"
        )
        if "table4_distance" in c:
            t3 = c["table3_coupling"]
            print(
                f"         Table 4 distance {c['table4_distance']:.4f}; Table 3 largest EA "
                f"coupling {t3['one_pass']:.3g} one-pass, {t3['tuned']:.3g} tuned"
            )


if __name__ == "__main__":
    main()
