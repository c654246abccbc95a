"""Store the model matrices of the existing configs, to check that new model features leave them.

Run once on the code before a change to the assembly (``PYTHONPATH=src python
tests/data/models/regenerate.py``): writes ``reference.npz`` beside this file with M, D, G, K,
the dynamics arrays and a nonlinear state derivative of each config of :data:`CASES`
(tests/spacecraft/test_unchanged.py compares today's model with them to 1e-12).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexsat.spacecraft import build, parse_config, read_config

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parents[2] / "examples"


PANEL = {
    "length": 2.0,
    "width": 0.266,
    "mass": 2.618,
    "bending_stiffness": 1.3e3,
    "torsional_stiffness": 2.0e3,
    "damping_ratio": 0.005,
}
"""The minisat panel (without its side), lightly damped."""


def _panel(side: str, **changes: object) -> dict:
    return {"side": side, **PANEL, **changes}


def _document(panels: list[dict]) -> dict:
    return {
        "name": "case",
        "hub": {"inertia": [14.11, 12.5, 13.0], "size": [0.6, 0.6, 0.8]},
        "orbit": {"altitude": 7.0e5},
        "panels": panels,
    }


CASES = {
    "four_sides": _document([_panel(s) for s in ("+y", "-y", "+x", "-x")]),
    "modes": _document(
        [
            _panel("+y", bending_modes=3, torsion_modes=2),
            _panel("-x", bending_modes=2, torsion_modes=4, root_offset=0.5, mass=3.1),
        ]
    ),
    "rigid": _document([]),
}


def models() -> dict[str, object]:
    """Each case's spacecraft: the examples and :data:`CASES`."""
    found = {path.stem: build(read_config(path).params) for path in sorted(EXAMPLES.glob("*.toml"))}
    found |= {name: build(parse_config(doc).params) for name, doc in CASES.items()}
    return found


def state(nq: int) -> tuple[np.ndarray, np.ndarray]:
    """A fixed non-trivial state and torque for the nonlinear derivative."""
    rng = np.random.default_rng(16)
    return 0.05 * rng.standard_normal(2 * nq), 0.1 * rng.standard_normal(3)


def main() -> None:
    stored = {}
    for name, sc in models().items():
        x, u = state(sc.n_coordinates)
        stored |= {
            f"{name}.M": sc.mass,
            f"{name}.D": sc.damping,
            f"{name}.G": sc.gyroscopic,
            f"{name}.K": sc.stiffness,
            f"{name}.xdot": sc.dynamics(0.0, x, u),
            f"{name}.coordinates": np.array(sc.coordinates),
        }
        stored |= {f"{name}.arrays.{k}": v for k, v in sc.arrays._asdict().items()}
    np.savez(HERE / "reference.npz", **stored)


if __name__ == "__main__":
    main()
