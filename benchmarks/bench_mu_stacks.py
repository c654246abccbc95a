"""CPU time of mu on each class stack of ``mu_classes.class_stack`` and on bench_mu.py's stack
("today"), against the AB13MD loop (bare calls: ``mu_classes.ab13md_loop``), medians of
``--repeats`` (time.process_time, one process).

    python benchmarks/bench_mu_stacks.py [--repeats N]

Prints one JSON line per stack: {"stack", "blocks", "flexsat_s", "ab13md_s", "ratio",
"max_rel_above_ab13md", "median_gap", "exact"} (the largest (upper - AB13MD) / AB13MD where
AB13MD's bound is positive; ``exact``: the matrices whose mu was computed, not bounded).
The ``real_pair`` stack (two real parameters repeated 2 and 3 times) also prints
"median_ab13md_over_upper": how far AB13MD's bound, of the split structure, lies above mu.

AB13MD has no repeated scalars: it bounds a repeated block as that many independent scalars (a
larger set of perturbations, so a larger bound). On the ``repeated`` stack flexsat's default
full Hermitian scalings bound mu of the structure given, which is a harder problem than
AB13MD's and a smaller bound ("median_ab13md_over_upper"); ``repeated_diagonal`` times the
same problem as AB13MD's (``scalings="diagonal"``: one D and G parameter per scalar, the split
structure's scalings), the like-for-like comparison.
"""

from __future__ import annotations

import argparse
import json
import time

import bench_mu
import mu_classes
import numpy as np

from flexsat.robust import frequency_response, mu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    stacks = {cls: mu_classes.class_stack(cls) for cls in mu_classes.CLASSES}
    omega = np.logspace(-1, 2, 1000)
    stacks["today"] = (bench_mu.BLOCKS, frequency_response(bench_mu.flexible_system(), omega))
    # two real parameters repeated 2 and 3 times (mu exact, flexsat.robust.realpair); AB13MD
    # takes them as five independent real scalars (a larger set: its bound is of that)
    pair = [[-2, 0], [-3, 0]]
    stacks["real_pair"] = (pair, mu_classes.damped_stack(mu_classes.shape_of(pair), omega, 7))
    options = {name: {} for name in stacks}
    stacks["repeated_diagonal"] = stacks["repeated"]
    options["repeated_diagonal"] = {"scalings": "diagonal"}
    for name, (blocks, stack) in stacks.items():
        mu(stack, blocks, **options[name])  # warm-up: imports, caches
        ours, theirs = [], []
        for _ in range(args.repeats):
            t0 = time.process_time()
            bounds = mu(stack, blocks, **options[name])
            ours.append(time.process_time() - t0)
            reference, seconds = mu_classes.ab13md_loop(stack, blocks)
            theirs.append(seconds)
        positive = reference > 0
        rel = (bounds.upper[positive] - reference[positive]) / reference[positive]
        row = {
            "stack": name,
            "blocks": blocks,
            "flexsat_s": float(np.median(ours)),
            "ab13md_s": float(np.median(theirs)),
            "ratio": float(np.median(theirs) / np.median(ours)),
            "max_rel_above_ab13md": float(np.max(rel)),
            "median_gap": float(np.median(bounds.gap)),
            "exact": int(np.sum(bounds.exact)),
        }
        if name in ("real_pair", "repeated", "repeated_diagonal"):
            row["median_ab13md_over_upper"] = float(
                np.median(reference[positive] / np.maximum(bounds.upper[positive], 1e-300))
            )
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
