"""Fuzzer of flexsat.robust.mu: random matrices and block structures of every class.

Each call must return finite bounds, 0 <= lower <= upper, an upper bound its D and G prove and a
lower bound its perturbation attains, checked here independently of mu's own code:

- upper: where ``exact`` (mu computed, not bounded), against the eigenvalues (one repeated
  scalar) or a brute-force grid (two or three real scalars, ``mu_classes.real_scalar_reference``);
  elsewhere F = t D - (M^H D M + j (G M - M^H G)) with t = upper^2 (1 + 1e-8), on M / ||M||_F (and
  G / ||M||_F) so that the check itself cannot overflow, equilibrated by its diagonal
  (S F S, S = diag(F_ii)^-1/2) has its smallest eigenvalue >= -1e-8: the LMI holds to that
  tolerance; D is Hermitian positive definite (Cholesky of D equilibrated by its diagonal) and
  both commute with the structure;
- lower: Delta is in the structure (zero off the blocks, a real multiple of I on a real
  scalar, a multiple of I on a repeated complex one), sigma_max(Delta) = 1 / lower (1e-6
  relative) and I - M Delta is singular (smallest singular value <= 1e-6 (1 + ||M Delta||)).

A few seconds by default; ``--fuzz-long`` runs >= 1,000 calls.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from flexsat.robust import block_structure, mu

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import mu_classes


def _check_zero(M: np.ndarray, b, structure) -> None:
    # mu = 0 claimed exactly (a zero pattern with no cycle): det(I - M Delta) = 1 for every
    # Delta of the structure, checked on large random ones (a zero would need 1 / ||Delta||)
    assert mu_classes.never_singular(M, structure, np.random.default_rng(0), draws=5)
    assert b.lower == 0 and np.allclose(b.perturbation, 0)


def _check_exact(M: np.ndarray, b, structure) -> None:
    if len(structure.blocks) > 1:
        if 2 <= len(structure.blocks) <= 3 and all(
            blk.kind == "real" and blk.size == 1 for blk in structure.blocks
        ):
            _check_exact_real(M, b, structure)
        elif len(structure.blocks) == 2 and all(blk.kind == "real" for blk in structure.blocks):
            _check_exact_pair(M, b, _blocks_of(structure))
        else:  # only a zero pattern with no cycle is exact here
            assert b.upper == 0
            _check_zero(M, b, structure)
        return
    # One repeated scalar block delta I: det(I - delta M) = 0 exactly when 1 / delta is an
    # eigenvalue, so mu is the largest |real eigenvalue| (real delta) or the spectral radius
    # (complex delta). The eigenvalues are computed here independently, on M scaled to norm 1.
    (blk,) = structure.blocks
    scale = np.linalg.norm(M / np.max(np.abs(M))) * np.max(np.abs(M))
    lam = np.linalg.eigvals(M / scale)
    if blk.kind == "real":
        real = lam[np.abs(lam.imag) <= 1e-6 * np.max(np.abs(lam), initial=1.0)].real
        expected = np.max(np.abs(real), initial=0.0)
    else:
        expected = np.max(np.abs(lam))
    # the upper bound adds the eigenvalue's error bound tau, at most tol / 10 of it (see mu)
    assert b.lower <= b.upper <= b.lower * (1 + 1e-4)
    assert b.upper / scale == pytest.approx(expected, rel=1e-6, abs=1e-9)


def _check_exact_real(M: np.ndarray, b, structure) -> None:
    # Two or three real scalars: upper = lower / (1 - tol / 10), and no real zero of
    # det(I - M diag(delta)) nearer than 1 / upper: a brute-force grid's zeros (exact, so never
    # above mu) must not give more than the upper bound
    assert all(blk.kind == "real" and blk.size == 1 for blk in structure.blocks)
    assert b.lower <= b.upper <= b.lower / (1 - 1e-5) * (1 + 1e-12)
    k = len(structure.blocks)
    # a power of two: M / scale is exact (at the rounding level of a nilpotent M's det M, a
    # rounded M / ||M|| has another mu)
    scale = 2.0 ** np.frexp(np.max(np.abs(M)))[1]
    Mu = (M / scale).astype(complex)
    radius = 1.5 * scale / b.lower if b.lower > 0 else 1e3 / np.linalg.norm(Mu)
    points = 801 if (k == 3 and np.all(Mu.imag == 0)) else 20_001
    reference = mu_classes.real_scalar_reference(Mu, radius, points)
    assert b.upper / scale >= reference * (1 - 1e-9)


def _blocks_of(structure) -> list[list[int]]:
    return [[-blk.rows, 0] for blk in structure.blocks]


def _check_exact_pair(M: np.ndarray, b, blocks: list[list[int]]) -> None:
    # Two real parameters (flexsat.robust.realpair): mu proved by a square free of zeros
    # below the perturbation found (checked by _check_lower), so never above a D-G bound, and
    # upper = lower / (1 - margin) unless mu = 0 (or the square's bound where no zero is found)
    dg = mu(M, blocks, eigenvalues=False)
    assert b.upper <= dg.upper * (1 + 1e-9)
    if b.lower > 0:
        assert b.upper <= b.lower / (1 - 1e-5) * (1 + 1e-12)


def _check_upper(M: np.ndarray, b, structure) -> None:
    largest = np.max(np.abs(M))
    if largest == 0:
        assert b.upper == 0 and b.lower == 0
        return
    if b.exact:
        # read off the eigenvalues: D = I, G = 0 prove only sigma_max(M) (see MuBounds.exact)
        _check_exact(M, b, structure)
        return
    scale = largest * np.linalg.norm(M / largest)  # ||M||_F without overflow
    Mp = structure.pad(M.astype(complex)) / scale
    D, G = b.D, b.G / scale
    assert np.allclose(D, np.conj(D.T)) and np.allclose(G, np.conj(G.T))
    # positive definite, checked equilibrated by its diagonal (D may span many decades where
    # the bound is approached only as a block's D -> 0: the eigenvalues of D itself then cannot
    # be resolved in double precision, those of the equilibrated D can)
    dD = np.real(np.diag(D))
    assert np.all(dD > 0)
    np.linalg.cholesky(D / np.sqrt(dD)[:, None] / np.sqrt(dD)[None, :])
    t = (b.upper / scale) ** 2 * (1 + 1e-8)
    MH = np.conj(Mp.T)
    F = t * D - (MH @ D @ Mp + 1j * (G @ Mp - MH @ G))
    F = 0.5 * (F + np.conj(F.T))
    d = np.real(np.diag(F))
    assert np.all(d >= -1e-12 * max(1.0, np.max(np.abs(d))))
    s = 1 / np.sqrt(np.where(d > 0, d, 1.0))
    assert np.linalg.eigvalsh(s[:, None] * F * s[None, :])[0] >= -1e-8
    # the scalings commute with the structure: zero off the blocks, G on real blocks only
    for blk in structure.blocks:
        outside = np.ones(structure.size, dtype=bool)
        outside[blk.slots] = False
        assert np.allclose(D[blk.slots][:, outside], 0) and np.allclose(G[blk.slots][:, outside], 0)
        if blk.kind != "real":
            assert np.allclose(G[blk.slots, blk.slots], 0)
        if blk.kind == "full":
            sub = D[blk.slots, blk.slots]
            assert np.allclose(sub, sub[0, 0] * np.eye(blk.size))


def _check_lower(M: np.ndarray, b, structure) -> None:
    if b.lower == 0:
        assert np.allclose(b.perturbation, 0)
        return
    delta = structure.pad(b.perturbation.T).T if not structure.is_square else b.perturbation
    Mp = structure.pad(M.astype(complex))
    assert abs(np.linalg.norm(delta, 2) * b.lower - 1) <= 1e-6
    loop = Mp @ delta
    smallest = np.linalg.svd(np.eye(structure.size) - loop, compute_uv=False)[-1]
    assert smallest <= 1e-6 * (1 + np.linalg.norm(loop, 2))
    for blk in structure.blocks:
        sub = delta[blk.slots, blk.slots]
        outside = np.ones(structure.size, dtype=bool)
        outside[blk.slots] = False
        assert np.allclose(delta[blk.slots][:, outside], 0, atol=1e-12 * np.abs(delta).max())
        if blk.kind != "full":
            assert np.allclose(sub, sub[0, 0] * np.eye(blk.size))
        if blk.kind == "real":
            assert abs(sub[0, 0].imag) <= 1e-12 * abs(sub[0, 0])


def test_mu_fuzz(fuzz_long):
    calls = 1000 if fuzz_long else 40
    rng = np.random.default_rng(20261216)
    for call in range(calls):
        cls = mu_classes.CLASSES[call % len(mu_classes.CLASSES)]
        blocks = mu_classes.structure(cls, rng)
        kind = mu_classes.KINDS[int(rng.integers(len(mu_classes.KINDS)))]
        structure = block_structure(blocks)
        M = mu_classes.matrix(kind, (structure.n_out, structure.n_in), rng)
        M *= 10.0 ** rng.uniform(-200, 200) if rng.random() < 0.1 else 1.0
        b = mu(M, blocks)
        context = f"call {call}: {cls} {kind} {blocks}"
        assert np.isfinite(b.upper) and np.isfinite(b.lower), context
        assert 0 <= b.lower <= b.upper, context
        _check_upper(M, b, structure)
        _check_lower(M, b, structure)
