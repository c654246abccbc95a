"""Newton's method on the D-G bound: derivatives against finite differences, the kink SQP and
the dual bound against independent optima (slycot's AB13MD, the method of centres)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from flexsat.robust import mu
from flexsat.robust import newton as nt

mu_module = importlib.import_module("flexsat.robust.mu")

# slot patterns for blocks [3x3 full, real scalar, real scalar]: D on (0-2), 3, 4; G on 3, 4
PD = np.array([[1, 1, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1.0]])
PG = np.array([[0, 0, 0, 1, 0], [0, 0, 0, 0, 1.0]])
BLOCKS = [[3, 3], [-1, 0], [-1, 0]]


def _random(rng, count, n=5):
    return rng.normal(size=(count, n, n)) + 1j * rng.normal(size=(count, n, n))


def _eigen(M, d, g):
    C, s, Mh = nt._balanced(M, d, g, PD, PG)
    lam, V = np.linalg.eigh(C)
    return lam, V / s[:, :, None], (Mh @ V) / s[:, :, None]


def _bound(M, x):
    return _eigen(M, x[:, :3], x[:, 3:])[0][:, -1]


def test_balanced_pencil_is_the_generalised_eigenproblem():
    rng = np.random.default_rng(1)
    M = _random(rng, 6)
    d, g = rng.uniform(0.5, 2.0, (6, 3)), rng.normal(size=(6, 2))
    D, G = np.array([np.diag(x @ PD) for x in d]), np.array([np.diag(x @ PG) for x in g])
    MH = np.conj(np.swapaxes(M, 1, 2))
    A = MH @ D @ M + 1j * (G @ M - MH @ G)
    reference = [
        np.max(np.linalg.eigvals(np.linalg.solve(Di, Ai)).real) for Ai, Di in zip(A, D, strict=True)
    ]
    assert np.allclose(_bound(M, np.hstack([d, g])), reference, rtol=1e-12)


def test_gradient_and_hessian_of_the_bound_match_finite_differences():
    rng = np.random.default_rng(3)
    M = _random(rng, 4)
    x = np.hstack([rng.uniform(0.5, 2.0, (4, 3)), rng.normal(size=(4, 2))])
    value, grad, hess = nt._max_terms(*_eigen(M, x[:, :3], x[:, 3:]), PD, PG)
    h = 1e-6
    fd_grad, fd_hess = np.zeros_like(grad), np.zeros_like(hess)
    for k in range(5):
        e = np.zeros(5)
        e[k] = h
        up, down = x + e, x - e
        fd_grad[:, k] = (_bound(M, up) - _bound(M, down)) / (2 * h)
        g_up = nt._max_terms(*_eigen(M, up[:, :3], up[:, 3:]), PD, PG)[1]
        g_down = nt._max_terms(*_eigen(M, down[:, :3], down[:, 3:]), PD, PG)[1]
        fd_hess[:, :, k] = (g_up - g_down) / (2 * h)
    assert np.allclose(value, _bound(M, x))
    assert np.max(np.abs(fd_grad - grad)) < 1e-7 * np.max(np.abs(grad))
    assert np.max(np.abs(fd_hess - hess)) < 1e-6 * np.max(np.abs(hess))


def test_kink_model_predicts_the_top_pair_and_its_hessian_matches_finite_differences():
    rng = np.random.default_rng(5)
    M = _random(rng, 3)
    d, g = rng.uniform(0.5, 2.0, (3, 3)), rng.normal(size=(3, 2))
    lam, Vg, AV = _eigen(M, d, g)
    alpha, beta = nt._pair_terms(Vg, AV, PD, PG)
    nu = 0.3 * rng.normal(size=(3, 3))
    H, g0, Jc, residual = nt._kink_model(lam, Vg, AV, PD, PG, nu)
    Y = 0.5 * np.eye(2) + np.einsum("sa,aij->sij", nu, nt._PAULI)
    c, r = [3, 4], [0, 1, 2]
    mean, spread = 0.5 * (lam[:, -1] + lam[:, -2]), 0.5 * (lam[:, -2] - lam[:, -1])
    delta = np.zeros((3, 2, 2))
    delta[:, 0, 0], delta[:, 1, 1] = spread, -spread

    def Z(dx):
        """The second-order 2 x 2 model of the top pair, written out independently."""
        al, be = np.einsum("sk,skij->sij", dx, alpha), np.einsum("sk,skij->sij", dx, beta)
        E1 = al[:, c][:, :, c] - mean[:, None, None] * be[:, c][:, :, c]
        bc = be[:, c][:, :, c]
        cr = (al - mean[:, None, None] * be)[:, c][:, :, r]
        T = np.einsum("sir,sjr,sr->sij", cr, np.conj(cr), 1 / (mean[:, None] - lam[:, r]))
        linear = E1 - 0.5 * (bc @ delta + delta @ bc)
        return mean[:, None, None] * np.eye(2) + delta + linear + T - 0.5 * (bc @ E1 + E1 @ bc)

    # its eigenvalues follow the true top pair to second order
    errors = []
    for h in (1e-3, 1e-4):
        dx = h * rng.normal(size=(3, 5))
        dx[:, 0] = 0
        true = _eigen(M, d + dx[:, :3], g + dx[:, 3:])[0][:, -2:]
        errors.append(np.max(np.abs(np.linalg.eigvalsh(Z(dx)) - true)))
    assert errors[1] < errors[0] / 50
    # the Hessian of tr(Y Z) and the Jacobian of its Bloch components
    h = 1e-4
    fd = np.zeros_like(H)
    fd_J, fd_g0 = np.zeros_like(Jc), np.zeros_like(g0)
    for k in range(5):
        for m in range(5):
            ek, em = np.zeros(5), np.zeros(5)
            ek[k], em[m] = h, h

            def f(a, b, ek=ek, em=em):
                return np.real(np.einsum("sij,sji->s", Y, Z(np.tile(a * ek + b * em, (3, 1)))))

            fd[:, k, m] = (f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / (4 * h * h)
        ek = np.zeros(5)
        ek[k] = h
        diff = Z(np.tile(ek, (3, 1))) - Z(np.tile(-ek, (3, 1)))
        fd_J[:, :, k] = np.real(np.einsum("aij,sji->sa", nt._PAULI, diff)) / (4 * h)
        fd_g0[:, k] = np.real(np.einsum("sii->s", diff)) / (4 * h)
    assert np.max(np.abs(fd - H)) < 1e-6 * np.max(np.abs(H))
    assert np.max(np.abs(fd_J - Jc)) < 1e-8 and np.max(np.abs(fd_g0 - g0)) < 1e-8
    assert np.allclose(residual[:, 2], spread) and np.allclose(residual[:, :2], 0)


def _lightly_damped(omega, seed=0):
    """5 x 5 frequency response of ten lightly damped modes (the benchmark's kind)."""
    rng = np.random.default_rng(seed)
    w = np.logspace(np.log10(0.5), np.log10(50.0), 10)
    zeta = rng.uniform(0.005, 0.02, size=10)
    B, C = rng.normal(size=(10, 5)), rng.normal(size=(5, 10))
    s = 1j * omega[:, None]
    modal = 1.0 / (s**2 + 2 * zeta * w * s + w**2)
    return np.einsum("im,fm,mj->fij", C * w, modal, B) + 0.1 * rng.normal(size=(5, 5))


def _scaled(M):
    structure = mu_module.block_structure(BLOCKS, M.shape[-2:])
    Mp = structure.pad(M.astype(complex))
    return Mp / np.sqrt(np.sum(np.abs(Mp) ** 2, axis=(1, 2)))[:, None, None]


def _centres_optimum(M):
    """The optimal bound squared by the method of centres alone, at a tight tolerance."""
    structure = mu_module.block_structure(BLOCKS, M.shape[-2:])
    basis = mu_module._ScalingBasis(structure)
    d0 = mu_module._osborne(M, structure)
    upper = mu_module._bounds_by_centres(M, basis, d0, 1e-8, 300)[0]
    return upper**2


def test_kink_sqp_and_smooth_newton_reach_the_optimum_and_duality_certifies_it():
    M = _scaled(_lightly_damped(np.logspace(-1, 2, 240)))
    structure = mu_module.block_structure(BLOCKS, M.shape[-2:])
    basis = mu_module._ScalingBasis(structure)
    x0 = basis.start(mu_module._osborne(M, structure))
    first = nt.minimise_bound(M, PD, PG, x0[:, :3], x0[:, 3:], 1e-10, 40, 1e-2)
    kinks = np.flatnonzero(first.kink)
    assert 5 <= kinks.size < 120  # real blocks make kinks common, but not the rule
    sqp = nt.minimise_kink(M[kinks], PD, PG, first.d[kinks], first.g[kinks], 1e-10, 20)
    optimum = _centres_optimum(M[kinks])
    best = np.minimum(sqp.bound, first.bound[kinks])
    # every bound is an upper bound on the optimum; the SQP reaches it where it converged
    assert np.all(best >= optimum * (1 - 1e-6))
    assert sqp.converged.mean() > 0.6
    assert np.all(np.abs(sqp.bound[sqp.converged] / optimum[sqp.converged] - 1) < 1e-6)
    # weak duality: never above the optimum, and tight (within 1e-4) at most converged kinks
    gamma = nt.dual_bound(M[kinks], PD, PG, nt.top_pair(M[kinks], sqp.d, sqp.g, PD, PG))
    assert np.all(gamma <= optimum * (1 + 1e-9))
    assert np.mean(gamma[sqp.converged] >= (1 - 1e-4) * optimum[sqp.converged]) > 0.8
    # smooth rows: Newton's own optimum, to 1e-8 of the method of centres
    smooth = np.flatnonzero(first.converged)[::8]
    assert np.all(np.abs(first.bound[smooth] / _centres_optimum(M[smooth]) - 1) < 1e-6)


@pytest.mark.parametrize(
    "blocks",
    [
        [[3, 3], [-1, 0], [-1, 0]],
        [[-1, 0], [-1, 0], [-1, 0], [2, 2]],
        [[2, 3], [-1, 0], [1, 2]],
        [[-1, 0], [-1, 0], [2, 2], [1, 1], [1, 1]],
    ],
)
def test_newton_path_is_at_least_as_tight_as_the_method_of_centres(blocks, monkeypatch):
    rng = np.random.default_rng(21)
    rows = sum(abs(r) if c == 0 else c for r, c in blocks)
    cols = sum(abs(r) for r, c in blocks)
    M = rng.normal(size=(40, rows, cols)) + 1j * rng.normal(size=(40, rows, cols))
    M[20:, :, 0] *= 1e-3  # badly scaled rows too
    fast = mu(M, blocks)
    monkeypatch.setattr(mu_module, "_newton_applies", lambda basis: False)
    centres = mu(M, blocks)
    assert np.all(fast.upper <= centres.upper * (1 + 1e-4))
    assert np.all(fast.lower <= fast.upper)
    # the certificate of every bound holds
    Mp = fast.structure.pad(M.astype(complex))
    MH = np.conj(np.swapaxes(Mp, 1, 2))
    lmi = (
        MH @ fast.D @ Mp
        + 1j * (fast.G @ Mp - MH @ fast.G)
        - fast.upper[:, None, None] ** 2 * fast.D
    )
    top = np.linalg.eigvalsh(0.5 * (lmi + np.conj(np.swapaxes(lmi, 1, 2))))[:, -1]
    assert np.all(top <= 1e-7 * fast.upper**2)
