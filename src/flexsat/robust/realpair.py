"""mu of a structure of two real parameters of any repetition, exactly, vectorised over a stack.

For Delta = diag(x I_r1, y I_r2) with real x, y (two real scalar blocks, repeated r1 and r2
times) and M (N x N, N = r1 + r2),

    f(x, y) = det(I - M Delta) = sum_ij c_ij x^i y^j,   i <= r1, j <= r2,

where (-1)^(i + j) c_ij is the sum of the principal minors det(M_SS) over the index sets S with i
members in the first block and j in the second. mu(M) = 1 / r* with r* = min {||(x, y)||_inf :
f(x, y) = 0} (0 when f has no real zero). This is the case :mod:`flexsat.robust.realmu` leaves
out (there f is multilinear: no repetition), and where the D-G bound can be far above mu: a
solar-array drive angle repeated 8 times beside a hub inertia repeated twice gives D-G bounds of
0.4-0.8 where no real perturbation below 30 closes the loop. Two results, each proved on its
own:

**Lower bound: candidates.** For complex f the real zeros are isolated points (two real
equations, Re f = Im f = 0, in two unknowns), and at each one y is a common root of
g(y) = f(x, y) and of its conjugate-coefficient polynomial (for real x and y, conj(f(x, y)) is
that polynomial's value): x is a root of their resultant in y, a polynomial in x, found as an
eigenvalue of the linearised Sylvester matrix polynomial (a pencil of size 2 r2 r1, solved by the
QZ algorithm), and y a real root of g then. For real f (M real, as at zero frequency) the zero set
is a curve, and its point of least norm is a corner (f(s r, s' r) = 0) or touches a side of the
square, where the curve is tangent to it: f = df/dy = 0 on the sides x = +-r, f = df/dx = 0 on
the others; those are found the same way, with df/dy (df/dx) in place of the conjugate. Both
kinds of candidates, in both variable orders, and the corners are tried for every matrix; each
is polished by Gauss-Newton steps on f, then on det(I - M Delta) itself, and kept only when
verified (I - M Delta singular to 1e-8 relative, see ``_verified``). The smallest norm among
them gives the lower bound.

**Upper bound: no zero in a square.** On a box, f is a convex combination of its Bernstein
coefficients there (the polynomial in the box's coordinates written in the Bernstein basis of
degrees r1, r2): when 0 is outside their convex hull, each widened by a rounding allowance, f has
no zero in the box. The square [-rho, rho]^2 with rho = r (1 - margin), r the smallest candidate,
is covered by boxes bisected until each one is proved free of zeros: then mu <= 1 / rho. With
no candidate, mu = 0 is proved the same way on the four charts of R^2 (x or 1 / x, y or 1 / y),
or, where that fails, mu <= 1 / rho for the largest square proved free: up to FAR (the
matrices' unit Frobenius norm), then wider ones up to 2^40 (a badly scaled M, whose loops'
gains are far below ||M||_F). Where the candidates missed a smaller zero, or a box cannot be
proved within the depth and box budget, the matrix is left unsettled (``mu`` gives it to the
D-G solver, and keeps the smaller bound).
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import scipy.linalg

from flexsat.robust.realmu import (
    _BOXES,
    _ROUNDING,
    _hull_excludes_zero,
    over_budget,
    prove_at_margins,
)

__all__ = [
    "FAR",
    "MAX_SIZE",
    "NEGLIGIBLE",
    "no_zero_in_square",
    "pair_coefficients",
    "real_pair_mu",
]

# the largest N handled (the coefficients sum 2^N principal minors)
MAX_SIZE = 12
# a zero is verified when I - M Delta is within _VERIFY (relative, see _verified) of singular
_VERIFY = 1e-8
# a root of a pencil or polynomial is tried as a real one when |Im| <= _NEAR_REAL (|root| + 1)
_NEAR_REAL = 1e-3
# a resultant's leading matrix coefficient is divided by (its companion form) below this
# condition number; above it the pencil goes through the QZ algorithm
_LEADING_COND = 1e8
# the tangency candidates (a real f's curve of zeros) are sought where ||Im M||_F <= _TANGENCY
# ||M||_F
_TANGENCY = 1e-2
# the square's proof goes _DEPTH halvings deep (a zero at 1e-9 of the side needs ~30), with at
# most _FRONTIER boxes in all (the boxes per matrix and the rounding allowance are realmu's)
_DEPTH = 30
_FRONTIER = 1 << 17
# where no zero is near: the first square tried for an upper bound (then halved)
FAR = 1024.0
# a square of this half-side (times ||M||_F) proved free of zeros makes mu negligible: mu's
# caller skips the D-G solve there
NEGLIGIBLE = 256.0
# bisection steps on log2 rho for the largest square free of zeros, to within _BISECTION_STEP
_BISECTIONS = 6
_BISECTION_STEP = 0.2
# where the square of FAR is proved free: wider ones, up to _WIDEST (a badly scaled M, its
# loops' gains far below ||M||_F), by _WIDER bisection steps on log2 rho to within _WIDER_STEP
_WIDEST = 2.0**40
_WIDER = 5
_WIDER_STEP = 1.0
# (each within fewer boxes: a wider square that fails costs its whole budget)
_WIDER_BOXES = 256
# matrices per chunk of the principal-minor sums (memory)
_CHUNK = 64


def real_pair_mu(
    M: np.ndarray, sizes: tuple[int, int], margins: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """mu of matrices M (S, N, N) for two real scalar blocks repeated ``sizes`` = (r1, r2).

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices, N = r1 + r2 <= :data:`MAX_SIZE` (unit Frobenius norm, so that mu <= 1).
    sizes : tuple of int
        The repetitions (r1, r2), the first block in M's first r1 rows and columns.
    margins : tuple of float
        The upper bound proved is the lower bound / (1 - margin), 0 < margin < 1, for the first
        margin whose proof succeeds.

    Returns
    -------
    upper, lower : ndarray, shape (S,)
        Bounds on mu: ``upper`` (mu itself where ``settled``; elsewhere 1 / rho for the
        largest square [-rho, rho]^2 proved free of zeros, inf where none was) and ``lower``
        (0 where no zero was found), ``lower <= upper``.
    xy : ndarray, shape (S, 2)
        The real perturbation's parameters (x, y) attaining ``lower``: det(I - M diag(x I_r1,
        y I_r2)) = 0 to rounding, max(|x|, |y|) = 1 / lower (zero where ``lower`` is 0).
    settled : ndarray of bool, shape (S,)
        Where mu is found: ``upper`` = ``lower`` / (1 - margin), or 0 proved.
    tight : ndarray of bool, shape (S,)
        Where it is proved at the first margin.

    Examples
    --------
    M = [[0, 1], [-1, 0]] with x = y repeated once each: f = 1 + x y has real zeros at
    x y = -1, the least of norm at (1, -1), so mu = 1:

    >>> import numpy as np
    >>> from flexsat.robust.realpair import real_pair_mu
    >>> upper, lower, xy, settled, _ = real_pair_mu(np.array([[[0, 1], [-1, 0]]]) / np.sqrt(2),
    ...                                             (1, 1), (1e-9, 1e-5))
    >>> bool(settled[0]), round(float(lower[0]), 6), round(float(upper[0]), 6)
    (True, 0.707107, 0.707107)
    """
    S, N, _ = M.shape
    r1, r2 = sizes
    if r1 < 1 or r2 < 1 or r1 + r2 != N:
        raise ValueError(f"real_pair_mu: sizes {sizes} do not fit {N} x {N} matrices")
    if N > MAX_SIZE:
        raise ValueError(f"real_pair_mu: N = {N} > {MAX_SIZE}")
    coef, mag = pair_coefficients(M, sizes)
    xy = _candidates(M, sizes, coef)
    found = np.all(np.isfinite(xy), axis=1)
    r = np.where(found, np.max(np.abs(np.where(found[:, None], xy, 0.0)), axis=1), np.inf)
    lower = np.where(found, 1.0 / np.where(found, r, 1.0), 0.0)
    xy = np.where(found[:, None], xy, 0.0)
    settled = np.zeros(S, dtype=bool)
    tight = np.zeros(S, dtype=bool)
    upper = np.full(S, np.inf)
    prove_at_margins(
        lambda rows, rho: no_zero_in_square(coef[rows], mag[rows], rho),
        np.flatnonzero(found),
        r,
        margins,
        (upper, lower, settled, tight),
    )
    # no zero found: mu = 0 where f is proved to have none at all
    rows = np.flatnonzero(~found)
    if rows.size:
        nowhere = np.ones(rows.size, dtype=bool)
        for flip_x, flip_y in itertools.product((False, True), repeat=2):
            todo = np.flatnonzero(nowhere)
            if todo.size == 0:
                break
            c, m = coef[rows[todo]], mag[rows[todo]]
            if flip_x:
                c, m = c[:, ::-1], m[:, ::-1]
            if flip_y:
                c, m = c[:, :, ::-1], m[:, :, ::-1]
            nowhere[todo] = no_zero_in_square(c, m, np.ones(todo.size))
        settled[rows] = nowhere
        tight[rows] = nowhere
        upper[rows[nowhere]] = 0.0
    # the rest: an upper bound 1 / rho from the largest square proved free of zeros: below the
    # zero found where its proof failed (by halves), else up to FAR (bisection of log rho
    # between the unit square, mu <= ||M||_F = 1, and FAR)
    rows = np.flatnonzero(~settled & found)
    rho = r[rows] * (1.0 - margins[-1])
    while rows.size:
        done = no_zero_in_square(coef[rows], mag[rows], rho)
        upper[rows[done]] = 1.0 / rho[done]
        rows, rho = rows[~done], rho[~done] / 2.0
        keep = rho >= 1.0
        rows, rho = rows[keep], rho[keep]
    rows = np.flatnonzero(~settled & ~found)
    _widest_square(coef, mag, rows, 0.0, FAR, _BISECTIONS, _BISECTION_STEP, upper)
    # and where that was the widest tried: wider ones (mu <= ||M||_F / FAR says little of a
    # badly scaled M: entries from 1e-7 to 4e2, 1e-6 apart within a block, whose D-G bound is
    # 2.4e-6 ||M||_F)
    rows = rows[upper[rows] <= 1.0 / FAR]
    _widest_square(coef, mag, rows, np.log2(FAR), _WIDEST, _WIDER, _WIDER_STEP, upper, _WIDER_BOXES)
    upper = np.maximum(upper, lower)
    return upper, lower, xy, settled, tight


def _widest_square(
    coef: np.ndarray,
    mag: np.ndarray,
    rows: np.ndarray,
    low: float,
    widest: float,
    steps: int,
    step: float,
    upper: np.ndarray,
    boxes: int = _BOXES,
) -> None:
    """The largest square [-rho, rho]^2 proved free of zeros for some ``rows``, rho from 2^low
    (assumed proved) to ``widest`` (tried first), by ``steps`` bisection steps on log2 rho to
    within ``step`` (each proof within ``boxes``, :func:`no_zero_in_square`): 1 / rho lowers
    ``upper`` (in place) where proved."""
    low_ = np.full(rows.size, float(low))
    high = np.full(rows.size, np.log2(widest))
    trial = high.copy()
    for _ in range(steps + 1):
        if rows.size == 0:
            break
        done = no_zero_in_square(coef[rows], mag[rows], 2.0**trial, boxes=boxes)
        upper[rows[done]] = np.minimum(upper[rows[done]], 2.0 ** -trial[done])
        low_ = np.where(done, trial, low_)
        high = np.where(done, high, trial)
        go = high - low_ > step
        rows, low_, high = rows[go], low_[go], high[go]
        trial = 0.5 * (low_ + high)


@functools.cache
def _index_sets(N: int, r1: int) -> tuple[tuple[int, int, int, np.ndarray], ...]:
    """The non-empty index sets of {0..N-1} by size: (size, members in the first block,
    members in the second, the sets as rows) for each size and split."""
    out = []
    for size in range(1, N + 1):
        sets = np.array(list(itertools.combinations(range(N), size)), dtype=int)
        first = np.sum(sets < r1, axis=1)
        for i in np.unique(first):
            out.append((size, int(i), size - int(i), sets[first == i]))
    return tuple(out)


def pair_coefficients(M: np.ndarray, sizes: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients c_ij of f(x, y) = det(I - M diag(x I_r1, y I_r2)) and their error scales.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The matrices.
    sizes : tuple of int
        (r1, r2), r1 + r2 = N.

    Returns
    -------
    coef : ndarray, shape (S, r1 + 1, r2 + 1)
        f = sum c_ij x^i y^j.
    mag : ndarray, shape (S, r1 + 1, r2 + 1)
        The sum over c_ij's minors of Hadamard's bound on each (the product of its rows'
        norms): the scale of c_ij's rounding error, and a bound on |c_ij|.

    Examples
    --------
    >>> import numpy as np
    >>> from flexsat.robust.realpair import pair_coefficients
    >>> coef, _ = pair_coefficients(np.diag([2.0, 3.0])[None], (1, 1))
    >>> np.round(coef[0].real, 12).tolist()   # (1 - 2 x)(1 - 3 y)
    [[1.0, -3.0], [-2.0, 6.0]]
    """
    S, N, _ = M.shape
    r1, r2 = sizes
    coef = np.zeros((S, r1 + 1, r2 + 1), complex)
    mag = np.zeros((S, r1 + 1, r2 + 1))
    coef[:, 0, 0] = 1.0
    mag[:, 0, 0] = 1.0
    absq = np.abs(M) ** 2
    for start in range(0, S, _CHUNK):
        part = slice(start, start + _CHUNK)
        Mp, Ap = M[part], absq[part]
        for size, i, j, sets in _index_sets(N, r1):
            rows, cols = sets[:, :, None], sets[:, None, :]
            minors = np.linalg.det(Mp[:, rows, cols])
            hadamard = np.prod(np.sqrt(np.sum(Ap[:, rows, cols], axis=-1)), axis=-1)
            coef[part, i, j] += (-1) ** size * np.sum(minors, axis=1)
            mag[part, i, j] += np.sum(hadamard, axis=1)
    return coef, mag


def _value(coef: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """f(x, y) for coefficients (S, a, b) and points (S, K), by Horner's rule in y within
    Horner's rule in x (a b multiply-adds on (S, K) arrays: ten times fewer operations than
    the sum over the powers' outer products)."""
    a, b = coef.shape[1:]
    out: np.ndarray | None = None
    for i in range(a - 1, -1, -1):
        row = np.broadcast_to(coef[:, i, b - 1, None], x.shape)
        for j in range(b - 2, -1, -1):
            row = row * y + coef[:, i, j, None]
        out = row if out is None else out * x + row
    return out


def _partials(coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of df/dx and df/dy, same shape as ``coef``."""
    a, b = coef.shape[1:]
    fx = np.zeros_like(coef)
    fy = np.zeros_like(coef)
    fx[:, : a - 1] = coef[:, 1:] * np.arange(1, a)[None, :, None]
    fy[:, :, : b - 1] = coef[:, :, 1:] * np.arange(1, b)[None, None, :]
    return fx, fy


def _pencil_roots(syl: np.ndarray) -> np.ndarray:
    """The finite eigenvalues t of the matrix polynomial sum_k syl[k] t^k (syl (d + 1, n, n),
    d >= 1), by the QZ algorithm on its block companion pencil (the leading coefficient may be
    singular: its infinite eigenvalues are dropped)."""
    d, size = syl.shape[0] - 1, syl.shape[1]
    A = np.zeros((d * size, d * size), complex)
    B = np.eye(d * size, dtype=complex)
    A[: (d - 1) * size, size:] = np.eye((d - 1) * size)
    for k in range(d):
        A[(d - 1) * size :, k * size : (k + 1) * size] = -syl[k]
    B[(d - 1) * size :, (d - 1) * size :] = syl[d]
    try:
        alpha, beta = scipy.linalg.eigvals(A, B, homogeneous_eigvals=True, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return np.zeros(0, complex)
    finite = np.abs(beta) > 1e-12 * np.abs(alpha)
    return alpha[finite] / beta[finite]


def _roots(p: np.ndarray) -> np.ndarray:
    """The roots of one polynomial p (increasing degree, complex), trailing zeros dropped."""
    top = np.flatnonzero(np.abs(p) > 1e-14 * np.max(np.abs(p), initial=0.0))
    if top.size == 0 or top[-1] == 0:
        return np.zeros(0, complex)
    return np.roots(p[: top[-1] + 1][::-1])


def _candidates(M: np.ndarray, sizes: tuple[int, int], coef: np.ndarray) -> np.ndarray:
    """The verified real zero of least norm of each f, (S, 2) (nan where none is found).

    Vectorised over the stack: the resultants' eigenvalues of every matrix whose degrees are
    the same are found together (:func:`_resultant_roots_batch`), and so are the roots in the
    free variable, the corners, the polishing and the verification; where a leading
    coefficient is too small to divide by, those matrices go one at a time through
    :func:`_pencil_roots` and :func:`_roots`."""
    S = coef.shape[0]
    fx, fy = _partials(coef)
    owners, xs, ys = [], [], []
    # the conjugate's resultant vanishes identically for a real f; the tangency candidates
    # are of a real f's curve of zeros (for a clearly complex f they are not zeros), tried
    # where M is real to within _TANGENCY
    size = np.linalg.norm(M, axis=(1, 2))
    complex_f = np.flatnonzero(np.any(M.imag != 0, axis=(1, 2)))
    nearly_real = np.flatnonzero(np.linalg.norm(M.imag, axis=(1, 2)) <= _TANGENCY * size)
    # y eliminated (x = t), then x eliminated (y = t): with the conjugate (complex f) and
    # with the partial derivative along the free variable (real f: tangency)
    for swap in (False, True):
        P = np.swapaxes(coef, 1, 2) if swap else coef
        for Q, rows, conjugate in (
            (np.swapaxes(fx, 1, 2) if swap else fy, nearly_real, False),
            (np.conj(P), complex_f, True),
        ):
            if rows.size == 0:
                continue
            owner_t, t = _resultant_roots_batch(P[rows], Q[rows], conjugate)
            owner_t = rows[owner_t]
            owner_t, t = _near_real_items(owner_t, t)
            if t.size == 0:
                continue
            # g(u) = f(t, u): coefficients in the free variable, one polynomial per t
            g = np.einsum("kab,ka->kb", P[owner_t], t[:, None] ** np.arange(P.shape[1]))
            which, u = _roots_batch(g)
            which, u = _near_real_items(which, u)
            owner, t = owner_t[which], t[which]
            owners.append(owner)
            xs.append(u if swap else t)
            ys.append(t if swap else u)
    # the corners: f(r, s r) = 0
    a, b = coef.shape[1:]
    for sign in (1.0, -1.0):
        p = np.zeros((S, a + b - 1), complex)
        for i in range(a):
            p[:, i : i + b] += coef[:, i] * sign ** np.arange(b)
        owner, r = _near_real_items(*_roots_batch(p))
        owners.append(owner)
        xs.append(r)
        ys.append(sign * r)
    best = np.full((S, 2), np.nan)
    owner = np.concatenate(owners)
    if owner.size == 0:
        return best
    x, y = np.concatenate(xs), np.concatenate(ys)
    # each matrix's candidates in a row of a padded (S, K) array, then polished together
    order = np.argsort(owner, kind="stable")
    owner, x, y = owner[order], x[order], y[order]
    count = np.bincount(owner, minlength=S)
    slot = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
    pts = np.full((S, int(count.max()), 2), np.nan)
    pts[owner, slot, 0], pts[owner, slot, 1] = x, y
    pts = _polish(coef, fx, fy, pts)[owner, slot]
    norms = np.max(np.abs(pts), axis=1)
    usable = np.all(np.isfinite(pts), axis=1) & (norms > 0)
    owner, pts, norms = owner[usable], pts[usable], norms[usable]
    # the candidate of least (polished) norm that verifies, per matrix: each matrix's
    # candidates in that order, verified a rank at a time (each verification is the
    # candidate's own, so the first to pass is the one the least norm among all verified
    # would pick; the rest are never verified)
    first = np.lexsort((norms, owner))
    owner, pts = owner[first], pts[first]
    count = np.bincount(owner, minlength=S)
    rank = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
    with np.errstate(all="ignore"):
        norm_2 = np.zeros(S)
        present = np.flatnonzero(count)
        norm_2[present] = np.linalg.norm(M[present], 2, axis=(1, 2))
    open_ = np.ones(S, dtype=bool)
    for k in range(int(count.max(initial=0))):
        take = np.flatnonzero((rank == k) & open_[owner])
        if take.size == 0:
            break
        point, ok = _verified(M[owner[take]], sizes, pts[take], norm_2[owner[take]])
        best[owner[take[ok]]] = point[ok]
        open_[owner[take[ok]]] = False
    return best


def _near_real_items(owner: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The near-real values of z (flat, each with its owner) as real numbers."""
    keep = np.abs(z.imag) <= _NEAR_REAL * (np.abs(z) + 1.0)
    return owner[keep], z[keep].real


def _degrees(P: np.ndarray, axis: int) -> np.ndarray:
    """The degree of each P (coefficients (S, a, b)) along ``axis`` (1 or 2; -1 for zero)."""
    nonzero = np.any(P != 0, axis=3 - axis)  # (S, length along axis)
    last = nonzero.shape[1] - 1 - np.argmax(nonzero[:, ::-1], axis=1)
    return np.where(np.any(nonzero, axis=1), last, -1)


def _resultant_roots_batch(
    P: np.ndarray, Q: np.ndarray, conjugate: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The roots t of the resultant in y of P(t, y) and Q(t, y) for each pair (P[s], Q[s])
    (coefficients (S, a, b), t on the first axis), flat: (owner, root). They are the finite
    eigenvalues of the linearised Sylvester matrix polynomial.

    With ``conjugate`` (Q = conj(P) coefficientwise), the Sylvester matrix's rows of Q are
    those of P conjugated (for real t): its rows of P replaced by their real parts and its
    rows of Q by the imaginary parts of P's (an invertible row transform, the same
    eigenvalues) make the matrix polynomial real, and its eigenproblem real (a quarter of
    the complex one's arithmetic; real roots come out real, the others in conjugate pairs).

    Matrices with the same degrees share one Sylvester matrix polynomial shape; where its
    leading matrix coefficient is well conditioned, the pencil is the standard eigenproblem of
    its block companion matrix, solved for all of them in one call; the others go through the
    QZ algorithm one at a time (:func:`_pencil_roots`)."""
    m, n = _degrees(P, 2), _degrees(Q, 2)
    owners, roots = [], []
    valid = (m >= 1) & (n >= 0)
    keys = np.stack([m, n], axis=1)
    for key in np.unique(keys[valid], axis=0):
        mk, nk = int(key[0]), int(key[1])
        rows = np.flatnonzero(valid & (m == mk) & (n == nk))
        size = mk + nk
        d = max(P.shape[1], Q.shape[1]) - 1
        syl = np.zeros((rows.size, d + 1, size, size), complex)
        for row in range(nk):
            for j in range(mk + 1):
                syl[:, : P.shape[1], row, row + mk - j] = P[rows, :, j]
        for row in range(mk):
            for j in range(nk + 1):
                syl[:, : Q.shape[1], nk + row, row + nk - j] = Q[rows, :, j]
        if conjugate and mk == nk:
            syl = np.concatenate([syl[:, :, :nk].real, syl[:, :, :nk].imag], axis=2)
        present = np.any(syl != 0, axis=(2, 3))  # (G, d + 1)
        top = d - np.argmax(present[:, ::-1], axis=1)
        top = np.where(np.any(present, axis=1), top, 0)
        for dk in np.unique(top):
            part = rows[top == dk]
            if dk == 0:
                continue
            sub = syl[top == dk, : dk + 1]
            lead = sub[:, dk]
            with np.errstate(all="ignore"):
                cond = np.linalg.cond(lead)
            good = np.isfinite(cond) & (cond < _LEADING_COND)
            for k in np.flatnonzero(~good):
                ev = _pencil_roots(sub[k])
                owners.append(np.full(ev.size, part[k]))
                roots.append(ev)
            if not np.any(good):
                continue
            sub = sub[good]
            G = sub.shape[0]
            # block companion of lead^-1 (sum_k syl_k t^k): shifts above, the last block row
            # -lead^-1 [syl_0 ... syl_{d-1}]
            tail = np.linalg.solve(
                sub[:, dk], np.concatenate(list(np.moveaxis(sub[:, :dk], 1, 0)), axis=-1)
            )
            C = np.zeros((G, dk * size, dk * size), sub.dtype)
            C[:, : (dk - 1) * size, size:] = np.eye((dk - 1) * size)
            C[:, (dk - 1) * size :, :] = -tail
            ev = np.linalg.eigvals(C)
            owners.append(np.repeat(part[good], ev.shape[1]))
            roots.append(ev.ravel())
    if not owners:
        return np.zeros(0, dtype=int), np.zeros(0, complex)
    owner, root = np.concatenate(owners), np.concatenate(roots)
    finite = np.isfinite(root)
    return owner[finite], root[finite]


def _roots_batch(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_roots` of each polynomial p (K, n) (increasing degree), flat: (owner, root).
    Those of full degree (a leading coefficient above 1e-14 of the largest) are the eigenvalues
    of their companion matrices, in one call; the others go through :func:`_roots`."""
    K, n = p.shape
    owners, roots = [], []
    if n < 2 or K == 0:
        return np.zeros(0, dtype=int), np.zeros(0, complex)
    scale = np.max(np.abs(p), axis=1)
    full = np.abs(p[:, -1]) > 1e-14 * scale
    rows = np.flatnonzero(full)
    if rows.size:
        C = np.zeros((rows.size, n - 1, n - 1), complex)
        C[:, 0, :] = -p[rows, -2::-1] / p[rows, -1:]
        C[:, np.arange(1, n - 1), np.arange(n - 2)] = 1.0
        ev = np.linalg.eigvals(C)
        owners.append(np.repeat(rows, n - 1))
        roots.append(ev.ravel())
    for k in np.flatnonzero(~full):
        ev = _roots(p[k])
        owners.append(np.full(ev.size, k))
        roots.append(ev)
    owner, root = np.concatenate(owners), np.concatenate(roots)
    finite = np.isfinite(root)
    return owner[finite], root[finite]


def _verified(
    M: np.ndarray, sizes: tuple[int, int], points: np.ndarray, norm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Candidates ``points`` (P, 2) of matrices M (P, N, N), ``norm`` = ||M||_2 (P,), after
    Gauss-Newton steps on det(I - M Delta) itself, and whether each is verified: I - M Delta
    is then singular to 1e-8 relative (its smallest singular value at most 1e-8 ||M||_2
    ||Delta||_2: I - M' Delta is singular for some M' within 1e-8 ||M||_2 of M)."""
    P, N, _ = M.shape
    first = np.arange(N) < sizes[0]
    eye = np.eye(N)

    def distance(rows: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        A = eye - M[rows] * np.where(first[None, :], x[:, None], y[:, None])[:, None, :]
        smallest = np.linalg.svd(A, compute_uv=False)[:, -1]
        scale = np.maximum(norm[rows] * np.maximum(np.abs(x), np.abs(y)), 1e-300)
        return smallest / scale, A

    x, y = points[:, 0].astype(float), points[:, 1].astype(float)
    if P == 0:
        return points.copy(), np.zeros(0, dtype=bool)
    with np.errstate(all="ignore"):
        ratio, A = distance(np.arange(P), x, y)
        active = ratio > _VERIFY
        for _ in range(3):
            rows = np.flatnonzero(active)
            if rows.size == 0:
                break
            Ar, Mr = A[rows], M[rows]
            f = np.linalg.det(Ar)
            finite = np.isfinite(f) & (f != 0)
            solved = np.zeros(Mr.shape, complex)
            inv_ok = finite.copy()
            if np.any(finite):
                try:
                    solved[finite] = np.linalg.solve(Ar[finite], Mr[finite])
                except np.linalg.LinAlgError:
                    for k in np.flatnonzero(finite):
                        try:
                            solved[k] = np.linalg.solve(Ar[k], Mr[k])
                        except np.linalg.LinAlgError:
                            inv_ok[k] = False
            inner = np.diagonal(solved, axis1=1, axis2=2)
            # df/dx = -f tr(A^-1 M E_x) (E_x the first block's slots), likewise y
            gx = -f * np.sum(inner[:, first], axis=1)
            gy = -f * np.sum(inner[:, ~first], axis=1)
            J = np.stack([np.stack([gx.real, gy.real], -1), np.stack([gx.imag, gy.imag], -1)], -2)
            JJ = J @ np.swapaxes(J, -1, -2)
            ridge = (1e-14 * np.trace(JJ, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(2)
            F = np.stack([f.real, f.imag], -1)
            step = -(np.swapaxes(J, -1, -2) @ np.linalg.solve(JJ + ridge, F[..., None]))[..., 0]
            tx, ty = x[rows] + step[:, 0], y[rows] + step[:, 1]
            trial, A_trial = distance(rows, tx, ty)
            better = inv_ok & (trial < ratio[rows])
            take = rows[better]
            x[take], y[take], ratio[take], A[take] = (
                tx[better],
                ty[better],
                trial[better],
                A_trial[better],
            )
            active[rows[~better]] = False
            active &= ratio > _VERIFY
    return np.stack([x, y], -1), ratio <= _VERIFY


def _polish(
    coef: np.ndarray, fx: np.ndarray, fy: np.ndarray, pts: np.ndarray, steps: int = 4
) -> np.ndarray:
    """Gauss-Newton steps on f(x, y) = 0 over real (x, y) (the least-norm step: for real f,
    whose Jacobian has rank one, a step onto the curve), each kept where it lowers |f|."""
    x, y = pts[..., 0].copy(), pts[..., 1].copy()
    with np.errstate(all="ignore"):
        value = _value(coef, x, y)
        for _ in range(steps):
            gx, gy = _value(fx, x, y), _value(fy, x, y)
            # J = [[Re gx, Re gy], [Im gx, Im gy]], F = [Re f, Im f]; step = -J^T (J J^T)^+ F
            J = np.stack([np.stack([gx.real, gy.real], -1), np.stack([gx.imag, gy.imag], -1)], -2)
            F = np.stack([value.real, value.imag], -1)
            JJ = J @ np.swapaxes(J, -1, -2)
            ridge = 1e-14 * np.trace(JJ, axis1=-2, axis2=-1)[..., None, None] * np.eye(2)
            w = np.linalg.solve(JJ + ridge + 1e-300 * np.eye(2), F[..., None])
            step = -(np.swapaxes(J, -1, -2) @ w)[..., 0]
            tx, ty = x + step[..., 0], y + step[..., 1]
            trial = _value(coef, tx, ty)
            better = np.isfinite(trial) & (np.abs(trial) < np.abs(value))
            x, y = np.where(better, tx, x), np.where(better, ty, y)
            value = np.where(better, trial, value)
    return np.stack([x, y], -1)


@functools.cache
def _bernstein(n: int) -> np.ndarray:
    """U (n + 1, n + 1): Bernstein coefficients on [0, 1] = U @ power coefficients."""
    U = np.zeros((n + 1, n + 1))
    for m in range(n + 1):
        for k in range(m + 1):
            U[m, k] = math.comb(m, k) / math.comb(n, k)
    return U


@functools.cache
def _halves(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The de Casteljau maps (n + 1, n + 1) from Bernstein coefficients on [0, 1] to those on
    [0, 1/2] and [1/2, 1]: nonnegative, each row summing to 1 (convex combinations)."""
    left = np.zeros((n + 1, n + 1))
    right = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for j in range(k + 1):
            left[k, j] = math.comb(k, j) / 2.0**k
        for j in range(k, n + 1):
            right[k, j] = math.comb(n - k, j - k) / 2.0 ** (n - k)
    return left, right


def no_zero_in_square(
    coef: np.ndarray,
    mag: np.ndarray,
    rho: np.ndarray,
    extra: np.ndarray | None = None,
    boxes: int = _BOXES,
) -> np.ndarray:
    """Whether f(x, y) = sum_ij c_ij x^i y^j is proved free of zeros on the square
    [-rho, rho]^2, by bisection into boxes each proved by its Bernstein coefficients.

    The square is cut into its four quadrants first, on which x = +-rho v, y = +-rho w with
    v, w in [0, 1] scale the coefficients (no cancellation); the halves of a box come from its
    coefficients by de Casteljau's maps (convex combinations), and so do the bounds on their
    errors: those of the error polynomial sum_ij e_ij |x|^i |y|^j (e_ij the coefficients'
    rounding allowance plus ``extra``) on the box, plus a few eps of the coefficients at every
    split.

    Parameters
    ----------
    coef : ndarray, shape (S, a, b) or (S, V, a, b)
        The coefficients c_ij of each polynomial (complex); with V, of the V vertices of a
        family of polynomials per square (every convex combination of them is proved).
    mag : ndarray, shape like ``coef``
        The scale of each coefficient's rounding error (:func:`pair_coefficients`).
    rho : ndarray, shape (S,)
        The squares' half-sides.
    extra : ndarray, shape (S, a, b) or like ``coef``, optional
        Bounds on the coefficients' errors beyond rounding: the proof then holds for every
        polynomial whose coefficients are within them (of every vertex).
    boxes : int, optional
        The most open boxes of one square at a level (more: not proved).

    Returns
    -------
    ndarray of bool, shape (S,)
        Where the square is proved free of zeros (False: not proved within the depth and
        box budget, or a zero is there).

    Examples
    --------
    f = (1 - 2 x)(1 - 3 y) vanishes on x = 1/2 and y = 1/3:

    >>> import numpy as np
    >>> from flexsat.robust.realpair import no_zero_in_square, pair_coefficients
    >>> coef, mag = pair_coefficients(np.diag([2.0, 3.0])[None], (1, 1))
    >>> no_zero_in_square(coef, mag, np.array([0.3])).tolist()
    [True]
    >>> no_zero_in_square(coef, mag, np.array([0.34])).tolist()
    [False]
    """
    if coef.ndim == 3:
        # one polynomial per square: a family of one vertex
        coef, mag = coef[:, None], mag[:, None]
    if extra is not None and extra.ndim == 3:
        extra = extra[:, None]
    S, V, a, b = coef.shape
    Ux, Uy = _bernstein(a - 1), _bernstein(b - 1)
    (lx, rx), (ly, ry) = _halves(a - 1), _halves(b - 1)
    eps = np.finfo(float).eps
    error = _ROUNDING * eps * (mag * (a + b) + np.abs(coef))
    if extra is not None:
        error = error + extra
    powers = (rho[:, None] ** np.arange(a))[:, None, :, None] * (rho[:, None] ** np.arange(b))[
        :, None, None, :
    ]
    with np.errstate(all="ignore"):
        scaled = coef * powers
        scaled_error = error * powers
    bern, err = [], []
    for sx, sy in itertools.product((1.0, -1.0), repeat=2):
        quadrant = scaled * (sx ** np.arange(a))[:, None] * (sy ** np.arange(b))[None, :]
        bern.append(Ux @ quadrant @ Uy.T)
        err.append(Ux @ (scaled_error + 4 * eps * np.abs(quadrant)) @ Uy.T)
    # (quadrant, matrix) -> matrix-major: box k of matrix s at 4 s + k
    bern = np.stack(bern, axis=1).reshape(4 * S, V, a, b)
    err = np.stack(err, axis=1).reshape(4 * S, V, a, b)
    owner = np.repeat(np.arange(S), 4)
    proved = np.ones(S, dtype=bool)
    every = (1, 2, 3)
    for depth in range(_DEPTH + 1):
        if owner.size == 0:
            return proved
        with np.errstate(all="ignore"):
            free = _hull_excludes_zero(bern.reshape(owner.size, -1), np.max(err, axis=every))
        free &= np.all(np.isfinite(bern), axis=every) & np.all(np.isfinite(err), axis=every)
        owner, bern, err = owner[~free], bern[~free], err[~free]
        if owner.size == 0 or depth == _DEPTH:
            break
        over = over_budget(owner, S, 4, boxes, _FRONTIER)
        if np.any(over):
            proved &= ~over
            keep = ~over[owner]
            owner, bern, err = owner[keep], bern[keep], err[keep]
        bern, err = _quarters(bern, lx, rx, ly, ry), _quarters(err, lx, rx, ly, ry)
        err += 4 * eps * np.max(np.abs(bern), axis=every, keepdims=True)
        owner = np.repeat(owner, 4)
    proved[owner] = False
    return proved


def _quarters(
    X: np.ndarray, lx: np.ndarray, rx: np.ndarray, ly: np.ndarray, ry: np.ndarray
) -> np.ndarray:
    """The four quarters' Bernstein coefficients (4 P, a, b) of boxes' coefficients X (P, a, b):
    x halves (rows) times y halves (columns), each box's four quarters together."""
    x_halves = np.stack([lx @ X, rx @ X], axis=1)  # (P, 2, a, b)
    return np.stack([x_halves @ ly.T, x_halves @ ry.T], axis=2).reshape(-1, *X.shape[1:])
