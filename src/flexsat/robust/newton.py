"""Newton's method on the D-G upper bound of mu, for diagonal scalings, vectorised over a stack.

With D = diag(d) > 0 and G = diag(g) real, both constant on each block's slots, the bound

    lambda(d, g) = lambda_max(M^H D M + j (G M - M^H G), D)

is the largest eigenvalue of the balanced Hermitian matrix C = Mh^H Mh + j (Gh Mh - Mh^H Gh),
Mh = D^1/2 M D^-1/2, Gh = G / D. Its sublevel sets are convex (the constraint
A - t D <= 0 is an LMI in (d, g) for each t), so a point where lambda is differentiable and
stationary is the global minimum. Where the top eigenvalue is simple, lambda is smooth and its
gradient and Hessian follow from the eigenvectors (second-order perturbation theory of the
pencil): :func:`minimise_bound` converges quadratically there. Where the optimum is a kink (the
top two eigenvalues meet, as they often do with real blocks), :func:`minimise_kink` keeps them
together by sequential quadratic programming on the 2 x 2 cluster (Overton 1988), again
quadratically convergent. :func:`dual_bound` certifies how far a point is from the optimum
(weak duality with a dual matrix on the top two eigenvectors).

The coordinates are (log d_2 .. log d_m, g) with d_1 = 1 (the bound does not change when D and
G are scaled together).

Nothing here knows about spacecraft: inputs are the matrices, the slot pattern of every D and G
parameter, and the starting parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "NewtonResult",
    "dual_bound",
    "minimise_bound",
    "minimise_kink",
    "pair_combination",
    "top_pair",
]

_TINY = 1e-300
# the largest step in log d, and the step below which the optimum is taken to lie at d -> 0
_LOG_STEP = 5.0
_TO_BOUNDARY = -0.9
_D_FLOOR = 1e-8
_D_FLOOR_FREE = 1e-24
# G parameters beyond this (M scaled to sigma_max <= 1) only chase a bound that no longer moves
_G_LIMIT = 1e6
# acceptance: the bound must fall by this fraction of the predicted decrease
_ARMIJO = 0.1
# the damping is multiplied by this after a step is kept
_RELAX = 0.25
# the first damping of a rejected step, relative to the largest curvature
_DAMP_START = 1e-4


@dataclass(frozen=True)
class NewtonResult:
    """Where Newton's method stopped, for every matrix of the stack.

    Attributes
    ----------
    bound : ndarray, shape (S,)
        lambda_max at the final parameters (a certified bound on mu squared).
    d, g : ndarray, shape (S, n_d), (S, n_g)
        Final D and G parameters, d[:, 0] = 1.
    vector : ndarray, shape (S, N)
        Top generalised eigenvector v at the final parameters, v^H D v = 1.
    converged : ndarray of bool, shape (S,)
        The Newton decrement fell below the tolerance.
    kink : ndarray of bool, shape (S,)
        Stopped because the top two eigenvalues met (relative separation below ``separation``).
    """

    bound: np.ndarray
    d: np.ndarray
    g: np.ndarray
    vector: np.ndarray
    converged: np.ndarray
    kink: np.ndarray


def _curvatures(eigenvalues: np.ndarray) -> np.ndarray:
    """|eigenvalues| of the Hessian (saddle-free Newton), kept off zero: a direction of no
    curvature gets a long but finite step, which the acceptance test then judges."""
    size = np.abs(eigenvalues)
    return np.maximum(size, 1e-12 * np.max(size, axis=-1, keepdims=True) + _TINY)


def _floors(Pd: np.ndarray, Pg: np.ndarray) -> np.ndarray:
    """Relative floor of each D parameter: ``_D_FLOOR`` where the block also has a G scaling
    (the balanced matrix's G part grows as g / d, and with it the rounding), far lower where
    it has none (optimal scalings of unlike channels can span many decades)."""
    with_g = (Pd @ np.sum(Pg, axis=0)) > 0
    return np.where(with_g, _D_FLOOR, _D_FLOOR_FREE)


def _floored(d: np.ndarray, floors: np.ndarray) -> np.ndarray:
    """D parameters kept above their floors times the largest: where the optimum lies at
    d -> 0 the bound is then within about that fraction of it."""
    return np.maximum(d, floors * np.max(d, axis=1, keepdims=True))


def _balanced(
    M: np.ndarray, d: np.ndarray, g: np.ndarray, Pd: np.ndarray, Pg: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C (S, N, N), the slot scalings s = sqrt(D) (S, N) and Mh = s M / s."""
    s = np.sqrt(d @ Pd)
    Mh = s[:, :, None] * M / s[:, None, :]
    X = 1j * ((g @ Pg) / s**2)[:, :, None] * Mh
    C = np.conj(np.swapaxes(Mh, -1, -2)) @ Mh + X + np.conj(np.swapaxes(X, -1, -2))
    return C, s, Mh


def _eigen(
    M: np.ndarray, d: np.ndarray, g: np.ndarray, Pd: np.ndarray, Pg: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues (S, N, ascending) of the pencil, its generalised eigenvectors Vg
    (Vg^H D Vg = I) and M Vg; rows whose balanced matrix is not finite get infinite
    eigenvalues (no bound)."""
    C, s, Mh = _balanced(M, d, g, Pd, Pg)
    broken = ~np.all(np.isfinite(C), axis=(1, 2))
    C[broken] = 0
    lam, V = np.linalg.eigh(C)
    lam[broken] = np.inf
    return lam, V / s[:, :, None], (Mh @ V) / s[:, :, None]


def _pair_terms(
    Vg: np.ndarray, AV: np.ndarray, Pd: np.ndarray, Pg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """alpha[k, i, j] = v_i^H dA/dx_k v_j and beta[k, i, j] = v_i^H dD/dx_k v_j, (S, K, N, N)."""
    on_a = np.conj(AV)[:, :, :, None] * AV[:, :, None, :]
    on_v = np.conj(Vg)[:, :, :, None] * Vg[:, :, None, :]
    cross = np.conj(Vg)[:, :, :, None] * AV[:, :, None, :]
    on_g = 1j * (cross - np.conj(np.swapaxes(cross, 2, 3)))
    alpha = np.concatenate(
        [np.einsum("ki,sipq->skpq", Pd, on_a), np.einsum("ki,sipq->skpq", Pg, on_g)], axis=1
    )
    beta = np.concatenate(
        [np.einsum("ki,sipq->skpq", Pd, on_v), np.zeros((Vg.shape[0], len(Pg), *on_v.shape[2:]))],
        axis=1,
    )
    return alpha, beta


def _max_terms(
    lam: np.ndarray, Vg: np.ndarray, AV: np.ndarray, Pd: np.ndarray, Pg: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, gradient and Hessian of lambda_max in (d, g), for a simple top eigenvalue."""
    n_d = len(Pd)
    top = lam[:, -1]
    v, a = Vg[:, :, -1:], AV[:, :, -1:]
    # p[k, j] = v_j^H (dA/dx_k - top dD/dx_k) v
    on_d = np.conj(AV) * a - top[:, None, None] * np.conj(Vg) * v
    on_g = 1j * (np.conj(Vg) * a - np.conj(AV) * v)
    p = np.concatenate([Pd @ on_d, Pg @ on_g], axis=1)
    grad = np.real(p[:, :, -1])
    dv = np.zeros_like(grad)
    dv[:, :n_d] = np.abs(v[:, :, 0]) ** 2 @ Pd.T
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse_gap = 1.0 / (top[:, None] - lam[:, :-1])
    q = p[:, :, :-1]
    hess = 2 * np.real((np.conj(q) * inverse_gap[:, None, :]) @ np.swapaxes(q, 1, 2))
    hess -= grad[:, :, None] * dv[:, None, :] + dv[:, :, None] * grad[:, None, :]
    return top, grad, hess


def top_pair(
    M: np.ndarray, d: np.ndarray, g: np.ndarray, Pd: np.ndarray, Pg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The two largest eigenvalues (S, 2) of the pencil and their generalised eigenvectors
    (S, N, 2), D-orthonormal, in ascending order."""
    lam, Vg, _ = _eigen(M, d, g, Pd, Pg)
    return lam[:, -2:], Vg[:, :, -2:]


def minimise_bound(
    M: np.ndarray,
    Pd: np.ndarray,
    Pg: np.ndarray,
    d: np.ndarray,
    g: np.ndarray,
    tol: float,
    max_steps: int,
    separation: float | None = None,
) -> NewtonResult:
    """Minimise lambda_max over diagonal D and G by damped Newton steps.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    Pd, Pg : ndarray, shape (n_d, N), (n_g, N)
        0/1 slot patterns of the D and G parameters (the first D parameter is held at 1).
    d, g : ndarray, shape (S, n_d), (S, n_g)
        Starting parameters, d > 0.
    tol : float
        Rows stop when the Newton decrement is below ``tol`` times the bound.
    max_steps : int
        Iterations (each one eigen-decomposition of the stack's active rows).
    separation : float, optional
        For lambda_max: stop rows whose top two eigenvalues are closer than ``separation``
        times the top one (a kink, where the Hessian is meaningless).

    Returns
    -------
    NewtonResult
    """
    S, N, _ = M.shape
    n_d = len(Pd)
    K = n_d + len(Pg)
    diag_d = np.arange(n_d)
    ones = np.zeros((S, 1))

    def evaluate(Mr: np.ndarray, dr: np.ndarray, gr: np.ndarray) -> tuple[np.ndarray, ...]:
        """Value, reduced gradient and Hessian in (log d_2.., g), v and separation."""
        lam, Vg, AV = _eigen(Mr, dr, gr, Pd, Pg)
        value, grad, hess = _max_terms(lam, Vg, AV, Pd, Pg)
        J = np.concatenate([dr, np.ones_like(gr)], axis=1)
        hess *= J[:, :, None] * J[:, None, :]
        grad *= J
        hess[:, diag_d, diag_d] += grad[:, :n_d]
        # a D parameter held at the floor that would fall further is an active bound: it is
        # left out of the step and of the convergence test
        held = (dr[:, 1:] <= 2 * floors[1:] * np.max(dr, axis=1, keepdims=True)) & (
            grad[:, 1:n_d] > 0
        )
        grad, hess = grad[:, 1:], hess[:, 1:, 1:]
        if np.any(held):
            k_rows, k_cols = np.nonzero(held)
            grad[k_rows, k_cols] = 0.0
            hess[k_rows, k_cols, :] = 0.0
            hess[k_rows, :, k_cols] = 0.0
            hess[k_rows, k_cols, k_cols] = 1.0
        second = lam[:, -2] if N > 1 else np.full(len(lam), -np.inf)
        sep = (value - second) / np.maximum(np.abs(value), _TINY)
        ok = np.isfinite(value) & np.all(np.isfinite(hess), axis=(1, 2))
        value = np.where(ok, value, np.inf)
        hess[~ok] = np.eye(K - 1)
        return value, grad, hess, Vg[:, :, -1], sep

    # the state of the rows still moving, compressed as rows finish
    floors = _floors(Pd, Pg)
    g = g / d[:, :1]
    d = _floored(d / d[:, :1], floors)
    out_d, out_g = d.copy(), g.copy()
    value, grad, hess, vector, sep = evaluate(M, d, g)
    out_bound, out_vector = value.copy(), vector.copy()
    if K == 1:  # a single block: D = I is all there is
        return NewtonResult(out_bound, out_d, out_g, out_vector, np.isfinite(value), sep < 0)
    curv, W = np.linalg.eigh(hess)
    curv = _curvatures(curv)
    Wg = np.einsum("sji,sj->si", W, grad)
    nu = np.zeros(S)
    converged = np.zeros(S, dtype=bool)
    kink = np.zeros(S, dtype=bool)
    index = np.arange(S)
    Ma = M
    for iteration in range(max_steps + 1):
        with np.errstate(divide="ignore", invalid="ignore"):
            decrement = np.sum(Wg**2 / curv, axis=1)
        done = decrement <= tol * np.abs(value)
        stop = ~np.isfinite(value)
        if separation is not None:
            # near a kink the Hessian blows up and the decrement means nothing
            flat = sep < separation
            kink[index[flat]] = True
            stop |= flat
            done &= ~flat
        converged[index[done]] = True
        finished = done | stop
        if iteration == max_steps:
            finished[:] = True
        if np.any(finished):
            at = index[finished]
            out_d[at], out_g[at], out_bound[at], out_vector[at] = (
                d[finished],
                g[finished],
                value[finished],
                vector[finished],
            )
            moving = ~finished
            if not np.any(moving):
                break
            index, Ma, d, g, value, grad, vector, sep = (
                X[moving] for X in (index, Ma, d, g, value, grad, vector, sep)
            )
            curv, W, Wg, nu = curv[moving], W[moving], Wg[moving], nu[moving]
        step = -np.einsum("sij,sj->si", W, Wg / (curv + nu[:, None]))
        predicted = -np.einsum("si,si->s", grad, step)
        # a Newton step of -1 in log d is the mark of an optimum at d -> 0 (the bound falls as
        # c d there): go the whole way at once
        log_step = step[:, : n_d - 1]
        log_step[log_step <= _TO_BOUNDARY] = -_LOG_STEP
        np.clip(log_step, -_LOG_STEP, _LOG_STEP, out=log_step)
        d_new = _floored(d * np.exp(np.concatenate([ones[: len(d)], log_step], axis=1)), floors)
        g_new = g + step[:, n_d - 1 :]
        wild = ~(np.all(np.isfinite(g_new), axis=1) & np.all(np.abs(g_new) < _G_LIMIT, axis=1))
        if np.any(wild):  # a step along a direction of no curvature: stay put, damp
            g_new[wild], d_new[wild] = g[wild], d[wild]
        new = evaluate(Ma, d_new, g_new)
        ok = (new[0] <= value - _ARMIJO * predicted) & ~wild
        if np.any(ok):
            d[ok], g[ok] = d_new[ok], g_new[ok]
            value[ok], grad[ok], vector[ok], sep[ok] = (
                new[0][ok],
                new[1][ok],
                new[3][ok],
                new[4][ok],
            )
            c, w = np.linalg.eigh(new[2][ok])
            curv[ok], W[ok] = _curvatures(c), w
            Wg[ok] = np.einsum("sji,sj->si", w, grad[ok])
        # a kept step relaxes the damping, a rejected one raises it (towards steepest descent)
        nu = np.where(ok, _RELAX * nu, np.maximum(10 * nu, _DAMP_START * np.max(curv, axis=1)))
    return NewtonResult(
        bound=np.where(np.isfinite(out_bound), out_bound, np.inf),
        d=out_d,
        g=out_g,
        vector=out_vector,
        converged=converged,
        kink=kink,
    )


def _ball_points(count: int = 240) -> np.ndarray:
    """Points filling the unit ball: Fibonacci spheres of a few radii, and the centre."""
    k = np.arange(count // 4) + 0.5
    z = 1 - 2 * k / (count // 4)
    phi = np.pi * (1 + 5**0.5) * k
    sphere = np.stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z], 1)
    return np.concatenate([np.zeros((1, 3))] + [r * sphere for r in (1.0, 0.9, 0.6, 0.3)])


def _bloch(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """tr(B (I + n . sigma) / 2) = c + b . n for Hermitian 2 x 2 B (..., 2, 2): c, b (..., 3)."""
    c = 0.5 * np.real(B[..., 0, 0] + B[..., 1, 1])
    b = np.stack(
        [np.real(B[..., 0, 1]), -np.imag(B[..., 0, 1]), 0.5 * np.real(B[..., 0, 0] - B[..., 1, 1])],
        axis=-1,
    )
    return c, b


def pair_combination(
    M: np.ndarray, Pd: np.ndarray, Pg: np.ndarray, pair: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """At a double top eigenvalue, the combination of its two eigenvectors nearest stationarity.

    Where the optimum is a kink, the top two eigenvalues of the pencil meet and neither
    eigenvector is stationary; optimality means that some y y^H on their span (y of unit
    length, y y^H = (I + n . sigma) / 2 for a unit Bloch vector n) makes every derivative
    y^H B_k y vanish, B_k[p, q] = v_p^H (dA/dx_k - lambda dD/dx_k) v_q. Each condition is
    affine in n; the unit n of least squares solves the secular equation of the
    sphere-constrained problem. ``pair`` is :func:`top_pair` at the point. Returns
    v = y1 v1 + y2 v2, shape (S, N).
    """
    top2, Vg = pair
    alpha, beta = _pair_terms(Vg, np.einsum("sij,sjp->sip", M, Vg), Pd, Pg)
    c, b = _bloch(alpha - top2[:, -1, None, None, None] * beta)  # (S, K), (S, K, 3)
    # min |c + b n|^2 over |n| = 1: n = -(H + t I)^-1 b^T c with t > -h_min and |n(t)| = 1
    h, U = np.linalg.eigh(np.swapaxes(b, 1, 2) @ b)
    r = np.einsum("sji,sj->si", U, np.einsum("skj,sk->sj", b, c))
    floor = -h[:, 0] + 1e-12 * (np.abs(h[:, -1]) + _TINY)
    t = np.maximum(-h[:, 0] + np.abs(r[:, 0]), floor)  # |n(t)| <= 1 from here on
    with np.errstate(all="ignore"):
        for _ in range(30):
            q = r / (h + t[:, None])
            norm = np.maximum(np.sqrt(np.sum(q**2, axis=1)), _TINY)
            slope = np.sum(q**2 / (h + t[:, None]), axis=1) / norm**3
            # Newton on 1 / |n(t)| - 1, nearly linear in t
            t = np.maximum(t - (1.0 / norm - 1.0) / slope, floor)
        n = -np.einsum("sij,sj->si", U, r / (h + t[:, None]))
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), _TINY)
    # where the secular equation broke down (a degenerate case), the top eigenvector itself
    n = np.where(np.all(np.isfinite(n), axis=1, keepdims=True), n, [0.0, 0.0, -1.0])
    theta = np.arccos(np.clip(n[:, 2], -1.0, 1.0))
    phi = np.arctan2(n[:, 1], n[:, 0])
    # column 0 is the second eigenvector, column 1 the top one (ascending order)
    first = np.cos(theta / 2)[:, None] * Vg[:, :, 0]
    return first + (np.exp(1j * phi) * np.sin(theta / 2))[:, None] * Vg[:, :, 1]


def dual_bound(
    M: np.ndarray, Pd: np.ndarray, Pg: np.ndarray, pair: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """A certified lower bound on the optimal lambda from the top two eigenvectors at a point,
    ``pair`` = :func:`top_pair` there.

    For any Hermitian Y >= 0 and any parameters, lambda_max(A, D) >= tr(Y A) / tr(Y D). When
    tr(Y dA/dg_k) = 0 for every G parameter, this ratio is a ratio of linear forms in d alone,
    whose minimum over d > 0 is min_k tr(Y dA/dd_k) / tr(Y dD/dd_k): a lower bound on the
    optimum (weak duality). Y = V2 (I + n . sigma) V2^H / 2 on the top two eigenvectors V2,
    n in the unit ball, is the dual of a smooth optimum (n on the sphere) or of a kink; the G
    conditions are affine in n, and the best n on their solution set within the ball is
    searched over a fixed set of points projected onto it. Returns -inf where no n meets them.
    """
    top2, V2 = pair
    S = M.shape[0]
    A2 = np.einsum("sij,sjp->sip", M, V2)
    alpha, beta = _pair_terms(V2, A2, Pd, Pg)  # (S, K, 2, 2)
    n_d = len(Pd)

    ca, ba = _bloch(alpha[:, :n_d])
    cb, bb = _bloch(beta[:, :n_d])
    if len(Pg) == 2:
        gamma = _best_on_line(ca, ba, cb, bb, *_bloch(alpha[:, n_d:]))
        return np.where(np.isfinite(top2[:, -1]), gamma, -np.inf)
    points = np.broadcast_to(_ball_points(), (S, len(_ball_points()), 3))
    inside = np.ones(points.shape[:2], dtype=bool)
    if len(Pg):
        cg, bg = _bloch(alpha[:, n_d:])  # (S, n_g), (S, n_g, 3)
        # project the points onto {n : cg + bg n = 0} (least squares where inconsistent)
        pinv = np.linalg.pinv(bg)  # (S, 3, n_g)
        base = -np.einsum("sij,sj->si", pinv, cg)
        along = np.eye(3) - pinv @ bg
        points = base[:, None, :] + np.einsum("sij,spj->spi", along, points)
        residual = np.abs(cg[:, None, :] + np.einsum("skj,spj->spk", bg, points))
        scale = np.maximum(np.abs(ca).max(axis=1), _TINY)[:, None, None]
        inside = (np.linalg.norm(points, axis=2) <= 1.0) & np.all(residual <= 1e-12 * scale, axis=2)
    num = ca[:, None, :] + np.einsum("skj,spj->spk", ba, points)  # (S, P, n_d)
    den = cb[:, None, :] + np.einsum("skj,spj->spk", bb, points)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(den > _TINY, num / den, np.inf)
    gamma = np.where(inside, np.min(ratio, axis=2), -np.inf)
    return np.max(gamma, axis=1)


def _best_on_line(
    ca: np.ndarray,
    ba: np.ndarray,
    cb: np.ndarray,
    bb: np.ndarray,
    cg: np.ndarray,
    bg: np.ndarray,
) -> np.ndarray:
    """max over the segment {|n| <= 1, cg + bg n = 0} of min_k (ca + ba n)_k / (cb + bb n)_k.

    With two G conditions the segment is a line n0 + t e inside the ball; every ratio is
    linear-fractional (monotone) in t, so the maximum of their minimum is at an end of the
    segment or where two ratios cross (a quadratic in t): all candidates are evaluated.
    """
    e = np.cross(bg[:, 0], bg[:, 1])
    e_norm = np.linalg.norm(e, axis=1)
    e = e / np.maximum(e_norm, _TINY)[:, None]
    # n0: the least-norm solution of bg n0 = -cg (bg has full row rank where e_norm > 0)
    gram = bg @ np.swapaxes(bg, 1, 2)
    regular = np.abs(np.linalg.det(gram)) > 1e-300
    gram[~regular] = np.eye(2)
    n0 = -np.einsum("sji,sj->si", bg, np.linalg.solve(gram, cg[:, :, None])[:, :, 0])
    # |n0 + t e|^2 <= 1 with n0 . e = 0: |t| <= sqrt(1 - |n0|^2)
    room = 1.0 - np.sum(n0**2, axis=1)
    reach = np.sqrt(np.maximum(room, 0.0))
    a0 = ca + np.einsum("skj,sj->sk", ba, n0)
    a1 = np.einsum("skj,sj->sk", ba, e)
    b0 = cb + np.einsum("skj,sj->sk", bb, n0)
    b1 = np.einsum("skj,sj->sk", bb, e)
    candidates = [-reach, reach]
    K = ca.shape[1]
    for i in range(K):
        for j in range(i + 1, K):
            # (a0i + a1i t)(b0j + b1j t) = (a0j + a1j t)(b0i + b1i t)
            qa = a1[:, i] * b1[:, j] - a1[:, j] * b1[:, i]
            qb = (
                a0[:, i] * b1[:, j]
                + a1[:, i] * b0[:, j]
                - a0[:, j] * b1[:, i]
                - a1[:, j] * b0[:, i]
            )
            qc = a0[:, i] * b0[:, j] - a0[:, j] * b0[:, i]
            disc = qb**2 - 4 * qa * qc
            root = np.sqrt(np.maximum(disc, 0.0))
            with np.errstate(divide="ignore", invalid="ignore"):
                linear = np.where(np.abs(qb) > _TINY, -qc / qb, np.nan)
                plus = np.where(np.abs(qa) > 1e-14 * np.abs(qb), (-qb + root) / (2 * qa), linear)
                minus = np.where(np.abs(qa) > 1e-14 * np.abs(qb), (-qb - root) / (2 * qa), linear)
            for t in (plus, minus):
                usable = (disc >= 0) & np.isfinite(t)
                candidates.append(np.where(usable, np.clip(t, -reach, reach), 0.0))
    t = np.stack(candidates, axis=1)  # (S, C)
    num = a0[:, None, :] + t[:, :, None] * a1[:, None, :]
    den = b0[:, None, :] + t[:, :, None] * b1[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(den > _TINY, num / den, np.inf)
    gamma = np.max(np.min(ratio, axis=2), axis=1)
    ok = regular & (e_norm > 0) & (room >= 0) & np.isfinite(gamma)
    return np.where(ok, gamma, -np.inf)


_PAULI = np.array([[[0, 1], [1, 0]], [[0, -1j], [1j, 0]], [[1, 0], [0, -1]]])


def _kink_model(
    lam: np.ndarray,
    Vg: np.ndarray,
    AV: np.ndarray,
    Pd: np.ndarray,
    Pg: np.ndarray,
    nu: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """The SQP model of :func:`minimise_kink` in the linear coordinates (d, g).

    Returns the Hessian of tr(Y Z) (R, K, K) for Y = I / 2 + nu . sigma, the gradient of
    tr(Z) / 2 (R, K), the Jacobian of the Bloch components tr(sigma_a Z) / 2 (R, 3, K) and their
    values now (R, 3).
    """
    N = lam.shape[1]
    c_idx, r_idx = np.array([N - 2, N - 1]), np.arange(N - 2)
    alpha, beta = _pair_terms(Vg, AV, Pd, Pg)  # (R, K, N, N)
    mean = 0.5 * (lam[:, -1] + lam[:, -2])
    spread = 0.5 * (lam[:, -2] - lam[:, -1])  # delta = diag(spread, -spread)
    delta = np.zeros((len(lam), 2, 2))
    delta[:, 0, 0], delta[:, 1, 1] = spread, -spread
    a_cc = alpha[:, :, c_idx[:, None], c_idx[None, :]]
    b_cc = beta[:, :, c_idx[:, None], c_idx[None, :]]
    E1 = a_cc - mean[:, None, None, None] * b_cc
    E1p = E1 - 0.5 * (b_cc @ delta[:, None] + delta[:, None] @ b_cc)
    g0 = 0.5 * np.real(np.einsum("skii->sk", E1p))
    Jc = 0.5 * np.real(np.einsum("aij,skji->sak", _PAULI, E1p))
    Y = 0.5 * np.eye(2) + np.einsum("sa,aij->sij", nu, _PAULI)
    c = (
        alpha[:, :, c_idx[:, None], r_idx[None, :]]
        - mean[:, None, None, None] * beta[:, :, c_idx[:, None], r_idx[None, :]]
    )  # (R, K, 2, N-2)
    with np.errstate(divide="ignore"):
        inv = 1.0 / (mean[:, None] - lam[:, r_idx])
    # tr(Y T) = sum_r c_r^H Y c_r / (mean - lambda_r) with c_r = sum_k dx_k c[k, :, r]
    R, K = c.shape[:2]
    Yc = (Y[:, None] @ c) * inv[:, None, None, :]
    H = 2 * np.real(np.conj(c).reshape(R, K, -1) @ np.swapaxes(Yc.reshape(R, K, -1), 1, 2))
    # -tr(Y (beta E1 + E1 beta)) / 2, quadratic in dx: tr(Y b_k E1_l) + tr(Y E1_l b_k)
    YB = (Y[:, None] @ b_cc).reshape(R, K, 4)
    YE = (Y[:, None] @ E1).reshape(R, K, 4)
    cross = np.real(
        YB @ np.swapaxes(np.swapaxes(E1, 2, 3).reshape(R, K, 4), 1, 2)
        + np.swapaxes(YE @ np.swapaxes(np.swapaxes(b_cc, 2, 3).reshape(R, K, 4), 1, 2), 1, 2)
    )
    H -= 0.5 * (cross + np.swapaxes(cross, 1, 2))
    residual = np.zeros((len(lam), 3))
    residual[:, 2] = spread
    return H, g0, Jc, residual


def minimise_kink(
    M: np.ndarray,
    Pd: np.ndarray,
    Pg: np.ndarray,
    d: np.ndarray,
    g: np.ndarray,
    tol: float,
    max_steps: int,
) -> NewtonResult:
    """Minimise lambda_max where the optimum is a kink: the top two eigenvalues stay equal.

    Sequential quadratic programming in the manner of Overton (1988): in the eigenbasis V of
    the pencil at the current point the pencil is exactly (Lambda + sum dx_k alpha_k,
    I + sum dx_k beta_k); eliminating the other eigenvalues (a Schur complement about the
    cluster's mean l) leaves, to second order, the 2 x 2 matrix

        Z(dx) = l I + delta + E1 + T - (beta delta + delta beta) / 2 - (beta E1 + E1 beta) / 2,

    E1 = alpha_cc - l beta_cc, T = sum_i c_i c_i^H / (l - lambda_i), c_i = alpha_ci - l beta_ci,
    whose eigenvalues are the cluster's. Each step minimises tr(Z) / 2 subject to Z = t I (the
    multiplicity kept, three real conditions) by one Newton step on the Lagrangian
    tr(Y Z), Y = I / 2 + nu . sigma, in the coordinates (log d_2.., g); the multiplier Y is
    carried from one cluster basis to the next. Full steps are taken (lambda_max may rise for
    a step on the way: the Maratos effect) and the best point is kept; a step that raises the
    bound by more than a tenth sends the row back to its best point with a damped Hessian.

    Returns a NewtonResult at the best point; ``converged`` where the step and the cluster's
    relative spread are below ``tol``, ``kink`` true throughout.
    """
    S, N, _ = M.shape
    n_d = len(Pd)
    K = n_d + len(Pg)
    floors = _floors(Pd, Pg)
    g = g / d[:, :1]
    d = _floored(d / d[:, :1], floors)
    diag_d = np.arange(n_d)
    cluster = np.array([N - 2, N - 1])

    def evaluate(dr: np.ndarray, gr: np.ndarray, Mr: np.ndarray) -> tuple[np.ndarray, ...]:
        lam, Vg, AV = _eigen(Mr, dr, gr, Pd, Pg)
        return lam[:, -1], lam, Vg, AV

    top, lam, Vg, AV = evaluate(d, g, M)
    if K == 1 or N < 2:
        return NewtonResult(top, d, g, Vg[:, :, -1], np.isfinite(top), np.ones(S, dtype=bool))
    best = {"bound": top.copy(), "d": d.copy(), "g": g.copy(), "vector": Vg[:, :, -1].copy()}
    nu = np.zeros((S, 3))
    damping = np.zeros(S)
    converged = np.zeros(S, dtype=bool)
    rows = np.flatnonzero(np.isfinite(top))
    for _ in range(max_steps):
        if rows.size == 0:
            break
        H, g0, Jc, residual = _kink_model(lam[rows], Vg[rows], AV[rows], Pd, Pg, nu[rows])
        # chain rule to log d; the Lagrangian's gradient adds the curvature of exp
        lag = g0 + 2 * np.einsum("sa,sak->sk", nu[rows], Jc)
        J = np.ones((len(rows), K))
        J[:, :n_d] = d[rows]
        H = J[:, :, None] * H * J[:, None, :]
        H[:, diag_d, diag_d] += (lag * J)[:, :n_d]
        H, g0, Jc = H[:, 1:, 1:], (g0 * J)[:, 1:], (Jc * J[:, None, :])[:, :, 1:]
        R, F = g0.shape
        size = np.maximum(np.abs(np.einsum("sii->s", H)) / F, _TINY)
        kkt = np.zeros((R, F + 3, F + 3))
        kkt[:, :F, :F] = H + (damping[rows] * size)[:, None, None] * np.eye(F)
        kkt[:, :F, F:] = 2 * np.swapaxes(Jc, 1, 2)
        kkt[:, F:, :F] = Jc
        rhs = np.concatenate([-g0, -residual], axis=1)
        regular = np.abs(np.linalg.det(kkt)) > 1e-300
        kkt[~regular] = np.eye(F + 3)
        sol = np.linalg.solve(kkt, rhs[:, :, None])[:, :, 0]
        step, nu_step = sol[:, :F], sol[:, F:]
        np.clip(step, -1.0, 1.0, out=step)
        d_new = d[rows].copy()
        d_new[:, 1:] *= np.exp(step[:, : n_d - 1])
        d_new = _floored(d_new, floors)
        g_new = g[rows] + step[:, n_d - 1 :]
        top_new, lam_new, Vg_new, AV_new = evaluate(d_new, g_new, M[rows])
        # the multiplier, from the old cluster basis to the new one
        Dn = d_new @ Pd
        overlap = np.einsum(
            "sip,si,siq->spq", np.conj(Vg_new[:, :, cluster]), Dn, Vg[rows][:, :, cluster]
        )
        Y = 0.5 * np.eye(2) + np.einsum("sa,aij->sij", nu_step, _PAULI)
        Y = overlap @ Y @ np.conj(np.swapaxes(overlap, 1, 2))
        trace = np.real(np.einsum("sii->s", Y))
        Y /= np.where(trace > 1e-12, trace, 1.0)[:, None, None]
        nu_new = 0.5 * np.real(np.einsum("aij,sji->sa", _PAULI, Y))
        sane = regular & np.isfinite(top_new) & (top_new <= 1.1 * best["bound"][rows])
        go, back = rows[sane], rows[~sane]
        d[go], g[go], nu[go] = d_new[sane], g_new[sane], nu_new[sane]
        lam[go], Vg[go], AV[go] = lam_new[sane], Vg_new[sane], AV_new[sane]
        damping[go] *= 0.5
        better = top_new[sane] < best["bound"][go]
        kept = go[better]
        best["bound"][kept], best["d"][kept], best["g"][kept] = (
            top_new[sane][better],
            d[kept],
            g[kept],
        )
        best["vector"][kept] = Vg[kept][:, :, -1]
        # a wild step: back to the best point, with damping
        d[back], g[back], nu[back] = best["d"][back], best["g"][back], 0.0
        damping[back] = np.maximum(10 * damping[back], 1e-2)
        if back.size:
            _, lam[back], Vg[back], AV[back] = evaluate(d[back], g[back], M[back])
        spread = (lam_new[:, -1] - lam_new[:, -2]) / np.maximum(np.abs(lam_new[:, -1]), _TINY)
        done = sane & (np.max(np.abs(step), axis=1) <= tol) & (spread <= tol)
        converged[rows[done]] = True
        keep = ~done & (damping[rows] < 1e6)
        rows = rows[keep]
    return NewtonResult(
        bound=best["bound"],
        d=best["d"],
        g=best["g"],
        vector=best["vector"],
        converged=converged,
        kink=np.ones(S, dtype=bool),
    )
