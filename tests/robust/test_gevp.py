"""Dinkelbach's method over the primal-dual interior-point method (flexsat.robust.gevp) on the
full Hermitian D-G bound, against results known independently of it."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from flexsat.robust import block_structure, mu
from flexsat.robust.gevp import _level_sdp, minimise_by_dinkelbach
from flexsat.robust.scalings import Scalings, hermitian

_mu = importlib.import_module("flexsat.robust.mu")


def _random(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.normal(size=shape) + 1j * rng.normal(size=shape)


@pytest.mark.parametrize("seed", range(4))
def test_one_repeated_complex_scalar_gives_the_spectral_radius(seed: int) -> None:
    """delta I_3 complex: mu(M) is the spectral radius, and so is the infimum over Hermitian
    D > 0 of sigma_max(D^1/2 M D^-1/2) for a diagonalisable M (D^1/2 M D^-1/2 normal at
    D = (V V^H)^-1, V the eigenvectors); numpy's eigenvalues are the reference."""
    rng = np.random.default_rng(seed)
    M = _random(rng, (1, 3, 3))
    basis = Scalings(block_structure([[3, 0]], (3, 3)), hermitian=True)
    eye = np.eye(3, dtype=complex)[None]
    found, D, G = minimise_by_dinkelbach(M, basis, eye, np.zeros_like(M), np.zeros(1), 1e-8, 40)
    rho = np.max(np.abs(np.linalg.eigvals(M[0])))
    certified = _mu._certify(M, D, G, found)
    assert np.sqrt(certified[0]) == pytest.approx(rho, rel=1e-6)
    assert np.sqrt(certified[0]) >= rho * (1 - 1e-12)
    assert np.all(np.linalg.eigvalsh(hermitian(D[0])) > 0)


def test_bounds_on_the_repeated_class_are_certified_and_not_below_mu() -> None:
    """The repeated class stack's structure (a repeated real scalar of 2 with full Hermitian G,
    a repeated complex scalar of 2, a complex scalar): every bound certifies (mu's own re-check
    in M's coordinates), lies at or above mu's lower bound (a perturbation's), and at or below
    the start's; D stays Hermitian positive definite and in the structure's span."""
    rng = np.random.default_rng(7)
    blocks = [[-2, 0], [2, 0], [1, 1]]
    M = _random(rng, (12, 5, 5))
    M /= np.linalg.norm(M, axis=(1, 2))[:, None, None]
    basis = Scalings(block_structure(blocks, (5, 5)), hermitian=True)
    eye = np.broadcast_to(np.eye(5, dtype=complex), M.shape).copy()
    found, D, G = minimise_by_dinkelbach(M, basis, eye, np.zeros_like(M), np.zeros(12), 1e-4)
    certified = _mu._certify(M, D, G, found)
    assert np.all(np.isfinite(certified))
    reference = mu(M, blocks)
    upper = np.sqrt(certified)
    assert np.all(upper >= reference.lower * (1 - 1e-9))
    assert np.all(upper <= np.linalg.norm(M, 2, axis=(1, 2)) * (1 + 1e-9))
    # within a few per cent of mu's final upper bound after the default 4 levels
    assert np.all(upper <= reference.upper * 1.05)
    assert np.all(np.linalg.eigvalsh(hermitian(D))[:, 0] > 0)
    assert np.allclose(basis.d_matrix(basis.d_coordinates(D)), D, atol=1e-12)
    assert np.allclose(basis.g_matrix(basis.g_coordinates(G)), G, atol=1e-12)


def test_mu_with_full_scalings_is_no_looser_than_the_diagonal_bound() -> None:
    """mu's full Hermitian bound (Dinkelbach's rows and the stages after) on the repeated
    class structure is at most the diagonal layout's (full scalings contain the diagonal ones)
    and at least its own lower bound."""
    rng = np.random.default_rng(3)
    blocks = [[-2, 0], [2, 0], [1, 1]]
    M = _random(rng, (20, 5, 5))
    full = mu(M, blocks)
    diagonal = mu(M, blocks, scalings="diagonal")
    assert np.all(full.upper <= diagonal.upper * (1 + 1e-6))
    assert np.all(full.lower <= full.upper)


def test_level_sdp_of_two_complex_scalars_matches_a_scalar_search() -> None:
    """Two complex scalars and no G: under trace D = 2, D = diag(d, 2 - d), so a level SDP is
    min over floor <= d <= 2 - floor of lambda_max(M^H D M - D), a convex function of one
    variable. scipy's bounded scalar search is the reference for the t reached at the SDP's x
    (solved to a duality gap of 1e-9 |t|), on rows where the floor (the trust region) binds
    and rows where it does not; the multiplier W is a dual point (W >= 0, trace 1)."""
    minimize_scalar = pytest.importorskip("scipy.optimize").minimize_scalar
    rng = np.random.default_rng(11)
    M = _random(rng, (6, 2, 2))
    M /= np.linalg.norm(M, 2, axis=(1, 2))[:, None, None]
    basis = Scalings(block_structure([[1, 1], [1, 1]], (2, 2)), hermitian=True)
    E, F = basis.dense_d(), basis.dense_g()
    x0 = basis.d_coordinates(np.broadcast_to(np.eye(2, dtype=complex), M.shape))
    floor = 0.7
    x, W = _level_sdp(M, basis, E, F, x0, floor=floor, inexact=1e-9)
    D = basis.d_matrix(x)
    MH = np.conj(np.swapaxes(M, 1, 2))
    t = np.linalg.eigvalsh(hermitian(MH @ D @ M - D))[:, -1]

    def level(d: float, Mi: np.ndarray) -> float:
        Dd = np.diag([d, 2.0 - d]).astype(complex)
        return float(np.linalg.eigvalsh(hermitian(Mi.conj().T @ Dd @ Mi - Dd))[-1])

    reference = np.array(
        [
            minimize_scalar(
                level,
                bounds=(floor, 2 - floor),
                args=(Mi,),
                method="bounded",
                options={"xatol": 1e-12},
            ).fun
            for Mi in M
        ]
    )
    d = np.linalg.eigvalsh(hermitian(D))
    assert np.sum(d[:, 0] < floor * (1 + 1e-6)) >= 2  # the floor binds on some rows
    assert np.sum(d[:, 0] > floor * 1.1) >= 2  # and not on others
    assert np.allclose(np.real(np.trace(D, axis1=1, axis2=2)), 2.0, atol=1e-12)
    assert np.all(d[:, 0] >= floor * (1 - 1e-8))
    assert np.allclose(t, reference, rtol=0, atol=1e-8)
    assert np.allclose(np.real(np.trace(W, axis1=1, axis2=2)), 1.0, atol=1e-6)
    assert np.all(np.linalg.eigvalsh(hermitian(W))[:, 0] > -1e-9)


def test_levels_in_fixed_coordinates_leave_a_face_that_recentred_levels_stall_on() -> None:
    """Four real scalars (issue 11, mu_classes seed 25 case 423, stored): from D = I the
    recentred levels (each posed where the current D is I, D moving by at most 10x a level)
    drive D_4 towards 0 and stall on that face, 0.4 % above AB13MD's certified bound (the same
    D-G problem: its optimum is at or below it, with D_4 the largest block of AB13MD's D).
    Three levels from there posed in the fixed coordinates of the start (D = I), then the
    recentred ones, reach it to 1e-6, certified by their own D, G."""
    from pathlib import Path

    pytest.importorskip("slycot")
    from slycot import ab13md

    M = np.load(Path(__file__).resolve().parents[1] / "data" / "mu" / "real4_damped_seed25.npy")
    bound, d, g, _ = ab13md(M.astype(complex), np.ones(4, dtype=int), np.ones(4, dtype=int))
    # AB13MD's bound on mu^2, checked by its own D, G (numpy's eigvalsh)
    reference = bound**2
    X = (
        np.diag(1 / d)
        @ (M.conj().T @ np.diag(d**2) @ M + 1j * (np.diag(g) @ M - M.conj().T @ np.diag(g)))
        @ np.diag(1 / d)
    )
    assert np.linalg.eigvalsh(hermitian(X))[-1] <= reference * (1 + 1e-9)
    basis = Scalings(block_structure([[-1, 0]] * 4, (4, 4)), hermitian=False)
    eye = np.eye(4, dtype=complex)[None]
    zero, none = np.zeros_like(eye), np.zeros(1)
    stalled, D, G = minimise_by_dinkelbach(M[None], basis, eye, zero, none, 1e-8, 40)
    assert stalled[0] >= reference * (1 + 6e-3)  # on mu^2: 0.3 % on mu
    assert np.min(np.diag(D[0]).real) <= 1e-6 * np.max(np.diag(D[0]).real)
    # from the stalled point: its bound falls below the face's limit, and the recentred levels
    # after (whose bound only falls) cannot go back to it
    _, D, G = minimise_by_dinkelbach(M[None], basis, D, G, none, 1e-8, 3, fixed=eye)
    found, D, G = minimise_by_dinkelbach(M[None], basis, D, G, none, 1e-8, 8)
    certified = float(_mu._certify(M[None], D, G, found)[0])
    assert np.sqrt(certified) <= np.sqrt(reference) * (1 + 1e-6)
