"""A random point of the D-G scalings, shared by test_newton.py and test_regrouped.py (imported
by module name: tests/robust/conftest.py puts this folder on the path)."""

from __future__ import annotations

import numpy as np

from flexsat.robust import newton as nt
from flexsat.robust.scalings import Scalings


def random_frame(rng: np.random.Generator, scalings: Scalings, count: int) -> nt.Frame:
    """A random frame: D = exp(X), G = Y from identity (X, Y of scale 0.3)."""
    N = scalings.size
    eye = np.broadcast_to(np.eye(N, dtype=complex), (count, N, N)).copy()
    start = nt.frame_from(eye, np.zeros_like(eye), scalings)
    x = 0.3 * rng.normal(size=(count, scalings.n_d))
    y = 0.3 * rng.normal(size=(count, scalings.n_g))
    return nt.moved(start, scalings, x, y)[0]
