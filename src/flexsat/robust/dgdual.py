"""A lower bound on the D-G optimum from a dual certificate.

The D-G upper bound of mu is (the square root of) the optimum of the generalised eigenvalue
problem

    beta* = inf { beta : A(D, G) <= beta D, D >= 0, D != 0 },   A = M^H D M + j (G M - M^H G),

D and G in the span of :class:`flexsat.robust.scalings.Scalings`. A Hermitian W > 0 with

- <W, j (F M - M^H F)> = 0 for every G basis matrix F (G then drops out of <W, A>), and
- Z - gamma W in the dual cone of the admissible D on every block, Z = M W M^H (for a full
  Hermitian D block, (Z - gamma W)_bb >= 0 in the Loewner order; for D = d I on a block,
  tr (Z - gamma W)_bb >= 0; for a diagonal layout, every diagonal entry of the block),

proves beta* >= gamma (weak duality): for any admissible D >= 0, D != 0 and any G,
<W, A(D, G)> = <Z, D> >= gamma <W, D> > 0, so A <= beta D needs beta >= gamma. A certificate
with beta* >= gamma within a small fraction of a certified upper bound proves that bound
optimal among the D-G bounds to that fraction: no solver can lower it further.

The check is done in floating point with explicit allowances: W is corrected onto the G
conditions by the least-norm step (a Gram solve), the residual left bounds the distance rho to
an exactly admissible W* (||W* - W||_F <= ||residual|| / sqrt(lambda_min(Gram))), and gamma is
kept only where W's smallest eigenvalue exceeds rho and each block's cone test passes with
room for rho (||M||^2 + gamma) plus the rounding of forming M W M^H.
"""

from __future__ import annotations

import numpy as np

from flexsat.robust.scalings import Scalings, hermitian

__all__ = ["dual_lower_bound"]

_EPS = np.finfo(float).eps
# how much of the raw dual value is given up for the test's allowances (relative), beyond
# what they need: the largest gamma is not wanted, a safe one is
_BACKOFF = 1e-9
# the Gram matrix of the G conditions must be this well conditioned (relative to its largest
# eigenvalue) for the residual's bound to mean anything
_GRAM_CONDITION = 1e-12


def _adjoint(X: np.ndarray) -> np.ndarray:
    return np.conj(np.swapaxes(X, -1, -2))


def _cones(scalings: Scalings) -> list[tuple[slice, str]]:
    """Each block's slots and the kind of its D cone: "psd" (full Hermitian D block), "diag"
    (diagonal D block) or "trace" (D = d I)."""
    out = []
    for blk, ds, _ in scalings.blocks:
        n = ds.stop - ds.start
        r = blk.size
        if r == 1 or n == 1:
            kind = "trace"
        elif n == r * r:
            kind = "psd"
        else:
            kind = "diag"
        out.append((blk.slots, kind))
    return out


def dual_lower_bound(M: np.ndarray, scalings: Scalings, W: np.ndarray) -> np.ndarray:
    """The lower bound on the D-G optimum beta* (on mu^2) that a dual matrix W proves for M.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices (square layout of the structure).
    scalings : Scalings
        The structure's D and G basis (the bound is of these scalings: full Hermitian or
        diagonal).
    W : ndarray, shape (S, N, N)
        Candidate dual matrices (Hermitian positive definite; any scale).

    Returns
    -------
    ndarray, shape (S,)
        gamma with beta* >= gamma for each matrix, verified with allowances for rounding; 0
        where W proves nothing (not definite, G conditions ill-posed, no positive gamma).
    """
    S, N, _ = M.shape
    W = hermitian(np.asarray(W, complex))
    tr = np.real(np.einsum("sii->s", W))
    ok = np.isfinite(tr) & (tr > 0) & np.all(np.isfinite(M), axis=(1, 2))
    W = W / np.where(ok, tr, 1.0)[:, None, None]
    W = np.where(ok[:, None, None], W, np.eye(N) / N)
    MH = _adjoint(M)
    norm_M = np.linalg.norm(M, axis=(1, 2))  # >= ||M||_2
    rho = np.zeros(S)
    if scalings.n_g:
        F = scalings.dense_g()
        H = hermitian(1j * (F[None] @ M[:, None] - MH[:, None] @ F[None]))
        flat = H.reshape(S, scalings.n_g, N * N)
        gram = np.real(flat @ _adjoint(flat))
        g_eig = np.linalg.eigvalsh(gram)
        well = g_eig[:, 0] > _GRAM_CONDITION * np.maximum(g_eig[:, -1], 1e-300)
        ok &= well
        gram = np.where(well[:, None, None], gram, np.eye(scalings.n_g))

        def residual(W: np.ndarray) -> np.ndarray:
            return np.real(flat @ np.conj(W.reshape(S, N * N, 1)))[..., 0]

        for _ in range(2):
            c = residual(W)
            a = np.linalg.solve(gram, -c[..., None])[..., 0]
            W = hermitian(W + np.einsum("sk,skij->sij", a, H))
        c = residual(W)
        # the residual's own rounding: each of its N^2 terms to eps |W_ij| |H_ij|
        size_H = np.sqrt(np.maximum(g_eig[:, -1], 0.0))
        c_error = 2 * N * N * _EPS * size_H * np.linalg.norm(W, axis=(1, 2))
        rho = (np.linalg.norm(c, axis=1) + c_error) / np.sqrt(np.where(well, g_eig[:, 0], 1.0))
        rho *= 2
    # W* = W + (a Hermitian correction of Frobenius norm <= rho) must be definite
    w_min = np.linalg.eigvalsh(W)[:, 0]
    ok &= w_min > rho + 4 * N * _EPS
    Z = hermitian(M @ W @ MH)
    # rounding of Z (each entry a sum of N^2 products |M| |W| |M|) and of W's eigenvalues
    aM = np.abs(M)
    z_error = (
        2 * (N + 2) * _EPS * np.linalg.norm(aM @ np.abs(W) @ np.swapaxes(aM, 1, 2), axis=(1, 2))
    )
    gamma = np.full(S, np.inf)
    cones = _cones(scalings)
    # the largest gamma of each block's test
    for slots, kind in cones:
        Zb, Wb = Z[:, slots, slots], W[:, slots, slots]
        if kind == "psd":
            w, U = np.linalg.eigh(Wb)
            good = w[:, 0] > 0
            T = U / np.sqrt(np.where(good[:, None], w, 1.0))[:, None, :]
            C = hermitian(_adjoint(T) @ Zb @ T)
            g = np.where(good, np.linalg.eigvalsh(C)[:, 0], 0.0)
        elif kind == "diag":
            zd = np.real(np.einsum("sii->si", Zb))
            wd = np.real(np.einsum("sii->si", Wb))
            g = np.min(zd / np.maximum(wd, 1e-300), axis=1)
        else:
            g = np.real(np.einsum("sii->s", Zb)) / np.maximum(
                np.real(np.einsum("sii->s", Wb)), 1e-300
            )
        gamma = np.minimum(gamma, g)
    gamma = np.where(ok & np.isfinite(gamma), gamma, 0.0)

    # the allowance each block's test must clear at gamma: the correction to W* (rho times
    # ||M||^2 + gamma in the 2-norm), Z's rounding and the eigenvalue's
    def allowance(gamma: np.ndarray, r: int) -> np.ndarray:
        spread = norm_M**2 + gamma
        return r * (rho * spread + z_error + 4 * (N + 2) * _EPS * spread)

    # back off gamma by what the allowance costs at the block's rate (its W's smallest
    # eigenvalue: the test's slope in gamma is at least that), then test there
    for slots, kind in cones:
        Wb = W[:, slots, slots]
        r = slots.stop - slots.start
        if kind == "psd":
            slope = np.linalg.eigvalsh(Wb)[:, 0]
        elif kind == "diag":
            slope = np.min(np.real(np.einsum("sii->si", Wb)), axis=1)
        else:
            slope = np.real(np.einsum("sii->s", Wb))
        with np.errstate(all="ignore"):
            gamma = gamma - 2 * allowance(gamma, r) / slope
        gamma = np.where(np.isfinite(gamma) & (slope > 0), gamma, 0.0)
    gamma = gamma * (1 - _BACKOFF)
    for slots, kind in cones:
        r = slots.stop - slots.start
        X = Z[:, slots, slots] - gamma[:, None, None] * W[:, slots, slots]
        if kind == "psd":
            value = np.linalg.eigvalsh(hermitian(X))[:, 0]
        elif kind == "diag":
            value = np.min(np.real(np.einsum("sii->si", X)), axis=1)
        else:
            value = np.real(np.einsum("sii->s", X))
        ok &= value > allowance(gamma, r)
    return np.where(ok & (gamma > 0), gamma, 0.0)
