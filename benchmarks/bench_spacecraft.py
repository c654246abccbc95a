"""Spacecraft model throughput: sampled open-loop spectra and nonlinear dynamics evaluations.

Two jobs on ``examples/paper.toml`` (or ``--config``) with sampled hub inertia, panel mass and
panel stiffness (where the model has beam panels), and the drive angle of each
``[[appendages]]`` entry (``--config examples/modal_antenna.toml``: two panels and a modal
antenna; ``--config examples/eo-modal.toml``: modal arrays and antenna, no beam panels):

1. open-loop eigenvalues of B sampled models. flexsat: ``spacecraft.matrices`` (all samples at
   once) -> ``state_space`` -> ``numpy.linalg.eigvals`` on the stack. Competitor: one model per
   sample, the way a script does it with python-control: ``build(perturb(...))``,
   ``control.ss(A, B, C, D).poles()``. Also timed: ``eigvals`` alone on the stacked state
   matrices, and the ceiling it sets (competitor / eigvals alone: the ratio that any method
   computing the spectrum with LAPACK's eigenvalue routine could reach with free assembly).
2. nonlinear state derivatives of B sampled models at B states. flexsat: one
   ``nonlinear_dynamics`` call on ``batch_arrays``. Competitor: ``Spacecraft.dynamics`` sample by
   sample (the same equations, one model at a time).

    python benchmarks/bench_spacecraft.py [--samples B] [--repeats R] [--config TOML] [--json]

Prints medians over R repeats and the speed-up ratios; ``--json`` prints one JSON document.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import control
import numpy as np

from flexsat import spacecraft

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"


def draw(params: spacecraft.SpacecraftParams, count: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Samples of the hub inertias x and z and (where the model has beam panels) the panels'
    mass and bending stiffness, +-5 % around ``params``' nominal values, and of every
    appendage's drive angle (0 to 180 degrees)."""
    rng = np.random.default_rng(seed)
    nominal = {"hub.inertia.x": params.hub.inertia[0], "hub.inertia.z": params.hub.inertia[2]}
    if params.panels:
        nominal["panels.mass"] = params.panels[0].mass
        nominal["panels.bending_stiffness"] = params.panels[0].bending_stiffness
    samples = {key: rng.uniform(0.95 * v, 1.05 * v, count) for key, v in nominal.items()}
    angles = {f"{a.name}.angle": rng.uniform(0.0, 180.0, count) for a in params.appendages}
    return samples | angles


def models_size(params: spacecraft.SpacecraftParams) -> int:
    """Number of coordinates nq of the model."""
    return spacecraft.build(params).n_coordinates


def median_seconds(job: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``job`` over ``repeats`` runs, s."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        job()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20_000, help="batch size B")
    parser.add_argument("--repeats", type=int, default=5, help="runs per figure (median)")
    parser.add_argument("--config", type=Path, default=CONFIG, help="spacecraft config")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    args = parser.parse_args(argv)
    params = spacecraft.read_config(args.config).params
    samples = draw(params, args.samples)
    # The per-sample competitors are slow: time them on a slice and scale per sample.
    slice_size = min(args.samples, 500)
    singles = [{k: float(v[i]) for k, v in samples.items()} for i in range(slice_size)]

    def batched_spectra() -> np.ndarray:
        a, _ = spacecraft.state_space(spacecraft.matrices(params, samples))
        return np.linalg.eigvals(a)

    stacked_a, _ = spacecraft.state_space(spacecraft.matrices(params, samples))

    def eigenvalues_only() -> np.ndarray:
        return np.linalg.eigvals(stacked_a)

    def python_control_spectra() -> list[np.ndarray]:
        poles = []
        for change in singles:
            sc = spacecraft.build(spacecraft.perturb(params, change))
            a, b = sc.state_matrices()
            poles.append(control.ss(a, b, np.eye(a.shape[0]), 0).poles())
        return poles

    arrays = spacecraft.batch_arrays(params, samples)
    rng = np.random.default_rng(1)
    x = rng.normal(scale=0.01, size=(args.samples, 2 * models_size(params)))
    u = rng.normal(scale=0.01, size=(args.samples, 3))
    models = [spacecraft.build(spacecraft.perturb(params, change)) for change in singles]

    def batched_dynamics() -> np.ndarray:
        return spacecraft.nonlinear_dynamics(arrays, x, u)

    def one_by_one_dynamics() -> list[np.ndarray]:
        return [sc.dynamics(0.0, x[i], u[i]) for i, sc in enumerate(models)]

    per_sample = {
        "spectra_flexsat": median_seconds(batched_spectra, args.repeats) / args.samples,
        "spectra_eigvals_only": median_seconds(eigenvalues_only, args.repeats) / args.samples,
        "spectra_python_control": median_seconds(python_control_spectra, args.repeats) / slice_size,
        "dynamics_flexsat": median_seconds(batched_dynamics, args.repeats) / args.samples,
        "dynamics_one_by_one": median_seconds(one_by_one_dynamics, args.repeats) / slice_size,
    }
    result = {
        "samples": args.samples,
        "repeats": args.repeats,
        "microseconds_per_sample": {k: v * 1e6 for k, v in per_sample.items()},
        "spectra_per_minute_flexsat": 60 / per_sample["spectra_flexsat"],
        "spectra_speedup": per_sample["spectra_python_control"] / per_sample["spectra_flexsat"],
        # what any method that calls LAPACK's eigenvalue routine on the 2 nq x 2 nq state
        # matrix can reach against the competitor, which calls it too (assembly for free)
        "spectra_speedup_ceiling": (
            per_sample["spectra_python_control"] / per_sample["spectra_eigvals_only"]
        ),
        "dynamics_speedup": per_sample["dynamics_one_by_one"] / per_sample["dynamics_flexsat"],
    }
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print(f"B = {args.samples} samples, median of {args.repeats} runs (microseconds per sample)")
    for key, value in result["microseconds_per_sample"].items():
        print(f"  {key:24s} {value:10.2f}")
    print(
        f"  open-loop spectra per minute (flexsat, one core): "
        f"{result['spectra_per_minute_flexsat']:,.0f}"
    )
    print(f"  speed-up, spectra vs python-control per sample: {result['spectra_speedup']:.0f}x")
    print(
        f"  ceiling with LAPACK's eigvals on the state matrix (assembly free): "
        f"{result['spectra_speedup_ceiling']:.1f}x"
    )
    print(f"  speed-up, dynamics vs one model at a time:     {result['dynamics_speedup']:.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
