"""The regrouped derivatives of the D-G bound against their dense formulas.

Newton's smoothing and the kink stage form the forms X^H E_k Z summed by parameter from their
entries (:mod:`flexsat.robust.scalings`), and the Hessians' terms from them. Each is
checked here against the formula it replaces, written densely with the basis matrices
(the products (E_k X)^H (E_l Z) and V^H E_k V over every basis matrix), on random cases of
every block class, to ~1e-10 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from frames import random_frame

from flexsat.robust import block_structure
from flexsat.robust import newton as nt
from flexsat.robust.scalings import Scalings

# every block class: real / complex scalars, repeated real and complex (full Hermitian and
# diagonal scalings), full blocks, mixed; and the drive-angle study's shape (8 + 2 real)
CASES = [
    ([[-1, 0], [-1, 0], [-1, 0]], True),
    ([[1, 0], [1, 0]], True),
    ([[-3, 0], [1, 0]], True),
    ([[-3, 0], [1, 0]], False),
    ([[3, 0], [-1, 0]], True),
    ([[3, 0], [-1, 0]], False),
    ([[2, 2], [1, 1], [3, 3]], True),
    ([[-2, 0], [2, 0], [2, 2], [-1, 0]], True),
    ([[-2, 0], [2, 0], [2, 2], [-1, 0]], False),
    ([[-8, 0], [-2, 0]], True),
]


def _random(rng: np.random.Generator, count: int, n: int) -> np.ndarray:
    M = rng.normal(size=(count, n, n)) + 1j * rng.normal(size=(count, n, n))
    return M / np.linalg.norm(M, axis=(1, 2))[:, None, None]


def _close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-10) -> bool:
    scale = max(np.max(np.abs(b), initial=0.0), 1e-300)
    return bool(np.max(np.abs(a - b), initial=0.0) <= rtol * scale)


# -- the dense formulas -------------------------------------------------------------------------


def _dense_forms(X: np.ndarray, E: np.ndarray, Z: np.ndarray) -> np.ndarray:
    return np.einsum("sap,kab,sbq->skpq", np.conj(X), E, Z)


def _dense_derivative_forms(eig: nt.Eigen, sc: Scalings, cols: np.ndarray):
    E, F = sc.dense_d(), sc.dense_g()
    V, W = eig.V, eig.W
    alpha_d = _dense_forms(W, E, W[:, :, cols])
    beta_d = _dense_forms(V, E, V[:, :, cols])
    alpha_g = 1j * (_dense_forms(V, F, W[:, :, cols]) - _dense_forms(W, F, V[:, :, cols]))
    alpha = np.concatenate([alpha_d, alpha_g], axis=1)
    beta = np.concatenate([beta_d, np.zeros_like(alpha_g)], axis=1)
    return alpha, beta


def _dense_gram(X: np.ndarray, Z: np.ndarray) -> np.ndarray:
    S, K = X.shape[:2]
    return np.einsum("skx,slx->skl", np.conj(X.reshape(S, K, -1)), Z.reshape(S, Z.shape[1], -1))


def _dense_second_order(eig: nt.Eigen, sc: Scalings, cols: np.ndarray, Y: np.ndarray):
    """Re sum_pq Y_qp ((E_k w_p)^H (E_l w_q) - l (E_k v_p)^H (E_l v_q)), symmetrised."""
    E = sc.dense_d()
    level = np.mean(eig.lam[:, cols], axis=1)
    Xw = np.einsum("kab,sbp->skap", E, eig.W[:, :, cols])
    Xv = np.einsum("kab,sbp->skap", E, eig.V[:, :, cols])
    H = np.einsum("skap,sqp,slaq->skl", np.conj(Xw), Y, Xw)
    H -= level[:, None, None] * np.einsum("skap,sqp,slaq->skl", np.conj(Xv), Y, Xv)
    H = np.real(H)
    return 0.5 * (H + np.swapaxes(H, 1, 2))


def _dense_smoothed(eig: nt.Eigen, sc: Scalings, smoothing: np.ndarray, weights, count: int):
    """The smoothed bound's gradient and Hessian, every term a product of the dense forms."""
    lam = eig.lam
    N = lam.shape[1]
    cols = np.arange(N - count, N)
    w = weights[:, cols]
    lc = lam[:, cols]
    alpha, beta = _dense_derivative_forms(eig, sc, cols)
    Ct = alpha - 0.5 * beta * (lam[:, None, :, None] + lc[:, None, None, :])
    diag = np.real(Ct[:, :, cols, np.arange(count)])
    grad = np.einsum("skp,sp->sk", diag, w)
    wj, wi = weights[:, :, None], w[:, None, :]
    x = np.abs(lam[:, :, None] - lc[:, None, :]) / smoothing[:, None, None]
    ratio = np.where(x > 1e-12, -np.expm1(-x) / np.where(x > 1e-12, x, 1.0), 1.0)
    Gamma = np.maximum(wj, wi) * ratio / smoothing[:, None, None]
    twice = np.ones((N, count))
    twice[: N - count] = 2.0
    Gamma = Gamma * twice
    H = np.real(_dense_gram(Ct * Gamma[:, None], Ct))
    H -= grad[:, :, None] * grad[:, None, :] / smoothing[:, None, None]
    X = _dense_gram(beta * w[:, None, None, :], alpha)
    H -= np.real(X + np.swapaxes(X, 1, 2))
    factor = w[:, None, :] * (1.5 * lc[:, None, :] + 0.5 * lam[:, :, None])
    H += np.real(_dense_gram(beta * factor[:, None], beta))
    E = sc.dense_d()
    Xw = np.einsum("kab,sbp->skap", E, eig.W[:, :, cols])
    Xv = np.einsum("kab,sbp->skap", E, eig.V[:, :, cols])
    extra = _dense_gram(Xw * w[:, None, None, :], Xw)
    extra -= _dense_gram(Xv * (w * lc)[:, None, None, :], Xv)
    H[:, : sc.n_d, : sc.n_d] += np.real(extra)
    return grad, 0.5 * (H + np.swapaxes(H, 1, 2))


def _dense_smooth(eig: nt.Eigen, sc: Scalings):
    """Gradient and Hessian of lambda_max (simple top), dense forms."""
    N = eig.lam.shape[1]
    top = eig.top
    alpha, beta = _dense_derivative_forms(eig, sc, np.array([N - 1]))
    p = alpha[:, :, :, 0] - top[:, None, None] * beta[:, :, :, 0]
    grad = np.real(p[:, :, -1])
    b = np.real(beta[:, :, -1, 0])
    q = p[:, :, :-1] / np.sqrt(top[:, None] - eig.lam[:, :-1])[:, None, :]
    hess = 2 * np.real(np.einsum("skj,slj->skl", np.conj(q), q))
    hess -= grad[:, :, None] * b[:, None, :] + b[:, :, None] * grad[:, None, :]
    Y = np.ones((len(top), 1, 1), complex)
    hess[:, : sc.n_d, : sc.n_d] += _dense_second_order(eig, sc, np.array([N - 1]), Y)
    return grad, hess


# -- the checks ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("blocks", "hermitian"), CASES)
def test_forms_equal_the_dense_formulas(blocks, hermitian):
    rng = np.random.default_rng(11)
    sc = Scalings(block_structure(blocks), hermitian)
    N = sc.size
    E, F = sc.dense_d(), sc.dense_g()
    X = rng.normal(size=(3, N, N)) + 1j * rng.normal(size=(3, N, N))
    Z = rng.normal(size=(3, N, 2)) + 1j * rng.normal(size=(3, N, 2))
    assert _close(sc.d_forms(X, Z), _dense_forms(X, E, Z))
    assert _close(sc.g_forms(X, Z), _dense_forms(X, F, Z))


@pytest.mark.parametrize(("blocks", "hermitian"), CASES)
def test_smoothed_and_smooth_derivatives_equal_the_dense_formulas(blocks, hermitian):
    rng = np.random.default_rng(12)
    sc = Scalings(block_structure(blocks), hermitian)
    M = _random(rng, 4, sc.size)
    eig = nt.evaluate(M, random_frame(rng, sc, 4))
    N = sc.size
    for cols in (np.array([N - 1]), np.arange(max(N - 3, 0), N)):
        alpha, beta = nt.derivative_forms(eig, sc, cols)
        dense_alpha, dense_beta = _dense_derivative_forms(eig, sc, cols)
        assert _close(alpha, dense_alpha) and _close(beta, dense_beta)
        shape = (4, cols.size, cols.size)
        Y = rng.normal(size=shape) + 1j * rng.normal(size=shape)
        Y = Y @ np.conj(np.swapaxes(Y, 1, 2))
        assert _close(nt.second_order(eig, sc, cols, Y), _dense_second_order(eig, sc, cols, Y))
    grad, hess = nt._smooth_terms(eig, sc)
    dense_grad, dense_hess = _dense_smooth(eig, sc)
    assert _close(grad, dense_grad) and _close(hess, dense_hess)
    # smoothings from one where every eigenvalue counts to one where only the top few do
    for factor in (1.0, 0.05, 1e-3):
        s = factor * np.abs(eig.top)
        lam = eig.lam
        weights = np.exp((lam - lam[:, -1:]) / s[:, None])
        weights /= np.sum(weights, axis=1, keepdims=True)
        for count in sorted({1, min(3, N), N}):
            grad, hess = nt._smoothed_derivatives(eig, sc, s, weights, count)
            dense_grad, dense_hess = _dense_smoothed(eig, sc, s, weights, count)
            assert _close(grad, dense_grad) and _close(hess, dense_hess)


@pytest.mark.parametrize(("blocks", "hermitian"), [CASES[3], CASES[-1]])
def test_a_retry_from_the_handed_on_terms_is_the_retry_that_forms_them(blocks, hermitian):
    # the smoothing continuation hands a call's final decomposition and derivatives to its
    # retry at the same smoothing: the same iteration as forming them again, to the last bit
    rng = np.random.default_rng(13)
    sc = Scalings(block_structure(blocks), hermitian)
    M = _random(rng, 4, sc.size)
    frame = random_frame(rng, sc, 4)
    s = 1e-3 * np.abs(nt.evaluate(M, frame).top)
    first = nt.minimise_bound(M, sc, frame, 1e-12, 2, smoothing=s)
    known = np.array([True, False, True, True])
    handed = nt.minimise_bound(
        M,
        sc,
        first.frame,
        1e-12,
        3,
        smoothing=s,
        eig=first.eig,
        terms=first.terms.take(np.arange(4), known=known),
    )
    again = nt.minimise_bound(M, sc, first.frame, 1e-12, 3, smoothing=s)
    assert np.array_equal(handed.bound, again.bound)
    assert np.array_equal(handed.frame.L, again.frame.L)
    assert np.array_equal(handed.terms.U, again.terms.U)
