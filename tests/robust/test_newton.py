"""Newton's method on the D-G bound: the scaling basis, derivatives against finite differences,
the smoothed bound's sandwich, and convergence against an independent optimum (AB13MD)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from frames import random_frame

from flexsat.robust import block_structure
from flexsat.robust import newton as nt
from flexsat.robust.scalings import Scalings

STRUCTURES = [
    ([[3, 3], [-1, 0], [-1, 0]], True),
    ([[-2, 0], [2, 0], [1, 1]], True),
    ([[-2, 0], [2, 0], [1, 1]], False),
    ([[1, 1]] * 4, True),
    ([[-1, 0]] * 3, True),
]


def _random(rng, count, n):
    M = rng.normal(size=(count, n, n)) + 1j * rng.normal(size=(count, n, n))
    return M / np.linalg.norm(M, axis=(1, 2))[:, None, None]


@pytest.mark.parametrize("hermitian", [True, False])
def test_scaling_basis_is_orthonormal_hermitian_and_commutes_with_the_structure(hermitian):
    structure = block_structure([[-2, 0], [2, 2], [3, 0], [-1, 0]])
    sc = Scalings(structure, hermitian)
    E, F = sc.dense_d(), sc.dense_g()
    assert np.allclose(np.einsum("kij,lij->kl", np.conj(E), E).real, np.eye(sc.n_d))
    assert np.allclose(E, np.conj(np.swapaxes(E, 1, 2)))
    assert np.allclose(F, np.conj(np.swapaxes(F, 1, 2)))
    # the full block [2, 2] (slots 2-3) has D = d I and no G; real blocks have G
    full = E[:, 2:4, 2:4]
    assert np.allclose(full[:, 0, 1], 0) and np.allclose(full[:, 0, 0], full[:, 1, 1])
    assert np.allclose(F[:, 2:7, 2:7], 0)
    assert sc.n_d == (4 + 1 + 9 + 1 if hermitian else 2 + 1 + 3 + 1)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(3, 8, 4)) + 1j * rng.normal(size=(3, 8, 4))
    Z = rng.normal(size=(3, 8, 2)) + 1j * rng.normal(size=(3, 8, 2))
    assert np.allclose(sc.d_forms(X, Z), np.einsum("sap,kab,sbq->skpq", np.conj(X), E, Z))
    assert np.allclose(sc.g_forms(X, Z), np.einsum("sap,kab,sbq->skpq", np.conj(X), F, Z))
    assert np.allclose(sc.d_apply(X), np.einsum("kab,sbp->skap", E, X))
    x = rng.normal(size=(3, sc.n_d))
    assert np.allclose(sc.d_coordinates(sc.d_matrix(x)), x)


def _finite_differences(f, K, count, h):
    grad = np.zeros((count, K))
    hess = np.zeros((count, K, K))
    for k in range(K):
        ek = np.zeros((count, K))
        ek[:, k] = h
        grad[:, k] = (f(ek) - f(-ek)) / (2 * h)
        for m in range(K):
            em = np.zeros((count, K))
            em[:, m] = h
            hess[:, k, m] = (f(ek + em) - f(ek - em) - f(em - ek) + f(-ek - em)) / (4 * h * h)
    return grad, hess


@pytest.mark.parametrize(("blocks", "hermitian"), STRUCTURES)
def test_gradient_and_hessian_of_the_bound_match_finite_differences(blocks, hermitian):
    rng = np.random.default_rng(1)
    sc = Scalings(block_structure(blocks), hermitian)
    M = _random(rng, 3, sc.size)
    frame = random_frame(rng, sc, 3)
    K = sc.n_d + sc.n_g

    def top(z):
        moved = nt.moved(frame, sc, z[:, : sc.n_d], z[:, sc.n_d :])[0]
        return nt.evaluate(M, moved).top

    grad, hess = nt._smooth_terms(nt.evaluate(M, frame), sc)
    fd_grad, fd_hess = _finite_differences(top, K, 3, 1e-5)
    assert np.max(np.abs(fd_grad - grad)) < 1e-8 * np.max(np.abs(grad))
    assert np.max(np.abs(fd_hess - hess)) < 3e-5 * np.max(np.abs(hess))


@pytest.mark.parametrize(("blocks", "hermitian"), STRUCTURES)
def test_smoothed_bound_derivatives_match_finite_differences(blocks, hermitian):
    rng = np.random.default_rng(2)
    sc = Scalings(block_structure(blocks), hermitian)
    M = _random(rng, 3, sc.size)
    frame = random_frame(rng, sc, 3)
    K = sc.n_d + sc.n_g
    s = 0.05 * np.abs(nt.evaluate(M, frame).top)

    def smoothed(z):
        moved = nt.moved(frame, sc, z[:, : sc.n_d], z[:, sc.n_d :])[0]
        lam = nt.evaluate(M, moved).lam
        top = lam[:, -1]
        return top + s * np.log(np.sum(np.exp((lam - top[:, None]) / s[:, None]), axis=1))

    value, grad, hess = nt._smoothed_terms(nt.evaluate(M, frame), sc, s)
    fd_grad, fd_hess = _finite_differences(smoothed, K, 3, 1e-5)
    assert np.allclose(value, smoothed(np.zeros((3, K))), rtol=1e-13)
    assert np.max(np.abs(fd_grad - grad)) < 1e-8 * np.max(np.abs(grad))
    assert np.max(np.abs(fd_hess - hess)) < 3e-5 * np.max(np.abs(hess))
    # the sandwich lambda_max <= f <= lambda_max + s log N
    top = nt.evaluate(M, frame).top
    assert np.all(value >= top) and np.all(value <= top + s * np.log(sc.size) * (1 + 1e-12))


def test_frame_keeps_d_and_g_and_the_balanced_pencil_is_the_generalised_one():
    rng = np.random.default_rng(3)
    sc = Scalings(block_structure([[-2, 0], [2, 0], [1, 1]]), True)
    M = _random(rng, 4, sc.size)
    frame = random_frame(rng, sc, 4)
    D, G = frame.matrices()
    again = nt.frame_from(D.copy(), G.copy(), sc)
    assert np.allclose(nt.evaluate(M, again).lam, nt.evaluate(M, frame).lam, atol=1e-12)
    MH = np.conj(np.swapaxes(M, 1, 2))
    A = MH @ D @ M + 1j * (G @ M - MH @ G)
    reference = [
        np.max(np.linalg.eigvals(np.linalg.solve(d, a)).real) for a, d in zip(A, D, strict=True)
    ]
    assert np.allclose(nt.evaluate(M, frame).top, reference, rtol=1e-10)


def test_newton_reaches_ab13md_on_complex_and_mixed_diagonal_structures():
    slycot = pytest.importorskip("slycot")
    rng = np.random.default_rng(4)
    blocks = [[3, 3], [-1, 0], [-1, 0]]
    sc = Scalings(block_structure(blocks), True)
    M = _random(rng, 30, 5)
    eye = np.broadcast_to(np.eye(5, dtype=complex), M.shape).copy()
    start = nt.frame_from(eye, np.zeros_like(eye), sc)
    result = nt.minimise_bound(M, sc, start, 1e-12, 40, 1e-2)
    reference = np.array([slycot.ab13md(m, np.array([3, 1, 1]), np.array([2, 1, 1]))[0] for m in M])
    smooth = result.converged
    assert smooth.sum() >= 10
    # where Newton's method converged at a smooth point, the bound is AB13MD's (or lower)
    assert np.all(np.sqrt(result.bound[smooth]) <= reference[smooth] * (1 + 1e-6))
    assert np.all(np.sqrt(result.bound) >= 0)


def test_newton_without_step_extensions_reaches_the_same_optimum():
    """``extensions=0`` (the warm start's coarse solve) only drops the doubled-step trials: on
    the mixed class stack's coarse rows (every 8th, as that solve sees them; the trials change
    28 of the 125 trajectories), where both converge the bound is the same, and AB13MD's."""
    pytest.importorskip("slycot")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import mu_classes

    blocks, stack = mu_classes.class_stack("mixed")
    sc = Scalings(block_structure(blocks), True)
    M = stack[::8]
    M = M / np.linalg.norm(M, axis=(1, 2))[:, None, None]
    eye = np.broadcast_to(np.eye(M.shape[-1], dtype=complex), M.shape).copy()
    start = nt.frame_from(eye, np.zeros_like(eye), sc)
    plain = nt.minimise_bound(M, sc, start, 1e-10, 60, 5e-3, extensions=0)
    extended = nt.minimise_bound(M, sc, start, 1e-10, 60, 5e-3)
    assert np.sum(plain.bound != extended.bound) >= 10
    both = plain.converged & extended.converged
    assert both.sum() >= 80
    assert np.allclose(plain.bound[both], extended.bound[both], rtol=1e-6)
    reference = np.array([mu_classes.ab13md_bound(m, blocks)[0] for m in M[both]])
    assert np.all(np.sqrt(plain.bound[both]) <= reference * (1 + 1e-6))


def test_newton_does_not_stop_on_the_flat_limit_of_a_vanishing_d():
    """Started from a neighbour's optimum where a real scalar's D is 4e-7 of the largest (the
    mixed class stack's row 384, whose optimum lies there), row 381's bound is flat in log D of
    that block (it tends to a limit 0.45 % above the optimum as D -> 0, its derivatives
    vanishing with D): the decrement test alone stopped there, "converged". Newton's step
    raises that D, so the point is not an optimum: the method goes on to AB13MD's bound."""
    pytest.importorskip("slycot")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import mu_classes

    blocks, stack = mu_classes.class_stack("mixed")
    sc = Scalings(block_structure(blocks), True)
    M = stack[[381, 384]]
    M = M / np.linalg.norm(M, axis=(1, 2))[:, None, None]
    eye = np.broadcast_to(np.eye(5, dtype=complex), M.shape).copy()
    own = nt.minimise_bound(M, sc, nt.frame_from(eye, np.zeros_like(eye), sc), 1e-7, 40, 5e-3)
    # the neighbour's optimum: the last real scalar's D near zero
    assert nt.relative_d(own.frame, sc)[1, -1] < 1e-5
    assert own.converged[0]
    result = nt.minimise_bound(M[:1], sc, own.frame.take([1]), 1e-7, 40, 5e-3, flat_limits=True)
    reference, certified = mu_classes.ab13md_bound(M[0], blocks)
    assert certified
    assert result.converged[0]
    assert np.sqrt(result.bound[0]) <= reference * (1 + 1e-6)
    assert abs(result.bound[0] / own.bound[0] - 1) <= 1e-8


def test_newton_stops_creeping_rows_not_converged():
    """``creep``: from that iteration on, a row whose decrement fell by less than 10x over the
    last 4 iterations stops, not converged (the mixed class stack's rows 580-624, where a real
    block's D -> 0 along a curved valley). The other rows' trajectories are untouched (the
    same bounds, bitwise), and a stopped row's bound is the point reached so far on the same
    trajectory: no lower than the full pass's (every kept step lowers it), and a valid bound
    (not below AB13MD's)."""
    pytest.importorskip("slycot")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import mu_classes

    blocks, stack = mu_classes.class_stack("mixed")
    sc = Scalings(block_structure(blocks), True)
    M = stack[580:625]
    M = M / np.linalg.norm(M, axis=(1, 2))[:, None, None]
    eye = np.broadcast_to(np.eye(M.shape[-1], dtype=complex), M.shape).copy()
    start = nt.frame_from(eye, np.zeros_like(eye), sc)
    full = nt.minimise_bound(M, sc, start, 1e-7, 24, 5e-3, flat_limits=True)
    early = nt.minimise_bound(M, sc, start, 1e-7, 24, 5e-3, flat_limits=True, creep=14)
    stopped = ~early.converged & ~early.kink
    assert stopped.sum() > (~full.converged & ~full.kink).sum()
    assert np.all(full.converged[early.converged])
    assert np.array_equal(early.bound[early.converged], full.bound[early.converged])
    assert np.all(early.bound[stopped] >= full.bound[stopped] * (1 - 1e-12))
    reference = np.array([mu_classes.ab13md_bound(m, blocks)[0] for m in M])
    assert np.all(np.sqrt(early.bound) >= reference * (1 - 1e-8))
