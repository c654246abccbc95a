"""The D-G upper bound of mu by Dinkelbach's method over a primal-dual interior-point method,
vectorised over a stack of matrices.

The bound is the generalised eigenvalue problem (GEVP)

    beta* = inf over D > 0, G of lambda_max(A(D, G), D),   A = M^H D M + j (G M - M^H G),

D and G in the basis of :class:`flexsat.robust.scalings.Scalings`. Posed in coordinates where
the current D is I and scaled to a bound of 1 there, each level solves the semidefinite program
(an eigenvalue minimisation)

    min { t : t I + D - A(D, G) >= 0, D >= _FLOOR I, trace D = N },

whose minimiser has a bound below 1 exactly where t < 0; the bound there is the next level's
(Dinkelbach's method, in the form of Crouzeix, Ferland and Schaible for generalised fractional
programs: the level's normalisation is the current D). The floor on D is a trust region: D
changes by at most that factor in a level, so an optimum approached only as a block of D tends
to singular is followed over many levels instead of jumping to the boundary (where the
recentred coordinates lose every digit). The interior-point method sees no kinks: a cluster of
any size at the top is as easy as a simple eigenvalue. Each SDP is solved by the HKM
primal-dual path-following method with Mehrotra's predictor-corrector, batched: one
(K + 2) x (K + 2) Newton system per matrix and iteration, solved together.

With ``fixed`` (:func:`minimise_by_dinkelbach`), the levels are posed instead in the fixed
coordinates of a given D, with no trust region: the plain form of Dinkelbach's method, which
converges only linearly but leaves a face of the cone (a block of D many decades below the
others, where the bound tends to a limit above the optimum) in a few levels, where the
recentred ones stall on it.

After the levels, :func:`final_level` solves one more level just below the bound reached with
no trust region (D >= 1e-4 times the current D): where the optimum lies lower (approached as a
block of D tends to singular) its minimiser is a better point; where it does not, the SDP's
multiplier of t I + level D - A >= 0 is a dual point near the optimum's, which
:func:`flexsat.robust.dgdual.dual_lower_bound` turns into a verified lower bound on the D-G
optimum (the iterates of the interior-point method are all tried: their dual points drift off
the G conditions once the Newton systems become ill-conditioned).

Every point returned is a candidate only: the caller certifies its bound in M's coordinates.
"""

from __future__ import annotations

import numpy as np

from flexsat.robust.centres import _solve
from flexsat.robust.scalings import Scalings, hermitian

__all__ = ["final_level", "minimise_by_dinkelbach"]

# interior-point iterations per level, Dinkelbach levels, the step's fraction of the way to the
# boundary, and the duality gap (relative to the level, which is 1 in the scaled coordinates)
# at which a level's SDP is solved
_IPM_STEPS = 40
_LEVELS = 4
_STEP = 0.95
_GAP = 1e-10
# a level's SDP stops once its duality gap is below this fraction of |t| (Dinkelbach's method
# converges from inexact solves, and the central path keeps D away from singular)
_INEXACT = 0.3
# D >= _FLOOR times the current D at each level: D moves by at most that factor a level (the
# level's minimiser lies on D's boundary where the optimum is approached as D -> singular)
_FLOOR = 0.1
# a level that lowers the bound by less than this times tol ends the iteration (converged)
_PROGRESS = 0.01
# the floor on D of the levels posed in fixed coordinates (minimise_by_dinkelbach(fixed=)),
# relative to the fixed D
_FIXED_FLOOR = 1e-6
# corrections of a level's dual point onto the G conditions
_PROJECTIONS = 2
# the iterates of a level's SDP whose dual points are returned, each put back on its
# constraints (the first ones are far from them, the last ones drift off again: the rounding of
# the Newton systems' solution near the optimum)
_SNAPSHOTS = (6, 13)


def _adjoint(X: np.ndarray) -> np.ndarray:
    return np.conj(np.swapaxes(X, -1, -2))


def _inverse_factors(XS: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """L^-1 with L L^H = each matrix of XS (n, B, N, N), positive definite, and where it is."""
    try:
        return np.linalg.inv(np.linalg.cholesky(XS)), np.ones(XS.shape[:-2], dtype=bool)
    except np.linalg.LinAlgError:
        v, U = np.linalg.eigh(XS)
        ok = v[..., 0] > 0
        return _adjoint(U) / np.sqrt(np.where(ok[..., None], v, 1.0))[..., :, None], ok


def _steps(
    Li: np.ndarray, LiH: np.ndarray, ok: np.ndarray, dX: np.ndarray, dS: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The primal and dual step lengths (at most 1, _STEP of the way to the boundary) from the
    inverse factors of X and S stacked (:func:`_inverse_factors`) and their adjoints."""
    n, b = dX.shape[:2]
    with np.errstate(all="ignore"):
        C = hermitian(Li @ np.concatenate([dX, dS], axis=1) @ LiH)
        C = np.where(np.isfinite(C), C, 0)
        w = np.linalg.eigvalsh(C)[..., 0]
        alpha = np.where(w < 0, -1.0 / w, np.inf)
    alpha = np.where(ok, alpha, 0.0)
    # primal (the blocks of X) and dual (of S)
    step = np.minimum(1.0, _STEP * np.min(alpha.reshape(n, 2, b), axis=2))
    return step[:, 0], step[:, 1]


def _feasible(
    A0: np.ndarray, E: np.ndarray, X: np.ndarray, b: np.ndarray, kkt: np.ndarray
) -> np.ndarray:
    """The first block of the level SDP's primal iterates X (S, 2, N, N) put back on their
    constraints A(X) = b + lambda trace (lambda free), by least-change steps in X's own metric
    (X_b + X_b (sum_i a_i A_i) X_b: definite where small there), twice: the interior-point
    method's rounding near the optimum lets them drift off."""
    S, K1 = A0.shape[:2]
    n_d = E.shape[0]
    X = X.copy()
    for _ in range(2):
        X0, X1 = X[:, 0], X[:, 1]
        P0 = A0 @ X0[:, None]
        P1 = E[None] @ X1[:, None]
        value = np.real(np.einsum("skii->sk", P0))
        value[:, :n_d] -= np.real(np.einsum("skii->sk", P1))
        N = X0.shape[-1]
        H = np.real(
            P0.reshape(S, K1, N * N) @ np.swapaxes(P0, 2, 3).reshape(S, K1, N * N).swapaxes(1, 2)
        )
        H[:, :n_d, :n_d] += np.real(
            P1.reshape(S, n_d, N * N) @ np.swapaxes(P1, 2, 3).reshape(S, n_d, N * N).swapaxes(1, 2)
        )
        system = kkt.copy()
        system[:, :K1, :K1] = H
        rhs = np.concatenate([b[None] - value, np.zeros((S, 1))], axis=1)
        with np.errstate(all="ignore"):
            a = _solve(system, rhs)[:, :K1]
        a = np.where(np.all(np.isfinite(a), axis=1, keepdims=True), a, 0.0)
        step0 = X0 @ np.einsum("sk,skij->sij", a, A0) @ X0
        step1 = -X1 @ np.einsum("sk,kij->sij", a[:, :n_d], E) @ X1
        X[:, 0] = hermitian(X0 + step0)
        X[:, 1] = hermitian(X1 + step1)
    return X[:, 0]


def _direction(
    parts: tuple[np.ndarray, ...],
    rhs_y: np.ndarray,
    corr: np.ndarray | None,
    sigma_mu: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The HKM direction (dy, dS, dX) for the Schur system and the iterate in ``parts``
    (system, A0, E, X, S^-1, X S), the right-hand side ``rhs_y``, the target sigma mu and
    Mehrotra's second-order term ``corr`` (dX_aff dS_aff, or None)."""
    system, A0a, E, Xa, Si, XS = parts
    n, K1 = rhs_y.shape
    N = Xa.shape[-1]
    rhs = np.concatenate([rhs_y, np.zeros((n, 1))], axis=1)
    sol = _solve(system, rhs)
    # a singular system (rounding at a degenerate point) makes no step there
    dy = np.where(np.isfinite(sol[:, :K1]), sol[:, :K1], 0.0)
    dS0 = -np.einsum("sk,skij->sij", dy, A0a)
    n_d = E.shape[0]
    dS1 = (dy[:, :n_d] @ E.reshape(n_d, N * N)).reshape(n, N, N)
    dS = np.stack([dS0, dS1], axis=1)
    R = sigma_mu[:, None, None, None] * np.eye(N) - XS - Xa @ dS
    if corr is not None:
        R = R - corr
    return dy, dS, hermitian(R @ Si)


def _level_sdp(
    Mc: np.ndarray,
    basis: Scalings,
    E: np.ndarray,
    F: np.ndarray,
    x0: np.ndarray,
    floor: float = _FLOOR,
    inexact: float = _INEXACT,
    snapshots: list[np.ndarray] | None = None,
    window: tuple[int, int] = (0, 0),
) -> tuple[np.ndarray, np.ndarray]:
    """min t s.t. t I + D(x) - A(x) >= 0, D(x) >= floor I, trace D(x) = N, for matrices Mc
    (S, N, N) of bound about 1 at x0 (S, K), solved until the duality gap is below ``inexact``
    times |t|: the parameters x at the end (S, K), and the multiplier W (S, N, N) of the first
    constraint (a dual point: W >= 0, trace W = 1, W orthogonal to the G directions)."""
    S, N, _ = Mc.shape
    n_d, n_g = basis.n_d, basis.n_g
    K = n_d + n_g
    MH = _adjoint(Mc)
    eye = np.eye(N)
    # the constraint matrices, S(y) = -sum_i y_i A_i for y = (x, t): block 0 is
    # t I + D - A, block 1 is D
    A0 = np.empty((S, K + 1, N, N), complex)
    A0[:, :n_d] = -(E[None] - MH[:, None] @ E[None] @ Mc[:, None])
    if n_g:
        A0[:, n_d:K] = 1j * (F[None] @ Mc[:, None] - MH[:, None] @ F[None])
    A0[:, K] = -eye
    A0 = hermitian(A0)
    trace = np.concatenate([basis.trace_d, np.zeros(n_g + 1)])
    y = np.concatenate([x0, np.full((S, 1), 0.1)], axis=1)

    def slacks(y: np.ndarray, A0y: np.ndarray) -> np.ndarray:
        """The slacks at y of the rows whose constraint matrices are A0y."""
        S0 = -np.einsum("sk,skij->sij", y, A0y)
        S1 = (y[:, :n_d] @ E.reshape(n_d, N * N)).reshape(-1, N, N) - floor * eye
        return hermitian(np.stack([S0, S1], axis=1))

    Sl = slacks(y, A0)
    X = np.broadcast_to(eye, (S, 2, N, N)).astype(complex)
    b = np.zeros(K + 1)
    b[K] = -1.0
    kkt = np.zeros((S, K + 2, K + 2))
    kkt[:, : K + 1, K + 1] = kkt[:, K + 1, : K + 1] = trace
    # the rows still iterating, compact (Xa, Sa, A0a, ya; updated in place, keeping the layouts
    # that the products' rounding depends on): a row leaving writes its iterate back
    active = np.arange(S)
    Xa, Sa, A0a, ya = X[active], Sl[active], A0[active], y[active]
    zero, target = np.zeros(S), np.broadcast_to(b, (S, K + 1))
    for step in range(_IPM_STEPS):
        n = active.size
        mu = np.real(np.einsum("sbij,sbji->s", Xa, Sa)) / (2 * N)
        go = (mu > _GAP) & (2 * N * mu > inexact * np.abs(ya[:, K]))
        if not np.all(go):
            X[active], y[active] = Xa, ya
            active, Xa, Sa, A0a, ya, mu = active[go], Xa[go], Sa[go], A0a[go], ya[go], mu[go]
            n = active.size
            if n == 0:
                break
        Li, ok = _inverse_factors(np.concatenate([Xa, Sa], axis=1))
        LiH = _adjoint(Li)
        Si = hermitian(LiH[:, 2:] @ Li[:, 2:])
        # H_ij = Re tr(A_i X A_j S^-1), both blocks
        P0 = A0a @ Xa[:, 0:1]
        Q0 = A0a @ Si[:, 0:1]
        # block 1 (D >= floor) has only the D parameters, A_i = -E_i
        # (one product with the basis stacked: as many rows, and the same sums, as per E_i)
        P1 = (E.reshape(n_d * N, N) @ Xa[:, 1]).reshape(n, n_d, N, N)
        Q1 = (E.reshape(n_d * N, N) @ Si[:, 1]).reshape(n, n_d, N, N)
        H = np.real(
            P0.reshape(n, K + 1, N * N)
            @ np.swapaxes(Q0, 2, 3).reshape(n, K + 1, N * N).swapaxes(1, 2)
        )
        H[:, :n_d, :n_d] += np.real(
            P1.reshape(n, n_d, N * N) @ np.swapaxes(Q1, 2, 3).reshape(n, n_d, N * N).swapaxes(1, 2)
        )
        g = np.real(np.einsum("skii->sk", Q0))
        g[:, :n_d] -= np.real(np.einsum("skii->sk", Q1))
        system = kkt[:n].copy()
        system[:, : K + 1, : K + 1] = H
        # predictor (sigma = 0)
        # (X S enters both directions' right-hand sides: formed once)
        parts = (system, A0a, E, Xa, Si, Xa @ Sa)
        dy, dS, dX = _direction(parts, target[:n], None, zero[:n])
        ap, ad = _steps(Li, LiH, ok, dX, dS)
        mu_aff = np.real(
            np.einsum(
                "sbij,sbji->s", Xa + ap[:, None, None, None] * dX, Sa + ad[:, None, None, None] * dS
            )
        ) / (2 * N)
        sigma = np.clip(mu_aff / mu, 0, 1) ** 3
        corr = dX @ dS
        # corrector: tr(A_i (sigma mu S^-1 - dXa dSa S^-1)) enters the right-hand side
        extra0 = np.real(np.einsum("skij,sji->sk", A0a, corr[:, 0] @ Si[:, 0]))
        extra0[:, :n_d] -= np.real(np.einsum("kij,sji->sk", E, corr[:, 1] @ Si[:, 1]))
        rhs_y = b[None] - (sigma * mu)[:, None] * g + extra0
        dy, dS, dX = _direction(parts, rhs_y, corr, sigma * mu)
        ap, ad = _steps(Li, LiH, ok, dX, dS)
        Xa[...] = hermitian(Xa + ap[:, None, None, None] * dX)
        ya[...] = ya + ad[:, None] * dy
        Sa[...] = slacks(ya, A0a)
        if snapshots is not None and window[0] <= step < window[1]:
            X[active] = Xa
            snapshots.append(_feasible(A0, E, X, b, kkt))
    else:
        X[active], y[active] = Xa, ya
    return y[:, :K], X[:, 0]


def _recentred(
    M: np.ndarray, D: np.ndarray, G: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """M, G (S, N, N) in the coordinates where D (Hermitian, S, N, N) is I, on the rows where
    that is usable (D's condition number below 1e13, G finite): those rows (indices), R = D^1/2,
    Ri = D^-1/2, Mc = R M Ri and Gc = Ri G Ri on them."""
    w, U = np.linalg.eigh(D)
    sane = np.flatnonzero((w[:, 0] > 1e-13 * w[:, -1]) & np.all(np.isfinite(G), axis=(1, 2)))
    w, U = w[sane], U[sane]
    UH = _adjoint(U)
    R = (U * np.sqrt(w)[:, None, :]) @ UH
    Ri = (U / np.sqrt(w)[:, None, :]) @ UH
    return sane, R, Ri, R @ M[sane] @ Ri, hermitian(Ri @ G[sane] @ Ri)


def minimise_by_dinkelbach(
    M: np.ndarray,
    scalings: Scalings,
    D0: np.ndarray,
    G0: np.ndarray,
    lower: np.ndarray,
    tol: float,
    levels: int = _LEVELS,
    settle: float = 0.0,
    fixed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal D-G bound (on mu squared) for M (S, N, N) from the scalings D0 > 0, G0.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    scalings : Scalings
        The structure's D and G basis.
    D0, G0 : ndarray, shape (S, N, N)
        The start (D0 positive definite).
    lower : ndarray, shape (S,)
        A lower bound on mu for each matrix (0 where none): a level at or below lower^2 ends it.
    tol : float
        Relative accuracy on mu: a matrix stops once a level gains less than a hundredth of it.
    levels : int, optional
        Limit on Dinkelbach's levels.
    settle : float, optional
        A matrix also stops once its bound on mu is within this (relative) of ``lower``.
    fixed : ndarray, shape (S, N, N), optional
        Pose every level in the coordinates where this D (Hermitian positive definite) is I,
        normalised to trace N there, instead of the current D's, with the floor on D at
        ``_FIXED_FLOOR`` I (or half the current D's smallest eigenvalue there, if smaller): no
        trust region, Dinkelbach's method in its plain form. The recentred levels move each
        block of D by a bounded factor, so that a point near a face of the cone (a block of D
        many decades below the others, where the bound tends to a limit above the optimum:
        it is stationary in the recentred coordinates' logarithmic geometry, not in D's
        linear one) takes as many levels to leave it as the decades it spans; these levels
        leave it in a few.

    Returns
    -------
    bound, D, G : ndarray, shapes (S,), (S, N, N), (S, N, N)
        The best bound on mu^2 reached (inf where none) and its scalings in M's coordinates.
    """
    S, N, _ = M.shape
    E, F = scalings.dense_d(), scalings.dense_g()
    n_d = scalings.n_d
    eye = np.eye(N, dtype=complex)
    best = np.full(S, np.inf)
    best_D = np.broadcast_to(eye, M.shape).copy()
    best_G = np.zeros_like(M)
    D, G = hermitian(np.asarray(D0, complex)), hermitian(np.asarray(G0, complex))
    active = np.arange(S)
    previous = np.full(S, np.inf)
    for level in range(levels + 1):
        if active.size == 0:
            break
        if fixed is None:
            sane, R, _, Mc, Gc = _recentred(M[active], D[active], G[active])
            Dc = None
        else:
            # the current point in the fixed coordinates, normalised to trace N there
            sane, R, Ri, Mc, _ = _recentred(M[active], fixed[active], G[active])
            Dc = hermitian(Ri @ D[active][sane] @ Ri)
            Gc = hermitian(Ri @ G[active][sane] @ Ri)
            size = np.real(np.trace(Dc, axis1=1, axis2=2)) / N
            Dc, Gc = Dc / size[:, None, None], Gc / size[:, None, None]
            w, U = np.linalg.eigh(Dc)
            usable = (w[:, 0] > 0) & np.all(np.isfinite(Gc), axis=(1, 2))
            sane, R, Mc, Dc, Gc, w, U = (a[usable] for a in (sane, R, Mc, Dc, Gc, w, U))
        active = active[sane]
        if active.size == 0:
            break
        MH = _adjoint(Mc)
        if Dc is None:
            lam = np.linalg.eigvalsh(hermitian(MH @ Mc + 1j * (Gc @ Mc - MH @ Gc)))[:, -1]
        else:
            A = hermitian(MH @ Dc @ Mc + 1j * (Gc @ Mc - MH @ Gc))
            T = U / np.sqrt(w)[:, None, :]
            lam = np.linalg.eigvalsh(hermitian(_adjoint(T) @ A @ T))[:, -1]
        improved = lam < best[active]
        best[active[improved]] = lam[improved]
        best_D[active[improved]] = D[active][improved]
        best_G[active[improved]] = G[active][improved]
        # (the last pass only evaluates the last level's point)
        done = (lam <= 0) | (previous[active] - lam <= _PROGRESS * tol * np.abs(lam))
        done |= level == levels
        done |= lam <= (lower[active] * (1 + settle)) ** 2
        previous[active] = lam
        keep = ~done
        active, Mc, Gc, lam, R = active[keep], Mc[keep], Gc[keep], lam[keep], R[keep]
        if active.size == 0:
            break
        # scaled to a bound of 1
        s = np.sqrt(lam)
        Mc = Mc / s[:, None, None]
        start = np.broadcast_to(eye, Mc.shape) if Dc is None else Dc[keep]
        x0 = np.concatenate(
            [scalings.d_coordinates(start), scalings.g_coordinates(Gc / s[:, None, None])],
            axis=1,
        )
        if Dc is None:
            x, _ = _level_sdp(Mc, scalings, E, F, x0)
        else:
            # (the start strictly inside D >= floor I: the IPM's slacks start positive)
            floor = min(_FIXED_FLOOR, 0.5 * float(np.min(w[keep, 0])))
            x, _ = _level_sdp(Mc, scalings, E, F, x0, floor)
        Dn = np.einsum("sk,kij->sij", x[:, :n_d], E)
        Gn = np.einsum("sk,kij->sij", x[:, n_d:], F) * s[:, None, None]
        D[active] = hermitian(R @ Dn @ R)
        G[active] = hermitian(R @ Gn @ R)
    return best, best_D, best_G


def final_level(
    M: np.ndarray,
    scalings: Scalings,
    D: np.ndarray,
    G: np.ndarray,
    level: np.ndarray,
    floor: float = 1e-4,
    inexact: float = 0.05,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """One level of the D-G bound of M (S, N, N) at ``level`` (S,) on mu^2, from the scalings
    D > 0, G (S, N, N) of a bound near it, with no trust region: a better point or dual ones.

    In the coordinates where D is I, the SDP min { t : t I + level D - A(D, G) >= 0,
    D >= floor I, trace D = N } has t > 0 where the level is below the D-G optimum. Its
    minimiser is a candidate (a bound below the level where t < 0), and the multiplier W of its
    first constraint at the interior-point iterates (``_SNAPSHOTS``), each put on the G
    conditions there (where they are well conditioned) and mapped back to M's coordinates, are
    candidates for :func:`flexsat.robust.dgdual.dual_lower_bound` (which verifies them).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    scalings : Scalings
        The structure's D and G basis.
    D, G : ndarray, shape (S, N, N)
        The scalings of a bound near the level (D positive definite).
    level : ndarray, shape (S,)
        The level on mu^2.
    floor : float, optional
        D >= floor times the given D.
    inexact : float, optional
        The SDP stops at a duality gap below this times |t|.

    Returns
    -------
    duals : list of ndarray, shape (S, N, N)
        Dual matrices (trace 1; the identity / N where D is not usable).
    D, G : ndarray, shape (S, N, N)
        The minimiser's scalings in M's coordinates (the identity and 0 where none).
    claimed : ndarray, shape (S,)
        The bound on mu^2 the minimiser claims (inf where none), to be certified.
    """
    S, N, _ = M.shape
    E, F = scalings.dense_d(), scalings.dense_g()
    eye = np.eye(N, dtype=complex)
    W = np.broadcast_to(eye / N, M.shape).copy()
    D_out, G_out = np.broadcast_to(eye, M.shape).copy(), np.zeros_like(M, dtype=complex)
    claimed = np.full(S, np.inf)
    rows = np.flatnonzero(np.isfinite(level) & (level > 0))
    sane, R, Ri, Mc, Gc = _recentred(M[rows], hermitian(np.asarray(D, complex)[rows]), G[rows])
    rows = rows[sane]
    if rows.size == 0:
        return [W], D_out, G_out, claimed
    s = np.sqrt(level[rows])
    Mc = Mc / s[:, None, None]
    Gc = Gc / s[:, None, None]
    x0 = np.concatenate(
        [scalings.d_coordinates(np.broadcast_to(eye, Mc.shape)), scalings.g_coordinates(Gc)],
        axis=1,
    )
    shots: list[np.ndarray] = []
    x, last = _level_sdp(
        Mc, scalings, E, F, x0, floor=floor, inexact=inexact, snapshots=shots, window=_SNAPSHOTS
    )
    Ws = []
    for Wc in shots or [last]:
        Wm = _dual_back(Mc, scalings, F, Ri, Wc)
        Wfull = W.copy()
        Wfull[rows] = Wm
        Ws.append(Wfull)
    Dn = np.einsum("sk,kij->sij", x[:, : scalings.n_d], E)
    Gn = np.einsum("sk,kij->sij", x[:, scalings.n_d :], F)
    McH = _adjoint(Mc)
    A = hermitian(McH @ Dn @ Mc + 1j * (Gn @ Mc - McH @ Gn))
    t = np.linalg.eigvalsh(A - Dn)[:, -1]
    d = np.linalg.eigvalsh(hermitian(Dn))
    with np.errstate(all="ignore"):
        ratio = 1 + t / np.where(t < 0, d[:, -1], d[:, 0])
    usable = np.isfinite(ratio) & (d[:, 0] > 0)
    claimed[rows] = np.where(usable, level[rows] * np.maximum(ratio, 0.0), np.inf)
    D_out[rows] = hermitian(R @ Dn @ R)
    G_out[rows] = hermitian(R @ Gn @ R) * s[:, None, None]
    return Ws, D_out, G_out, claimed


def _dual_back(
    Mc: np.ndarray, scalings: Scalings, F: np.ndarray, Ri: np.ndarray, Wc: np.ndarray
) -> np.ndarray:
    """A level's multiplier Wc (S, N, N) put on the G conditions of Mc (where they are well
    conditioned), mapped back to M's coordinates (Ri = D^-1/2) with trace 1."""
    S, N, _ = Mc.shape
    Wc = hermitian(Wc)
    if scalings.n_g:
        McH = _adjoint(Mc)
        H = hermitian(1j * (F[None] @ Mc[:, None] - McH[:, None] @ F[None]))
        flat = H.reshape(S, scalings.n_g, N * N)
        for _ in range(_PROJECTIONS):
            # in W's own metric (steps W H_k W: W + step = W^1/2 (I + small) W^1/2 stays
            # definite where the step is small there, whatever W's smallest eigenvalues)
            B = Wc[:, None] @ H @ Wc[:, None]
            gram = np.real(flat @ _adjoint(B.reshape(S, scalings.n_g, N * N)))
            c = np.real(flat @ np.conj(Wc.reshape(S, N * N, 1)))
            with np.errstate(all="ignore"):
                try:
                    step = np.linalg.solve(gram, -c)[..., 0]
                except np.linalg.LinAlgError:
                    step = np.zeros(c.shape[:2])
            step = np.where(np.isfinite(step), step, 0.0)
            Wc = hermitian(Wc + np.einsum("sk,skij->sij", step, B))
    Wm = hermitian(Ri @ Wc @ Ri)
    tr = np.real(np.einsum("sii->s", Wm))
    return Wm / np.where(tr > 0, tr, 1.0)[:, None, None]
