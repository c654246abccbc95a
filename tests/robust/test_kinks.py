"""The dual test with the best multiplier on the top pair (kinks.pair_proved): exact on an
analytic kink, and never a proof of a bound that an independent optimum (AB13MD's certified
bound) shows to be more than tol above the optimum."""

from __future__ import annotations

import numpy as np
import pytest
from frames import random_frame

from flexsat.robust import block_structure
from flexsat.robust import kinks as kk
from flexsat.robust import newton as nt
from flexsat.robust.scalings import Scalings


def _frame(d: np.ndarray, scalings: Scalings) -> nt.Frame:
    """The frame of D = diag(d), G = 0 (one row)."""
    D = np.diag(np.asarray(d, dtype=complex))[None]
    return nt.frame_from(D, np.zeros_like(D), scalings)


@pytest.mark.parametrize("kind", [1, -1])
def test_pair_proved_at_the_kink_of_an_antidiagonal_matrix(kind):
    # M = [[0, a], [b, 0]] with two scalar blocks: D^1/2 M D^-1/2 has singular values
    # |a| r and |b| / r (r^2 = d1 / d2), so the optimal bound is |a b| (mu^2 too: the real
    # perturbations delta = 1 / sqrt(a b) make I - Delta M singular for a b > 0), reached at
    # r^2 = |b| / |a| where the two singular values meet: a kink of the pair
    a, b = 1.0, 0.25
    scalings = Scalings(block_structure([[kind, 0] if kind < 0 else [1, 1]] * 2), True)
    M = np.array([[[0, a], [b, 0]]], dtype=complex)
    for ratio, proved_at in ((b / a, True), (1.0, False), (1.2 * b / a, False)):
        frame = _frame([ratio, 1.0], scalings)
        eig = nt.evaluate(M, frame)
        bound = eig.certified[0]
        assert bound == pytest.approx(max(a**2 * ratio, b**2 / ratio), rel=1e-12)
        assert kk.pair_proved(M, scalings, frame, eig, 1e-4)[0] == proved_at
    # 1 % above the optimum: proved within tol = 1e-2 (0.5 % on mu), not within 1e-3
    frame = _frame([1.01 * b / a, 1.0], scalings)
    eig = nt.evaluate(M, frame)
    assert eig.certified[0] == pytest.approx(1.01 * a * b, rel=1e-12)
    assert kk.pair_proved(M, scalings, frame, eig, 1e-2)[0]
    assert not kk.pair_proved(M, scalings, frame, eig, 1e-3)[0]


@pytest.mark.parametrize(
    "blocks", [[[-1, 0], [1, 1], [2, 2], [-1, 0]], [[3, 3], [-1, 0], [-1, 0]], [[1, 1]] * 3]
)
def test_pair_proved_never_proves_a_bound_above_ab13md_and_agrees_with_the_sqp(blocks):
    slycot = pytest.importorskip("slycot")
    from flexsat.robust.blocks import block_structure as structure_of

    rng = np.random.default_rng(11)
    structure = structure_of(blocks)
    scalings = Scalings(structure, True)
    N = scalings.size
    count = 24
    M = rng.normal(size=(count, N, N)) + 1j * rng.normal(size=(count, N, N))
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    nblock = np.array([abs(r) if c == 0 else r for r, c in blocks])
    itype = np.array([1 if r < 0 else 2 for r, _ in blocks])
    reference = np.array([slycot.ab13md(m, nblock, itype)[0] for m in M]) ** 2
    eye = np.broadcast_to(np.eye(N, dtype=complex), M.shape).copy()
    start = nt.frame_from(eye, np.zeros_like(eye), scalings)
    newton = nt.minimise_bound(M, scalings, start, 1e-10, 40, 5e-3)
    sqp = kk.minimise_cluster(M, scalings, newton.frame, 2, 1e-10, 30)
    at_sqp = nt.evaluate(M, sqp.frame)
    shown = sqp.converged & kk.proved(M, scalings, sqp.frame, at_sqp, sqp.multiplier, 1e-4)
    pair = kk.pair_proved(M, scalings, sqp.frame, at_sqp, 1e-4)
    # the best multiplier on the pair proves at least what the SQP's own multiplier does
    assert np.all(pair[shown])
    # soundness: a proof at t = (1 - 2 tol) bound says that the optimum is at least t, and the
    # optimum is at most AB13MD's certified bound; points near the optimum and moved off it
    tried = proofs = 0
    for scale in (0.0, 0.01, 0.03, 0.1, 0.3):
        for frame in (sqp.frame, newton.frame):
            if scale:
                x = scale * rng.normal(size=(count, scalings.n_d))
                y = scale * rng.normal(size=(count, scalings.n_g))
                frame = nt.moved(frame, scalings, x, y)[0]
            eig = nt.evaluate(M, frame)
            for tol in (1e-4, 1e-3):
                ok = kk.pair_proved(M, scalings, frame, eig, tol)
                t = (1 - 2 * tol) * eig.certified
                assert np.all(t[ok] <= reference[ok] * (1 + 1e-9))
                tried += count
                proofs += int(ok.sum())
    frame = random_frame(rng, scalings, count)
    eig = nt.evaluate(M, frame)
    ok = kk.pair_proved(M, scalings, frame, eig, 1e-4)
    assert np.all((1 - 2e-4) * eig.certified[ok] <= reference[ok] * (1 + 1e-9))
    assert 0 < proofs < tried
