"""Kinks of the D-G upper bound of mu: sequential quadratic programming on the top cluster, and
the dual test of optimality, for any block structure, vectorised over a stack.

Where the optimum of lambda(D, G) = lambda_max(M^H D M + j (G M - M^H G), D) is a kink, the top
p eigenvalues of the pencil meet there and lambda is not differentiable. In the eigenbasis V of
the balanced matrix at the current point (:mod:`flexsat.robust.newton`: local coordinates x, D
parameter 0 held) the cluster's eigenvalues are, to second order, those of the p x p matrix

    Z(x) = l I + Delta + E1(x) + T(x) - (B(x) Delta + Delta B(x)) / 2
           - (B(x) E1(x) + E1(x) B(x)) / 2 + (the curvature of exp(X) in the D parameters),

l the cluster's mean, Delta = diag(lambda_c - l), E1 = A_cc - l B_cc (first derivatives of the
pencil on the cluster), T = sum_r c_r c_r^H / (l - lambda_r) over the other eigenvectors r,
c_r = (A - l B)_cr (a Schur complement about the cluster). :func:`minimise_cluster` minimises
tr(Z) / p subject to Z = t I (the multiplicity kept: p^2 - 1 real conditions tr(sigma_a Z) = 0
on an orthonormal traceless Hermitian basis sigma_a) by Newton steps on the Lagrangian tr(Y Z),
Y = I / p + sum nu_a sigma_a, carried from one cluster basis to the next (Overton 1988, Overton
and Womersley 1993: quadratic convergence once the multiplicity is right).

The dual test (:func:`dual_bound`): with W = U Y U^H >= 0 (U the cluster's generalised
eigenvectors in M's coordinates), if tr(W dA/dG_l) = 0 for every G parameter then for every
D > 0 and G,

    lambda(D, G) >= tr(W A) / tr(W D) = sum_b tr(D_b P_b) / sum_b tr(D_b Q_b) >= min_b gamma_b,

P = M W M^H, Q = W, gamma_b the least ratio over the block's own D scalings (tr P_b / tr Q_b for a
full block, the least generalised eigenvalue of (P_b, Q_b) for a repeated scalar with full
Hermitian D, the least of the diagonal ratios with diagonal D). So min_b gamma_b bounds the
optimum from below (weak duality), and the gap to lambda tells how far the point is from it,
whatever the optimum is: smooth (p = 1), a kink (p >= 2), or approached only in the limit of a D
block -> 0 (that block's gamma_b then exceeds lambda). Y is the multiplier of
:func:`minimise_cluster`, or the PSD matrix that best meets the stationarity conditions on the
cluster (:func:`cluster_multiplier`). Nothing here knows about spacecraft.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from flexsat.robust.newton import (
    Eigen,
    Frame,
    _bloch,
    _split,
    d_floors,
    derivative_forms,
    evaluate,
    floor_steps,
    gram,
    moved,
    relative_d,
    second_order,
)
from flexsat.robust.scalings import Scalings, hermitian

__all__ = [
    "ClusterResult",
    "cluster_multiplier",
    "dual_bound",
    "minimise_cluster",
    "pair_proved",
    "proved",
    "traceless",
]

_TINY = 1e-300
# a multiplier whose least eigenvalue is above -_PSD times its largest is taken for PSD; the
# relative regularisation of the multipliers in the KKT systems
_PSD = 1e-6
_STABILISE = 1e-8
# pair_proved tries every subset of the D parameters' half-spaces: up to 2^this of them
_PAIR_PARAMETERS = 8
# minimise_cluster's dual test (``prove``) every this many steps (on the odd ones): a row proved
# a step later has taken one more step first, never to a higher bound (the best point is kept)
_PROVE_EVERY = 2


@functools.cache
def traceless(p: int) -> np.ndarray:
    """An orthonormal basis (Frobenius) of the traceless Hermitian p x p matrices: the
    generalised Gell-Mann matrices, normalised (built once per p, read-only: the dual test
    asks for it at every call).

    Parameters
    ----------
    p : int
        The side of the matrices.

    Returns
    -------
    ndarray, shape (p^2 - 1, p, p)
    """
    out = []
    h = np.sqrt(0.5)
    for i in range(p):
        for j in range(i + 1, p):
            S = np.zeros((p, p), complex)
            S[i, j] = S[j, i] = h
            out.append(S)
            A = np.zeros((p, p), complex)
            A[i, j], A[j, i] = -1j * h, 1j * h
            out.append(A)
    for k in range(1, p):
        d = np.zeros(p)
        d[:k] = 1.0
        d[k] = -k
        out.append(np.diag(d / np.linalg.norm(d)).astype(complex))
    basis = np.array(out).reshape(-1, p, p)
    basis.flags.writeable = False
    return basis


@dataclass(frozen=True)
class _Model:
    """The cluster's second-order model at a point, reduced coordinates (D parameter 0 held).

    g0 (S, F): gradient of tr(Z) / p; J (S, p^2 - 1, F) and h (S, p^2 - 1): the conditions
    tr(sigma_a Z) = 0 linearised; H (S, F, F): Hessian of tr(Y Z).
    """

    g0: np.ndarray
    J: np.ndarray
    h: np.ndarray
    H: np.ndarray


def _first_order(
    eig: Eigen, scalings: Scalings, p: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """alpha, beta (S, K, N, p) on the cluster, its mean l (S,), Delta's diagonal (S, p) and
    E1' = E1 - (B Delta + Delta B) / 2 (S, K, p, p), E1'[k, i, q] = v_i^H (...)_k v_q."""
    N = eig.lam.shape[1]
    cols = np.arange(N - p, N)
    alpha, beta = derivative_forms(eig, scalings, cols)
    lc = eig.lam[:, cols]
    level = np.mean(lc, axis=1)
    delta = lc - level[:, None]
    b_cc = beta[:, :, cols, :]
    E1 = alpha[:, :, cols, :] - level[:, None, None, None] * b_cc
    E1p = E1 - 0.5 * (b_cc * delta[:, None, None, :] + delta[:, None, :, None] * b_cc)
    return alpha, beta, level, delta, E1p


def _model(eig: Eigen, scalings: Scalings, p: int, Y: np.ndarray, sigma: np.ndarray) -> _Model:
    """:class:`_Model` at the point of ``eig`` for cluster multipliers Y (S, p, p)."""
    N = eig.lam.shape[1]
    cols, rest = np.arange(N - p, N), np.arange(N - p)
    alpha, beta, level, delta, E1p = _first_order(eig, scalings, p)
    b_cc = beta[:, :, cols, :]
    E1 = alpha[:, :, cols, :] - level[:, None, None, None] * b_cc
    # tr(E1'_k) / p, and the conditions tr(sigma_a Z): Z_iq = v_i^H Z v_q, tr(S Z) = S_qi Z_iq
    g0 = np.real(np.einsum("skii->sk", E1p)) / p
    J = np.real(np.einsum("aqi,skiq->sak", sigma, E1p))
    h = np.real(np.einsum("aqi,siq->sa", sigma, np.eye(p) * delta[:, :, None]))
    # T: sum_r conj(c[k, r, q]) Y[q', q] c[l, r, q'] / (l - lambda_r), c = (A - l B)_rc
    c = alpha[:, :, rest, :] - level[:, None, None, None] * beta[:, :, rest, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / (level[:, None] - eig.lam[:, rest])
    inverse = np.where(np.isfinite(inverse), inverse, 0.0)
    cY = (c @ Y[:, None]) * inverse[:, None, :, None]
    H = 2 * np.real(gram(c, cY))
    # -tr(Y (B E1 + E1 B)) / 2 over the pairs (k, l): tr(Y B_k E1_l) = sum Y_ji B_k,ij' E1_l,j'i
    YB = Y[:, None] @ b_cc  # (S, K, p, p)
    YE = Y[:, None] @ E1
    cross = np.einsum("skij,slji->skl", YB, E1) + np.einsum("skij,slji->skl", YE, b_cc)
    cross = np.real(cross)
    H -= 0.5 * (cross + np.swapaxes(cross, 1, 2))
    H[:, : scalings.n_d, : scalings.n_d] += second_order(eig, scalings, cols, Y)
    H = 0.5 * (H + np.swapaxes(H, 1, 2))
    return _Model(g0[:, 1:], J[:, :, 1:], h, H[:, 1:, 1:])


@dataclass(frozen=True)
class ClusterResult:
    """Where :func:`minimise_cluster` stopped, for every matrix of the stack.

    Attributes
    ----------
    bound : ndarray, shape (S,)
        Certified lambda_max at the best point (a bound on mu squared).
    frame : Frame
        The best point.
    multiplier : ndarray, shape (S, p, p)
        The cluster multiplier Y there (trace 1), in the basis of the top p eigenvectors.
    converged : ndarray of bool, shape (S,)
        The step and the cluster's spread fell below the tolerance.
    eig : Eigen
        The balanced matrix's eigen-decomposition at the best point (``evaluate(M, frame)``).
    """

    bound: np.ndarray
    frame: Frame
    multiplier: np.ndarray
    converged: np.ndarray
    eig: Eigen


def minimise_cluster(
    M: np.ndarray,
    scalings: Scalings,
    frame: Frame,
    p: int,
    tol: float,
    max_steps: int,
    prove: float | None = None,
    eig: Eigen | None = None,
) -> ClusterResult:
    """Minimise lambda_max where the top ``p`` eigenvalues meet at the optimum, by sequential
    quadratic programming on the cluster's model (module docstring).

    Full steps are taken (lambda_max may rise on the way: the Maratos effect) and the best
    point is kept; a step that raises the bound by more than a tenth sends the row back to its
    best point with a damped Hessian.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        Square layout of the matrices.
    scalings : Scalings
        Basis of D and G.
    frame : Frame
        Where to start (near the kink).
    p : int
        The cluster's size, 2 <= p <= N.
    tol : float
        A row stops when its step (largest coordinate) and the cluster's relative spread are
        below ``tol``.
    max_steps : int
        Iterations (each one eigen-decomposition of the active rows).
    prove : float, optional
        Also stop a row, as converged, once the dual test (:func:`proved`) shows its point
        optimal within this relative accuracy on mu (tested every ``_PROVE_EVERY`` steps: the
        test costs about half a step).
    eig : Eigen, optional
        The decomposition at ``frame``, ``evaluate(M, frame)``, where the caller has it (it is
        not computed again).

    Returns
    -------
    ClusterResult
    """
    S, N, _ = M.shape
    n_d = scalings.n_d
    K = n_d + scalings.n_g
    F = K - 1
    floors = d_floors(scalings) if scalings.diagonal else None
    sigma = traceless(p)
    C = len(sigma)
    if eig is None:
        eig = evaluate(M, frame)
    # the best point's decomposition, kept: a row sent back there needs it again (the same
    # evaluation, row by row, as computing it anew)
    best_eig = eig.take(np.arange(S))
    best = frame.copy()
    best_bound = eig.certified.copy()
    current = frame.copy()
    Y = np.broadcast_to(np.eye(p, dtype=complex) / p, (S, p, p)).copy()
    best_Y = Y.copy()
    damping = np.zeros(S)
    converged = np.zeros(S, dtype=bool)
    rows = np.flatnonzero(np.isfinite(best_bound))
    sub = eig.take(rows)
    for step_number in range(max_steps):
        if rows.size == 0:
            break
        model = _model(sub, scalings, p, Y[rows], sigma)
        R = rows.size
        size = np.maximum(np.abs(np.einsum("sii->s", model.H)) / F, _TINY)
        kkt = np.zeros((R, F + C, F + C))
        kkt[:, :F, :F] = model.H + (damping[rows] * size)[:, None, None] * np.eye(F)
        kkt[:, :F, F:] = np.swapaxes(model.J, 1, 2)
        kkt[:, F:, :F] = model.J
        # stabilised: where the conditions are (nearly) dependent, as symmetries of M make
        # them, the multiplier of least size instead of an unbounded one
        reach = np.sum(model.J**2, axis=(1, 2)) / max(C * F, 1)
        kkt[:, F:, F:] = -(_STABILISE * reach / size)[:, None, None] * np.eye(C)
        rhs = np.concatenate([-model.g0, -model.h], axis=1)
        solution, regular = _solve_kkt(kkt, rhs)
        # the active rows' current point (read three times below)
        here = current.take(rows)
        if floors is not None:
            # a D parameter at its floor that would fall further is an active bound: held
            level = relative_d(here, scalings)
            held = (level[:, 1:] <= 2 * floors[1:]) & (solution[:, : n_d - 1] < 0)
            again = np.flatnonzero(np.any(held, axis=1))
            if again.size:
                sub_kkt, sub_rhs = kkt[again], rhs[again]
                r, k = np.nonzero(held[again])
                sub_kkt[r, k, :], sub_kkt[r, :, k] = 0.0, 0.0
                sub_kkt[r, k, k] = 1.0
                sub_rhs[r, k] = 0.0
                solution[again], ok = _solve_kkt(sub_kkt, sub_rhs)
                regular[again] &= ok
        step, nu = solution[:, :F], solution[:, F:]
        # the steps in log D limited, and none below its floor (G acts linearly: its steps are
        # judged by the bound)
        np.clip(step[:, : n_d - 1], -1.0, 1.0, out=step[:, : n_d - 1])
        if floors is not None:
            least = floor_steps(here, scalings, floors)[:, 1:]
            step[:, : n_d - 1] = np.maximum(step[:, : n_d - 1], least)
        x, y = _split(step, n_d)
        trial, E = moved(here, scalings, x, y)
        new = evaluate(M[rows], trial)
        # the multiplier, from the old cluster basis to the new one: v' = E v (up to scale)
        Vn, Vo = new.V[:, :, N - p :], sub.V[:, :, N - p :]
        EVo = E[:, :, None] * Vo if E.ndim == 2 else E @ Vo
        overlap = np.conj(np.swapaxes(Vn, 1, 2)) @ EVo
        Yn = np.eye(p) / p + np.einsum("sa,aij->sij", nu, sigma)
        Yn = overlap @ Yn @ np.conj(np.swapaxes(overlap, 1, 2))
        trace = np.real(np.einsum("sii->s", Yn))
        Yn /= np.where(trace > 1e-12, trace, 1.0)[:, None, None]
        top = new.certified
        sane = regular & np.isfinite(top) & (top <= 1.1 * best_bound[rows])
        go, back = rows[sane], rows[~sane]
        current.put(go, trial.take(np.flatnonzero(sane)))
        Y[go] = Yn[sane]
        damping[go] *= 0.5
        better = sane & (top < best_bound[rows])
        kept = rows[better]
        best.put(kept, trial.take(np.flatnonzero(better)))
        best_bound[kept] = top[better]
        best_Y[kept] = Yn[better]
        best_eig.put(kept, new.take(np.flatnonzero(better)))
        spread = (new.lam[:, -1] - new.lam[:, N - p]) / np.maximum(np.abs(new.lam[:, -1]), _TINY)
        done = sane & (np.max(np.abs(step), axis=1) <= tol) & (spread <= tol)
        if prove is not None and step_number % _PROVE_EVERY == _PROVE_EVERY - 1:
            shown = np.flatnonzero(sane & ~done)
            if shown.size:
                e = new.take(shown)
                ok = proved(M[rows[shown]], scalings, trial.take(shown), e, Yn[shown], prove)
                done[shown[ok]] = True
        converged[rows[done]] = True
        # a wild step: back to the best point, damped
        if back.size:
            current.put(back, best.take(back))
            Y[back] = best_Y[back]
            damping[back] = np.maximum(10 * damping[back], 1e-2)
        keep = ~done & (damping[rows] < 1e6)
        if back.size:
            sub = _merge(sub, new.take(np.flatnonzero(sane)), sane, best_eig.take(back))
        else:
            # every row took its step: the trial's decomposition, row for row
            sub = new
        rows, sub = rows[keep], sub.take(np.flatnonzero(keep))
    return ClusterResult(best_bound, best, best_Y, converged, best_eig)


def proved(
    M: np.ndarray,
    scalings: Scalings,
    frame: Frame,
    eig: Eigen,
    Y: np.ndarray,
    tol: float,
    bound: np.ndarray | None = None,
) -> np.ndarray:
    """Whether the dual bound of W = U Y U^H at a point (:func:`dual_bound`) shows ``bound``
    optimal within ``tol`` on mu: the multiplier PSD, and the gap, with the part of the bound
    its G conditions leave unaccounted for, within 2 tol of the bound.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    scalings : Scalings
        The structure's D and G basis.
    frame : Frame
        The point (balanced coordinates).
    eig : Eigen
        The balanced matrix's eigen-decomposition there.
    Y : ndarray, shape (S, p, p)
        The multiplier on the top p eigenvectors.
    tol : float
        Relative accuracy on mu.
    bound : ndarray, shape (S,), optional
        The bound on mu^2 to prove (default the point's own: its top eigenvalue plus rounding
        allowance).

    Returns
    -------
    ndarray of bool, shape (S,)
    """
    w = np.linalg.eigvalsh(Y)
    psd = w[:, 0] >= -_PSD * np.abs(w[:, -1])
    gamma, residual = dual_bound(M, scalings, frame, eig, Y)
    bound = eig.certified if bound is None else bound
    with np.errstate(invalid="ignore"):
        return psd & (bound - gamma + residual <= 2 * tol * np.abs(bound))


def pair_proved(
    M: np.ndarray,
    scalings: Scalings,
    frame: Frame,
    eig: Eigen,
    tol: float,
    bound: np.ndarray | None = None,
) -> np.ndarray:
    """Whether some multiplier on the top two eigenvectors proves ``bound`` optimal within
    ``tol`` on mu, for diagonal scalings: the dual test of :func:`proved` with the best such
    multiplier instead of a given one.

    A multiplier on the pair is Y = (I + n . sigma) / 2 with a Bloch vector |n| <= 1 (Y >= 0,
    trace 1). With W = U Y U^H (U the pair in M's coordinates), every G condition
    tr(W dA/dG_l) = 0 and every D parameter's tr(E_k M W M^H) - t tr(E_k W) >= 0 (E_k >= 0:
    diagonal scalings) give lambda(D, G) >= t for every D > 0 and G (weak duality, module
    docstring). Each is affine in n: an equality or a half-space. So t = (1 - 2 tol) bound is
    proved exactly where the least |n| meeting them is at most 1: the projection of 0 on that
    polyhedron, found by trying every set of active half-spaces (a few D parameters).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    scalings : Scalings
        The structure's D and G basis, diagonal.
    frame : Frame
        The point (balanced coordinates).
    eig : Eigen
        The balanced matrix's eigen-decomposition there.
    tol : float
        Relative accuracy on mu.
    bound : ndarray, shape (S,), optional
        The bound on mu^2 to prove (default the point's own, ``eig.certified``).

    Returns
    -------
    ndarray of bool, shape (S,)
        False also where the test does not apply (full Hermitian scalings, N < 2, a
        non-finite point, or more D parameters than :data:`_PAIR_PARAMETERS`).
    """
    S, N, _ = M.shape
    n_d, n_g = scalings.n_d, scalings.n_g
    if not scalings.diagonal or N < 2 or n_d > _PAIR_PARAMETERS or S == 0:
        return np.zeros(S, dtype=bool)
    bound = eig.certified if bound is None else bound
    t = (1.0 - 2.0 * tol) * bound
    V = eig.V[:, :, N - 2 :]
    U = frame.Linv[:, :, None] * V
    MU = M @ U
    # the half-spaces c + b . n >= 0 of the D parameters, and the G conditions c + b . n = 0
    c_p, b_p = _bloch(scalings.d_forms(MU, MU))
    c_q, b_q = _bloch(scalings.d_forms(U, U))
    c = c_p - t[:, None] * c_q
    b = b_p - t[:, None, None] * b_q
    if n_g:
        c_g, b_g = _bloch(1j * (scalings.g_forms(U, MU) - scalings.g_forms(MU, U)))
    else:
        c_g, b_g = np.zeros((S, 0)), np.zeros((S, 0, 3))
    with np.errstate(all="ignore"):
        scale = np.maximum(np.max(np.abs(c), axis=1), np.max(np.abs(b), axis=(1, 2)))
        scale_g = np.max(np.abs(b_g), axis=(1, 2), initial=0.0)
        scale_g = np.maximum(scale_g, np.max(np.abs(c_g), axis=1, initial=0.0))
        c, b = c / scale[:, None], b / scale[:, None, None]
        g_ok = scale_g > 0
        c_g = np.where(g_ok[:, None], c_g / np.where(g_ok, scale_g, 1.0)[:, None], 0.0)
        b_g = np.where(g_ok[:, None, None], b_g / np.where(g_ok, scale_g, 1.0)[:, None, None], 0.0)
    # every subset of active half-spaces (rows of zeros where inactive): the least-norm n of
    # the active equalities, kept where it is consistent and meets the other half-spaces
    active = (np.arange(2**n_d)[:, None] >> np.arange(n_d)) & 1  # (subsets, n_d)
    A = np.concatenate(
        [
            np.broadcast_to(b_g[:, None], (S, len(active), n_g, 3)),
            b[:, None] * active[None, :, :, None],
        ],
        axis=2,
    )
    rhs = np.concatenate(
        [np.broadcast_to(-c_g[:, None], (S, len(active), n_g)), -c[:, None] * active[None]], axis=2
    )
    finite = np.all(np.isfinite(A), axis=(1, 2, 3)) & np.all(np.isfinite(rhs), axis=(1, 2))
    A = np.where(finite[:, None, None, None], A, 0.0)
    rhs = np.where(finite[:, None, None], rhs, 0.0)
    n = np.einsum("sjik,sjk->sji", np.linalg.pinv(A), rhs)  # (S, subsets, 3)
    consistent = np.all(np.abs(np.einsum("sjki,sji->sjk", A, n) - rhs) <= 1e-12, axis=2)
    # a half-space may be missed by rounding only, relative to its t tr(E_k W) (so that a D
    # parameter on which W nearly vanishes cannot hide a ratio far below t)
    with np.errstate(all="ignore"):
        weight = (t / scale)[:, None, None] * (c_q[:, None] + np.einsum("ski,sji->sjk", b_q, n))
    room = 1e-9 * np.abs(weight) + 1e-15
    inside = np.all(c[:, None] + np.einsum("ski,sji->sjk", b, n) >= -room, axis=2)
    size = np.where(consistent & inside, np.sum(n**2, axis=2), np.inf)
    return finite & np.isfinite(t) & (np.min(size, axis=1) <= 1.0)


def _solve_kkt(kkt: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve each KKT system (R, n, n) @ x = rhs (R, n); and where it was regular."""
    with np.errstate(all="ignore"):
        regular = np.isfinite(kkt).all(axis=(1, 2)) & (np.abs(np.linalg.det(kkt)) > _TINY)
        kkt = np.where(regular[:, None, None], kkt, np.eye(kkt.shape[-1]))
        return np.linalg.solve(kkt, rhs[:, :, None])[:, :, 0], regular


def _merge(old: Eigen, new_sane: Eigen, sane: np.ndarray, new_back: Eigen | None) -> Eigen:
    """The eigen-decompositions of the rows after a step: the trial's where kept, the best
    point's where sent back."""
    out = Eigen(old.lam.copy(), old.V.copy(), old.W.copy(), old.err.copy())
    for name in ("lam", "V", "W", "err"):
        getattr(out, name)[sane] = getattr(new_sane, name)
        if new_back is not None:
            getattr(out, name)[~sane] = getattr(new_back, name)
    return out


def cluster_multiplier(eig: Eigen, scalings: Scalings, p: int) -> np.ndarray:
    """The PSD multiplier Y, trace 1, on the top p eigenvectors that best meets the
    stationarity conditions tr(Y (E1_k)) = 0 for every parameter k but the held one (least
    squares over Y = I / p + sum nu_a sigma_a, then projected on the PSD matrices).

    Parameters
    ----------
    eig : Eigen
        The balanced matrix's eigen-decomposition at the point.
    scalings : Scalings
        The structure's D and G basis.
    p : int
        The number of top eigenvectors.

    Returns
    -------
    ndarray, shape (S, p, p)
    """
    S = eig.lam.shape[0]
    if p == 1:
        return np.ones((S, 1, 1), complex)
    sigma = traceless(p)
    _, _, _, _, E1p = _first_order(eig, scalings, p)
    # tr(Y E1'_k) = tr(E1'_k) / p + sum_a nu_a tr(sigma_a E1'_k)
    c = np.real(np.einsum("skii->sk", E1p))[:, 1:] / p
    B = np.real(np.einsum("aqi,skiq->ska", sigma, E1p))[:, 1:]
    BtB = np.swapaxes(B, 1, 2) @ B
    scale = np.maximum(np.einsum("saa->s", BtB), _TINY)
    BtB += 1e-12 * scale[:, None, None] * np.eye(B.shape[2])
    with np.errstate(all="ignore"):
        nu = np.linalg.solve(BtB, -(np.swapaxes(B, 1, 2) @ c[:, :, None]))[:, :, 0]
    nu = np.where(np.isfinite(nu), nu, 0.0)
    Y = np.eye(p) / p + np.einsum("sa,aij->sij", nu, sigma)
    return _psd_unit_trace(Y)


def _meet_g_conditions(M: np.ndarray, scalings: Scalings, U: np.ndarray, Y: np.ndarray):
    """Y (S, p, p) changed by the least traceless Hermitian matrix (Frobenius) that makes
    tr(W dA/dG_l) = 0 for every G parameter, W = U Y U^H, U (S, N, p) in M's coordinates:
    tr(Y Xi_l) = 0 with Xi_l = U^H j (F_l M - M^H F_l) U (least squares where the conditions
    outnumber the directions)."""
    p = Y.shape[-1]
    sigma = traceless(p)
    MU = M @ U
    Xi = 1j * (scalings.g_forms(U, MU) - scalings.g_forms(MU, U))  # (S, n_g, p, p)
    # tr(Y Xi_l) = sum_pq Y_qp Xi_l,pq, real for Hermitian Y and Xi_l
    now = np.real(np.einsum("sqp,slpq->sl", Y, Xi))
    B = np.real(np.einsum("aqp,slpq->sla", sigma, Xi))  # (S, n_g, p^2 - 1)
    gram = B @ np.swapaxes(B, 1, 2)
    scale = np.maximum(np.einsum("sll->s", gram), _TINY)
    gram += 1e-12 * scale[:, None, None] * np.eye(gram.shape[-1])
    with np.errstate(all="ignore"):
        step = -np.swapaxes(B, 1, 2) @ np.linalg.solve(gram, now[:, :, None])
    step = np.where(np.isfinite(step), step, 0.0)[:, :, 0]
    return Y + np.einsum("sa,aij->sij", step, sigma)


def _psd_unit_trace(Y: np.ndarray) -> np.ndarray:
    """The nearest PSD matrices of trace 1 (eigenvalues projected on the simplex)."""
    w, U = np.linalg.eigh(hermitian(Y))
    # Euclidean projection of each w on {w >= 0, sum w = 1}
    srt = np.sort(w, axis=1)[:, ::-1]
    cum = np.cumsum(srt, axis=1) - 1.0
    k = np.arange(1, w.shape[1] + 1)
    count = np.sum(srt - cum / k > 0, axis=1)
    shift = cum[np.arange(len(w)), count - 1] / count
    w = np.maximum(w - shift[:, None], 0.0)
    return (U * w[:, None, :]) @ np.conj(np.swapaxes(U, 1, 2))


def dual_bound(
    M: np.ndarray, scalings: Scalings, frame: Frame, eig: Eigen, Y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The weak-duality lower bound on the optimal bound (on mu^2) from W = U Y U^H, and the
    relative residual of its G conditions (module docstring).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    scalings : Scalings
        The structure's D and G basis.
    frame, eig : Frame, Eigen
        The point and its eigen-decomposition (:func:`flexsat.robust.newton.evaluate`).
    Y : ndarray, shape (S, p, p)
        PSD multiplier on the top p eigenvectors.

    Returns
    -------
    gamma : ndarray, shape (S,)
        min_b gamma_b (-inf where W gives nothing).
    residual : ndarray, shape (S,)
        sum_l max(|g_l|, |d_l|) |tr(W dA/dG_l)| for the point's G = sum g_l F_l and D's
        coordinates d_l on the same basis matrices (tr(W D) = 1): gamma is a
        bound where this is zero, and about that much from one where it is small (an estimate:
        the bound from W holds exactly only for W meeting the G conditions).
    """
    S, N, _ = M.shape
    p = Y.shape[-1]
    V = eig.V[:, :, N - p :]
    U = frame.Linv[:, :, None] * V if frame.Linv.ndim == 2 else frame.Linv @ V
    if scalings.n_g and p > 1:
        Y = _meet_g_conditions(M, scalings, U, Y)
    # W must be PSD for the bound: Y projected (an indefinite multiplier means the cluster
    # should split, and the projected one then shows the gap)
    Y = _psd_unit_trace(Y)
    W = U @ Y @ np.conj(np.swapaxes(U, 1, 2))
    W = hermitian(W)
    MW = M @ W
    P = MW @ np.conj(np.swapaxes(M, 1, 2))
    gamma = np.full(S, np.inf)
    with np.errstate(all="ignore"):
        for blk, _, _ in scalings.blocks:
            sl = blk.slots
            Pb, Qb = P[:, sl, sl], W[:, sl, sl]
            if blk.kind == "full" or blk.size == 1:
                g = np.real(np.einsum("sii->s", Pb)) / np.real(np.einsum("sii->s", Qb))
            elif scalings.diagonal:
                g = np.min(np.real(np.einsum("sii->si", Pb)) / np.real(np.einsum("sii->si", Qb)), 1)
            else:
                # inf over D_b >= 0 of tr(D_b P_b) / tr(D_b Q_b) = 1 / lambda_max(Q_b, P_b);
                # 0 (always valid: P >= 0) where P_b is singular
                w, R = np.linalg.eigh(np.where(np.isfinite(Pb), Pb, 0))
                ok = w[:, 0] > 1e-13 * np.abs(w[:, -1])
                T = R / np.sqrt(np.where(ok[:, None], w, 1.0))[:, None, :]
                Cb = np.conj(np.swapaxes(T, 1, 2)) @ Qb @ T
                Cb = np.where(np.isfinite(Cb), hermitian(Cb), 0)
                top = np.linalg.eigvalsh(Cb)[:, -1]
                g = np.where(ok, np.where(top > 0, 1.0 / np.where(top > 0, top, 1.0), np.inf), 0.0)
            gamma = np.minimum(gamma, np.where(np.isfinite(g), g, -np.inf))
        # tr(W j (F M - M^H F)) = -2 Im tr(F M W), against the G of the point: W is scaled so
        # that tr(W D) = 1 (U is D-orthonormal), and sum_l g_l tr(W dA/dG_l) = tr(W A_G) is the
        # part of the bound (tr(W A) = lambda) that the G conditions leave unaccounted for
        if scalings.n_g:
            condition = -2 * np.imag(scalings.g_traces(MW))
            D, G = frame.matrices()
            g = np.abs(scalings.g_coordinates(G))
            # G's own scale where it is small: D's on the same slots (M has unit norm, and the
            # G term of the bound has the units of mu^2 D)
            natural = np.abs(scalings.g_coordinates(D))
            residual = np.sum(np.maximum(g, natural) * np.abs(condition), axis=1)
        else:
            residual = np.zeros(S)
    return np.where(np.isfinite(gamma), gamma, -np.inf), residual
