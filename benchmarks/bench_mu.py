"""mu upper bounds over a frequency grid: flexsat (whole stack at once) against slycot's AB13MD.

The problem: 1,000 frequencies of a 20-state flexible-structure-like system (10 lightly damped
modes, 0.5 to 50 rad/s, damping ratios 0.5 to 2 %, fixed seed) whose 5 x 5 frequency response
M(j omega) is analysed with the structure [3 x 3 full complex, real scalar, real scalar]. The
competitor is a Python loop of ``slycot.ab13md`` calls (always cold: a warm start can hang with
real blocks), in the same process; times are medians of ``--repeats`` runs.

    python benchmarks/bench_mu.py [--repeats N] [--json] [--classes [--cases K] [--seeds S,..]]

Prints a table; ``--json`` prints one line {"flexsat_s", "ab13md_s",
"max_rel_upper_above_ab13md", "median_gap"}. Target: >= 10x faster, upper bounds no more than
0.1 % above AB13MD's.

``--classes`` adds, for every class of ``mu_classes.py`` (pure real, complex scalars, repeated
scalars, full blocks, mixed; and ``large``, N = 9 to 21 like a spacecraft's LFT with a
performance channel), ``--cases`` random cases (default 500) against AB13MD and a
1,000-frequency stack (``large``: 100) of a lightly damped system timed against the AB13MD
loop: the JSON gains {"classes": {NAME: {"cases", "max_rel_above_ab13md", "bad_results",
"zero_upper", "ab13md_not_certified", "flexsat_s", "ab13md_s", "stack_flexsat_s",
"stack_ab13md_s", "stack_speedup", "stack_max_rel_above_ab13md", "stack_frequencies"}}}.
``--seeds`` (default 0, what CI's sample and the recorded figures use) runs ``--cases`` for
each seed of the generator: fresh seeds are what shows a bound tuned to seed 0's cases (the
JSON then gains "seeds" and, per class, "max_rel_above_ab13md_by_seed").
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import control
import mu_classes
import numpy as np

from flexsat.robust import frequency_response, mu

BLOCKS = [[3, 3], [-1, 0], [-1, 0]]


def flexible_system(seed: int = 0) -> control.StateSpace:
    """20 states: 10 modes x'' + 2 zeta w x' + w^2 x = b u, 5 inputs, 5 outputs."""
    rng = np.random.default_rng(seed)
    w = np.logspace(np.log10(0.5), np.log10(50.0), 10)
    zeta = rng.uniform(0.005, 0.02, size=10)
    A = np.zeros((20, 20))
    for i in range(10):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0, 1], [-(w[i] ** 2), -2 * zeta[i] * w[i]]]
    B = np.zeros((20, 5))
    B[1::2] = rng.normal(size=(10, 5))
    C = np.zeros((5, 20))
    C[:, 0::2] = rng.normal(size=(5, 10)) * w  # displacement outputs, scaled per mode
    C[:, 1::2] = rng.normal(size=(5, 10))
    return control.ss(A, B, C, 0.1 * rng.normal(size=(5, 5)))


def ab13md_upper(matrices: np.ndarray) -> np.ndarray:
    """AB13MD's upper bound at every frequency, one call each (cold)."""
    from slycot import ab13md

    nblock = np.array([3, 1, 1])
    itype = np.array([2, 1, 1])
    return np.array([ab13md(m, nblock, itype)[0] for m in matrices])


def _max_rel_above(upper: np.ndarray, reference: np.ndarray) -> float:
    """The largest (upper - reference) / reference where the reference is positive (AB13MD
    returns 0 where the real part alone cannot close the loop, e.g. far from resonance)."""
    positive = reference > 0
    return float(np.max((upper[positive] - reference[positive]) / reference[positive]))


def classes_report(cases: int, seeds: tuple[int, ...] = (0,)) -> dict:
    """Per class: random cases against AB13MD (``cases`` per seed of the generator), and the
    timed 1,000-frequency stack (100 frequencies for ``mu_classes.LARGE``)."""
    out = {}
    for cls in (*mu_classes.CLASSES, mu_classes.LARGE):
        runs = {seed: mu_classes.compare(cls, cases, seed=seed) for seed in seeds}
        c = mu_classes.Comparison(
            *(
                np.concatenate([getattr(r, name) for r in runs.values()])
                for name in ("upper", "lower", "reference", "reference_certified", "bad", "zero")
            ),
            *(
                [x for r in runs.values() for x in getattr(r, name)]
                for name in ("blocks", "kinds", "matrices")
            ),
            sum(r.flexsat_s for r in runs.values()),
            sum(r.ab13md_s for r in runs.values()),
        )
        frequencies = 100 if cls == mu_classes.LARGE else 1000
        blocks, stack = mu_classes.class_stack(cls, frequencies)
        t0 = time.process_time()
        bounds = mu(stack, blocks)
        stack_flexsat = time.process_time() - t0
        reference, stack_ab13md = mu_classes.ab13md_loop(stack, blocks)
        out[cls] = {
            "cases": len(c.upper),
            "max_rel_above_ab13md": float(np.max(c.rel_above)),
            "bad_results": int(np.sum(c.bad)),
            "zero_upper": int(np.sum(c.zero)),
            "ab13md_not_certified": int(np.sum(~c.reference_certified)),
            "flexsat_s": c.flexsat_s,
            "ab13md_s": c.ab13md_s,
            "stack_flexsat_s": stack_flexsat,
            "stack_ab13md_s": stack_ab13md,
            "stack_speedup": stack_ab13md / stack_flexsat,
            "stack_max_rel_above_ab13md": _max_rel_above(bounds.upper, reference),
            "stack_frequencies": frequencies,
        }
        if len(seeds) > 1:
            out[cls]["max_rel_above_ab13md_by_seed"] = {
                str(seed): float(np.max(r.rel_above)) for seed, r in runs.items()
            }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--classes", action="store_true")
    parser.add_argument("--cases", type=int, default=500)
    parser.add_argument(
        "--seeds",
        default="0",
        help="comma-separated seeds of the class generator (--cases each; default 0)",
    )
    args = parser.parse_args()
    try:
        seeds = tuple(int(x) for x in args.seeds.split(","))
    except ValueError:
        parser.error(f"--seeds {args.seeds!r}: must be comma-separated integers")

    omega = np.logspace(np.log10(0.1), np.log10(100.0), 1000)
    M = frequency_response(flexible_system(), omega)
    ours, theirs = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        bounds = mu(M, BLOCKS)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        reference = ab13md_upper(M)
        theirs.append(time.perf_counter() - t0)
    rel = (bounds.upper - reference) / reference
    result = {
        "flexsat_s": statistics.median(ours),
        "ab13md_s": statistics.median(theirs),
        "max_rel_upper_above_ab13md": float(np.max(rel)),
        "median_gap": float(np.median(bounds.gap)),
    }
    if args.classes:
        result["classes"] = classes_report(args.cases, seeds)
        result["seeds"] = list(seeds)
    if args.json:
        print(json.dumps(result))
        return
    speedup = result["ab13md_s"] / result["flexsat_s"]
    print("mu upper bound, 1000 frequencies, 20-state system, blocks [3x3 full, 2 real scalars]")
    print(f"{'':32s}{'seconds (median)':>18s}")
    print(f"{'flexsat.robust.mu (one stack)':32s}{result['flexsat_s']:18.3f}")
    print(f"{'slycot.ab13md (Python loop)':32s}{result['ab13md_s']:18.3f}")
    print(f"speed-up: {speedup:.1f}x")
    print(f"largest upper bound above AB13MD's: {100 * result['max_rel_upper_above_ab13md']:.4f} %")
    print(f"lowest upper bound below AB13MD's:  {-100 * np.min(rel):.4f} %")
    print(f"median relative gap upper-lower:    {result['median_gap']:.2e}")
    for cls, row in result.get("classes", {}).items():
        print(
            f"{cls:9s} cases {row['cases']:5d}  max above AB13MD {row['max_rel_above_ab13md']:.2e}"
            f"  bad {row['bad_results']}  stack {row['stack_speedup']:.1f}x"
        )


if __name__ == "__main__":
    main()
