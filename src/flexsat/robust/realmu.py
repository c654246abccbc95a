"""mu of a structure of two or three real scalars, exactly, vectorised over a stack.

For Delta = diag(delta_1, ..., delta_k) with real delta_i (k = 2 or 3 non-repeated real scalar
blocks) and M (k x k),

    f(delta) = det(I - M diag(delta)) = sum over subsets S of (-1)^|S| det(M_SS) prod_S delta_i

is multilinear in delta, and mu(M) = 1 / r* with r* = min { ||delta||_inf : f(delta) = 0 }
(0 when f has no real zero). Two results are computed, each proved on its own:

**Lower bound: candidates.** Let delta* be a minimiser, A the set of coordinates at
|delta_i| = r* (never empty: f(0) = 1), with signs s, and F the others. Near delta*, every point
(r, delta_F) with f(s r, delta_F) = 0 and |delta_F| < r lies in the zero set with norm r, so
(r*, delta*_F) minimises r subject to the two real equations Re f = Im f = 0 in the 1 + |F|
variables (r, delta_F). By the Fritz John conditions (no constraint qualification needed for
equality constraints), e_1 and the two rows of the Jacobian of (Re f, Im f) are linearly
dependent in R^(1+|F|). So:

- |F| = 0 (a corner, delta = s r): r* is a positive real root of the polynomial f(s r)
  (degree k; never identically zero, f(0) = 1);
- |F| = 1 (free coordinate x): f = p(r) + q(r) x, three vectors in R^2 are always dependent,
  and the solutions are x = -p / q with Im(p conj(q)) = 0, a real polynomial of degree 2 (k - 1)
  in r (where q(r*) != 0);
- |F| = 2 (k = 3; fixed coordinate t = delta_i = +-r, free x, y): f = a + b x + c y + d x y with
  a, b, c, d affine in t. Where u = c + d x != 0, y = -(a + b x) / u is real exactly when
  q(x) = Im((a + b x) conj(u)) = alpha x^2 + beta x + gamma = 0, and the 2 x 2 Jacobian of
  (Re f, Im f) in (x, y) is singular exactly when q'(x) = 0 (its determinant is -q'(x)). So x is
  a double root of q: the discriminant beta^2 - 4 alpha gamma (a quartic in t) vanishes and
  x = -beta / (2 alpha) (where alpha(t*) != 0).

The corner candidates are the real roots of Re f(s r), the others those of the real
polynomials above (closed forms, each family parametrised by the first fixed coordinate t so
that one polynomial covers both of its signs). Every candidate is a point of the zero set once
it is verified (|f(delta)| below 1e-8 of sum_S per(|M_SS|) |prod_S delta_i|, the scale of its
rounding error); the smallest norm among them gives
the lower bound 1 / ||delta||_inf and the perturbation diag(delta). The cases left out above
(q(r*) = 0, u = 0, alpha(t*) = 0, a polynomial that vanishes identically, as for a real M whose
zero set is a surface) can make the enumeration miss the minimiser; the upper bound does not
rely on it being complete.

**Upper bound: no zero in a box.** Multilinear interpolation is exact for a multilinear f, so on
a box B, f(delta) is a convex combination of f at B's 2^k vertices: when 0 is outside the
convex hull of those values, each widened by a rounding allowance (64 eps sum_S per(|M_SS|)
rho^|S|, which covers the coefficients' errors too: a minor that cancels keeps the error of its
terms), f has no zero in B. The cube [-rho, rho]^k with rho = r (1 - margin), r the smallest
candidate, is covered by boxes bisected until each one is proved free of zeros (the mapping
theorem, as in de Gaston and Safonov, "Exact calculation of the multiloop stability margin",
IEEE Trans. Automatic Control 33(2), 1988): then mu <= 1 / rho. No zero at all (mu = 0) is
proved the same way on the 2^k charts of R^k (:func:`_no_zero_anywhere`). Where the
enumeration missed a smaller zero, or a box cannot be proved within the depth and box budget,
the matrix is left unsettled (``mu`` gives it to the D-G solver).
"""

from __future__ import annotations

import decimal
import functools
import itertools
import math
from collections.abc import Callable
from fractions import Fraction

import numpy as np

__all__ = [
    "coefficients",
    "magnitudes",
    "monomials",
    "over_budget",
    "prove_at_margins",
    "real_scalar_mu",
    "two_scalars_exact",
]

# a candidate zero is kept when |f| <= _VERIFY times the sum of its terms' moduli
_VERIFY = 1e-8
# a polynomial root is taken for a real one when |Im| <= _NEAR_REAL |root| (the closed forms
# lose digits; it is then polished in real arithmetic and verified on f)
_NEAR_REAL = 1e-3
# the box proof: depth, boxes per matrix at any depth and in all (memory: about 200 bytes a
# box), and the rounding allowance on each vertex value (in units of eps times the sum of its
# terms' moduli)
_DEPTH = 22
_BOXES = 4096
_FRONTIER = 1 << 18
_ROUNDING = 64.0
_STEPS = np.array([-1.0, 0.0, 1.0])
# two_scalars_exact: the decimal digits of its one irrational step (a square root), doubled
# until two precisions agree to _AGREE relative, at most _MOST_DIGITS
_DIGITS = 60
_MOST_DIGITS = 1000
_AGREE = Fraction(1, 10**30)


def real_scalar_mu(
    M: np.ndarray, margins: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """mu of matrices M (S, k, k), k = 2 or 3, for k real scalar blocks.

    Parameters
    ----------
    M : ndarray, shape (S, k, k)
        The matrices (unit Frobenius norm, so that mu <= 1).
    margins : tuple of float
        The upper bound proved is the lower bound / (1 - margin), 0 < margin < 1, for the first
        margin of the tuple whose proof succeeds (a tight one first: where the candidate is a
        double root, found to about 1e-8 only, a looser one can still prove it).

    Returns
    -------
    upper, lower : ndarray, shape (S,)
        Bounds on mu: ``upper`` (inf where not proved) and ``lower`` (0 where no zero was
        found), ``lower <= upper``.
    delta : ndarray, shape (S, k)
        The real perturbation attaining ``lower``: det(I - M diag(delta)) = 0 to rounding,
        ||delta||_inf = 1 / lower (zero where ``lower`` is 0).
    settled : ndarray of bool, shape (S,)
        Where ``upper`` is proved (the other rows keep their lower bound).
    tight : ndarray of bool, shape (S,)
        Where it is proved at the first margin.
    """
    S, k, _ = M.shape
    if k not in (2, 3):
        raise ValueError(f"real_scalar_mu: k = {k} real scalars, must be 2 or 3")
    coef, mag = coefficients(M), magnitudes(M)
    delta = _candidates(coef, mag, k)
    found = np.any(delta != 0, axis=1)
    r = np.max(np.abs(delta), axis=1)
    lower = np.where(found, 1.0 / np.where(found, r, 1.0), 0.0)
    settled = np.zeros(S, dtype=bool)
    upper = np.full(S, np.inf)
    tight = np.zeros(S, dtype=bool)
    prove_at_margins(
        lambda rows, rho: _no_zero_in_cube(coef[rows], mag[rows], rho, k),
        np.flatnonzero(found),
        r,
        margins,
        (upper, lower, settled, tight),
    )
    # no candidate: mu = 0 where f is proved to have no real zero at all
    rows = np.flatnonzero(~found)
    if rows.size:
        nowhere = _no_zero_anywhere(coef[rows], mag[rows], k)
        settled[rows] = nowhere
        tight[rows] = nowhere
        upper[rows[nowhere]] = 0.0
    return upper, lower, delta, settled, tight


def prove_at_margins(
    prove: Callable[[np.ndarray, np.ndarray], np.ndarray],
    rows: np.ndarray,
    r: np.ndarray,
    margins: tuple[float, ...],
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> np.ndarray:
    """The upper bounds lower / (1 - m) proved at the first margin m that a proof accepts.

    Parameters
    ----------
    prove : callable
        ``prove(rows, rho)`` -> bool array: whether each row's cube (or square) of radius rho
        is proved free of zeros.
    rows : ndarray of int
        The matrices with a zero found.
    r : ndarray, shape (S,)
        The norm of each matrix's zero (1 / its lower bound).
    margins : tuple of float
        Tried in order, 0 < m < 1.
    out : tuple of ndarray
        (upper, lower, settled, tight), each (S,): upper, settled and tight are written for the
        rows proved (tight: at the first margin).

    Returns
    -------
    ndarray of int
        The rows left unproved.
    """
    upper, lower, settled, tight = out
    for n, margin in enumerate(margins):
        if rows.size == 0:
            break
        done = prove(rows, r[rows] * (1.0 - margin))
        settled[rows[done]] = True
        tight[rows[done]] = n == 0
        upper[rows[done]] = lower[rows[done]] / (1.0 - margin)
        rows = rows[~done]
    return rows


def _no_zero_anywhere(coef: np.ndarray, mag: np.ndarray, k: int) -> np.ndarray:
    """Whether f (coefficients (S, 2^k)) is proved to have no real zero: R^k is the union of the
    2^k charts where each |delta_i| <= 1 or |eta_i| <= 1 with eta_i = 1 / delta_i, and on a chart
    f / prod(delta_i inverted) is multilinear in its coordinates with the coefficients of the
    masks XOR the chart's (delta_i f_1 + f_0 = (f_1 + eta_i f_0) / eta_i): each chart's unit
    cube is proved free of zeros (including eta_i = 0, the points at infinity: stricter)."""
    masks = np.arange(1 << k)
    proved = np.ones(coef.shape[0], dtype=bool)
    for chart in range(1 << k):
        rows = np.flatnonzero(proved)
        if rows.size == 0:
            break
        chart_masks = masks ^ chart
        proved[rows] = _no_zero_in_cube(
            coef[rows][:, chart_masks], mag[rows][:, chart_masks], np.ones(rows.size), k
        )
    return proved


@functools.cache
def _subsets(k: int) -> tuple[tuple[int, tuple[int, ...]], ...]:
    """Each non-empty subset of k indices as (its bit mask, its indices in order)."""
    return tuple((mask, tuple(i for i in range(k) if mask >> i & 1)) for mask in range(1, 1 << k))


def coefficients(M: np.ndarray) -> np.ndarray:
    """The coefficients of f(delta) = det(I - M diag(delta)), multilinear in delta.

    Parameters
    ----------
    M : ndarray, shape (S, k, k)
        The matrices.

    Returns
    -------
    ndarray, shape (S, 2^k)
        Entry ``mask``: (-1)^|S| det(M_SS) for the subset S of the bits of ``mask``, the
        coefficient of prod_{i in S} delta_i (entry 0 is 1).
    """
    S, k, _ = M.shape
    coef = np.zeros((S, 1 << k), complex)
    coef[:, 0] = 1.0
    for mask, idx in _subsets(k):
        sub = M[:, list(idx)][:, :, list(idx)]
        coef[:, mask] = (-1) ** len(idx) * np.linalg.det(sub)
    return coef


def magnitudes(M: np.ndarray) -> np.ndarray:
    """The scales of the rounding errors of :func:`coefficients`.

    Parameters
    ----------
    M : ndarray, shape (S, k, k)
        The matrices.

    Returns
    -------
    ndarray, shape (S, 2^k)
        The permanent of |M_SS| for each subset S: it bounds |det(M_SS)| and every product in
        its expansion, so that a minor that cancels to near zero, as in a nilpotent M, keeps
        the error of its terms (the evaluation's rounding allowance is a multiple of eps times
        sum_S per(|M_SS|) |prod_S delta_i|).
    """
    S, k, _ = M.shape
    A = np.abs(M)
    mag = np.ones((S, 1 << k))
    for mask, idx in _subsets(k):
        total = np.zeros(S)
        for perm in itertools.permutations(idx):
            term = np.ones(S)
            for row, col in zip(idx, perm, strict=True):
                term = term * A[:, row, col]
            total += term
        mag[:, mask] = total
    return mag


def monomials(delta: np.ndarray) -> np.ndarray:
    """The monomials of a multilinear function's expansion at ``delta``.

    Parameters
    ----------
    delta : ndarray, shape (..., k)
        Points.

    Returns
    -------
    ndarray, shape (..., 2^k)
        prod_{i in mask} delta_i for every mask (entry 0 is 1).
    """
    mono = np.ones((*delta.shape[:-1], 1), dtype=delta.dtype)
    for i in range(delta.shape[-1]):
        mono = np.concatenate([mono, mono * delta[..., i : i + 1]], axis=-1)
    return mono


@functools.cache
def _restriction(k: int, weights: tuple[float, ...]) -> np.ndarray:
    """The linear map from f's coefficients (2^k) to those of f restricted to delta_i = w_i t
    on the coordinates with w_i != 0, as polynomials in t for each subset of the others:
    (2^|free|, k + 1, 2^k), the subsets in mask order of the free coordinates."""
    free = [i for i in range(k) if weights[i] == 0]
    T = np.zeros((1 << len(free), k + 1, 1 << k))
    for mask in range(1 << k):
        members = [i for i in range(k) if mask >> i & 1]
        sub = sum(1 << n for n, i in enumerate(free) if i in members)
        on = [i for i in members if weights[i] != 0]
        T[sub, len(on), mask] = float(np.prod([weights[i] for i in on]))
    return T


def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of batched polynomials (..., n), (..., m) -> (..., n + m - 1), increasing
    degree."""
    shape = (*np.broadcast_shapes(a.shape[:-1], b.shape[:-1]), a.shape[-1] + b.shape[-1] - 1)
    out = np.zeros(shape, np.result_type(a, b))
    for i in range(a.shape[-1]):
        out[..., i : i + b.shape[-1]] += a[..., i : i + 1] * b
    return out


def _polyval(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched polynomials p (..., n) (increasing degree) at x (..., r): (..., r)."""
    out = np.zeros(np.broadcast_shapes((*p.shape[:-1], 1), x.shape), np.result_type(p, x))
    for i in range(p.shape[-1] - 1, -1, -1):
        out = out * x + p[..., i : i + 1]
    return out


def _real_roots(p: np.ndarray) -> np.ndarray:
    """The real roots of real polynomials p (..., n), n <= 5 (increasing degree), nan-padded
    (..., 2 (n - 1)): those of p itself, then, where (|p_0| / |p_d|)^(1 / d) (d the highest
    nonzero degree, the roots' typical modulus) is beyond 1e+-2, those of p in the variable
    scaled by it (a root at 1e5, mu near 1e-5 ||M||_F, is then as well resolved as one at 1;
    both, since a leading coefficient at rounding level, as a rank-deficient M gives, would
    make that scale meaningless)."""
    shape = p.shape
    n = shape[-1]
    p = p.reshape(-1, n)
    top = np.zeros(p.shape[0], dtype=int)
    for i in range(1, n):
        top = np.where(p[:, i] != 0, i, top)
    rows = np.arange(p.shape[0])
    lead, const = np.abs(p[rows, top]), np.abs(p[:, 0])
    with np.errstate(all="ignore"):
        scale = (const / lead) ** (1.0 / np.maximum(top, 1))
    scale = np.where((top > 0) & (const > 0) & np.isfinite(scale) & (scale > 0), scale, 1.0)
    out = np.full((p.shape[0], 2 * (n - 1)), np.nan)
    out[:, : n - 1] = _real_roots_of(p)
    far = np.flatnonzero((scale > 1e2) | (scale < 1e-2))
    if far.size:
        s = scale[far, None]
        out[far, n - 1 :] = _real_roots_of(p[far] * s ** np.arange(n)) * s
    return out.reshape((*shape[:-1], 2 * (n - 1)))


def _real_roots_of(p: np.ndarray) -> np.ndarray:
    """The body of :func:`_real_roots` for one scaling: p (S, n) -> (S, n - 1). Coefficients
    below 1e-13 of the largest are dropped (their roots are beyond 1e13), closed forms give the
    roots of each effective degree; a root whose imaginary part is below 1e-3 of its modulus is
    taken for a real one and polished by two Newton steps in real arithmetic (each kept where
    it reduces |p|). Every candidate is verified on f afterwards."""
    n = p.shape[1]
    roots = np.full((p.shape[0], n - 1), np.nan + 0j)
    size = np.abs(p[:, 0])
    for i in range(1, n):
        size = np.maximum(size, np.abs(p[:, i]))
    degree = np.zeros(p.shape[0], dtype=int)
    for i in range(1, n):
        degree = np.where(np.abs(p[:, i]) > 1e-13 * size, i, degree)
    with np.errstate(all="ignore"):
        for deg in range(1, n):
            rows = np.flatnonzero(degree == deg)
            if rows.size:
                monic = p[rows, :deg] / p[rows, deg : deg + 1]
                roots[rows, :deg] = _MONIC_ROOTS[deg](monic.astype(complex))
        real = np.abs(roots.imag) <= _NEAR_REAL * np.abs(roots)
        out = np.where(real, roots.real, np.nan)
        value = _polyval(p, out)
        slope_poly = p[:, 1:] * np.arange(1, n)
        for _ in range(2):
            trial = out - value / _polyval(slope_poly, out)
            trial_value = _polyval(p, trial)
            better = np.abs(trial_value) < np.abs(value)
            out = np.where(better, trial, out)
            value = np.where(better, trial_value, value)
    return out


def _roots1(c: np.ndarray) -> np.ndarray:
    return -c[:, :1]


def _roots2(c: np.ndarray) -> np.ndarray:
    b, a0 = c[:, 1], c[:, 0]
    s = np.sqrt(b * b - 4 * a0)
    s = np.where(np.real(np.conj(b) * s) >= 0, s, -s)
    q = -0.5 * (b + s)
    other = np.where(q != 0, a0 / np.where(q != 0, q, 1), 0)
    return np.stack([q, other], axis=1)


def _cbrt(z: np.ndarray) -> np.ndarray:
    return np.where(z == 0, 0, np.abs(z) ** (1 / 3) * np.exp(1j * np.angle(z) / 3))


def _roots3(c: np.ndarray) -> np.ndarray:
    """x^3 + a x^2 + b x + d (c = [d, b, a]): Cardano on the depressed cubic."""
    d, b, a = c[:, 0], c[:, 1], c[:, 2]
    p = b - a * a / 3
    q = 2 * a**3 / 27 - a * b / 3 + d
    s = np.sqrt(q * q / 4 + p**3 / 27)
    s = np.where(np.real(np.conj(q) * s) >= 0, s, -s)
    u = _cbrt(-q / 2 - s)
    w = np.exp(2j * np.pi / 3)
    us = u[:, None] * np.array([1, w, w * w])
    with np.errstate(all="ignore"):
        y = us - np.where(us != 0, p[:, None] / (3 * np.where(us != 0, us, 1)), 0)
    return y - a[:, None] / 3


def _roots4(c: np.ndarray) -> np.ndarray:
    """x^4 + a x^3 + b x^2 + e x + d (c = [d, e, b, a]): Ferrari's resolvent."""
    d, e, b, a = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    p = b - 3 * a * a / 8
    q = e - a * b / 2 + a**3 / 8
    r = d - a * e / 4 + a * a * b / 16 - 3 * a**4 / 256
    # 8 m^3 + 8 p m^2 + (2 p^2 - 8 r) m - q^2 = 0: its root of largest modulus
    m = _roots3(np.stack([-q * q / 8, (2 * p * p - 8 * r) / 8, p], axis=1))
    m = m[np.arange(len(m)), np.argmax(np.abs(m), axis=1)]
    s = np.sqrt(2 * m)
    ok = s != 0
    ratio = np.where(ok, 2 * q / np.where(ok, s, 1), 0)
    plus = np.sqrt(-(2 * p + 2 * m) - ratio)
    minus = np.sqrt(-(2 * p + 2 * m) + ratio)
    y = np.stack([s + plus, s - plus, -s + minus, -s - minus], axis=1) / 2
    return y - a[:, None] / 4


_MONIC_ROOTS = {1: _roots1, 2: _roots2, 3: _roots3, 4: _roots4}


def _candidates(coef: np.ndarray, mag: np.ndarray, k: int) -> np.ndarray:
    """The verified candidate of smallest norm (S, k) (zero where none): corners, edges and, for
    k = 3, faces (see the module docstring), each family parametrised by t = delta_a, a the
    first fixed coordinate, so that one polynomial covers both of its signs."""
    S = coef.shape[0]
    polys, builders = [], []
    for size in range(k):  # free coordinates
        for free in itertools.combinations(range(k), size):
            fixed = [i for i in range(k) if i not in free]
            for signs in itertools.product((1.0, -1.0), repeat=len(fixed) - 1):
                w = np.zeros(k)
                w[fixed] = (1.0, *signs)
                P = np.einsum("sm,edm->sed", coef, _restriction(k, tuple(w)))
                if size == 0:
                    polys.append(np.real(P[:, 0]))
                    builders.append((w, None))
                elif size == 1:
                    p, q = P[:, 0], P[:, 1]
                    polys.append(np.imag(_polymul(p, np.conj(q))))
                    builders.append((w, (free[0], p, q)))
                else:
                    a, b, c, d = P[:, 0, :2], P[:, 1, :2], P[:, 2, :2], P[:, 3, :2]
                    alpha = np.imag(_polymul(b, np.conj(d)))
                    beta = np.imag(_polymul(a, np.conj(d)) + _polymul(b, np.conj(c)))
                    gamma = np.imag(_polymul(a, np.conj(c)))
                    polys.append(_polymul(beta, beta) - 4.0 * _polymul(alpha, gamma))
                    builders.append((w, (free, a, b, c, d, alpha, beta)))
    width = max(p.shape[1] for p in polys)
    stacked = np.zeros((S, len(polys), width))
    for n, p in enumerate(polys):
        stacked[:, n, : p.shape[1]] = p
    roots = _real_roots(stacked)  # (S, n_polys, 2 (width - 1))
    # the candidates' coordinates, one array (S, candidates) each
    coords = [[] for _ in range(k)]
    with np.errstate(all="ignore"):
        for n, (w, extra) in enumerate(builders):
            t = roots[:, n]
            t = t[:, np.any(np.isfinite(t), axis=0)]  # the columns holding some root
            pt = [w[i] * t for i in range(k)]
            if extra is not None and len(extra) == 3:
                j, p, q = extra
                pt[j] = np.real(-_polyval(p, t) / _polyval(q, t))
            elif extra is not None:
                (j, l), a, b, c, d, alpha, beta = extra
                x = -_polyval(beta, t) / (2.0 * _polyval(alpha, t))
                y = -(_polyval(a, t) + _polyval(b, t) * x) / (_polyval(c, t) + _polyval(d, t) * x)
                pt[j], pt[l] = x, np.real(y)
            for i in range(k):
                coords[i].append(pt[i])
    X = [np.concatenate(c, axis=1) for c in coords]
    if X[0].shape[1] == 0:
        return np.zeros((S, k))
    norm = np.abs(X[0])
    for x in X[1:]:
        norm = np.maximum(norm, np.abs(x))  # nan where a coordinate is
    X = [np.where(np.isfinite(norm), x, 0.0) for x in X]
    value = np.zeros(norm.shape, complex)
    terms = np.zeros(norm.shape)
    for mask in range(1 << k):
        mono = np.ones(norm.shape)
        for i in range(k):
            if mask >> i & 1:
                mono = mono * X[i]
        value += coef[:, mask, None] * mono
        terms += mag[:, mask, None] * np.abs(mono)
    ok = np.isfinite(norm) & (norm > 0) & (np.abs(value) <= _VERIFY * terms)
    norm = np.where(ok, norm, np.inf)
    best = np.argmin(norm, axis=1)
    rows = np.arange(S)
    out = np.stack([x[rows, best] for x in X], axis=1)
    return np.where(np.isfinite(norm[rows, best])[:, None], out, 0.0)


def _no_zero_in_cube(coef: np.ndarray, mag: np.ndarray, rho: np.ndarray, k: int) -> np.ndarray:
    """Whether f (coefficients (S, 2^k), their error scales ``mag``, see :func:`magnitudes`) is
    proved free of zeros on [-rho, rho]^k (S,), by bisection of the cube into boxes each proved
    by its vertices' values (module docstring). f is evaluated on the 3^k grid of each box that
    is split, whose points are the vertices of its 2^k halves."""
    S = coef.shape[0]
    n = 1 << k
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=k)))  # (2^k, k)
    # the grid points (flattened, v_0 fastest) at the vertices of each half, and of the box
    halves = np.array(
        [
            [sum(int(1 + (c[i] + v[i]) // 2) * 3**i for i in range(k)) for v in corners]
            for c in corners
        ]
    )
    whole = np.array([sum(int(1 + v[i]) * 3**i for i in range(k)) for v in corners])
    # the rounding allowance of any vertex value: every vertex lies in the cube, so
    # |prod_S delta_i| <= rho^|S| (one bound per matrix instead of one per vertex)
    order = np.array([bin(mask).count("1") for mask in range(n)])
    allowance = _ROUNDING * np.finfo(float).eps * np.sum(mag * rho[:, None] ** order, axis=1)
    proved = np.ones(S, dtype=bool)
    owner = np.arange(S)
    centre = np.zeros((S, k))
    half = 1.0
    grid = _grid_values(coef[owner], centre, half, rho[owner], k)
    split = ~_hull_excludes_zero(grid[:, whole], allowance)
    owner, centre, grid = owner[split], centre[split], grid[split]
    for _ in range(_DEPTH):
        if owner.size == 0:
            return proved
        z = grid[:, halves].reshape(-1, n)  # (P * 2^k halves, 2^k vertices)
        free = _hull_excludes_zero(z, np.repeat(allowance[owner], n)).reshape(-1, n)
        parent, child = np.nonzero(~free)
        half /= 2.0
        owner = owner[parent]
        centre = centre[parent] + half * corners[child]
        if owner.size == 0:
            return proved
        # a matrix whose boxes exceed the budget is given up (the D-G solver takes it), and
        # the busiest ones while the whole frontier exceeds its own
        over = over_budget(owner, S, n, _BOXES, _FRONTIER)
        if np.any(over):
            proved &= ~over
            keep = ~over[owner]
            owner, centre = owner[keep], centre[keep]
        grid = _grid_values(coef[owner], centre, half, rho[owner], k)
    proved[owner] = False
    return proved


def over_budget(owner: np.ndarray, S: int, children: int, boxes: int, frontier: int) -> np.ndarray:
    """The matrices to give up in a bisection proof.

    Parameters
    ----------
    owner : ndarray of int
        Each open box's matrix.
    S : int
        Number of matrices.
    children : int
        Boxes each open box splits into at the next level.
    boxes, frontier : int
        Limits on the next level's boxes of one matrix and of all of them.

    Returns
    -------
    ndarray of bool, shape (S,)
        The matrices over ``boxes``, and the busiest others while the rest exceed ``frontier``.
    """
    count = np.bincount(owner, minlength=S) * children
    over = count > boxes
    if np.sum(count[~over]) > frontier:
        busy = np.argsort(-np.where(over, 0, count), kind="stable")
        busiest = np.cumsum(count[busy]) > np.sum(count[~over]) - frontier
        over[busy[: int(np.argmax(busiest)) + 1]] = True
    return over


def _grid_values(
    coef: np.ndarray, centre: np.ndarray, half: float, rho: np.ndarray, k: int
) -> np.ndarray:
    """f on the 3^k grid centre + half {-1, 0, 1}^k (scaled by rho) of each box: (B, 3^k),
    flattened with the last coordinate fastest."""
    ends = (centre[:, :, None] + half * _STEPS) * rho[:, None, None]  # (B, k, 3)
    z = coef.reshape((-1,) + (2,) * k)  # (B, e_(k-1), ..., e_0)
    for i in range(k):
        # contract the last axis (mask bit e_i) with delta_i at its three values, the new
        # axis in front: (B, v_i, v_(i-1), ..., v_0, e_(k-1), ..., e_(i+1))
        e = ends[:, i].reshape((-1, 3) + (1,) * (k - 1))
        z = z[:, None, ..., 0] + z[:, None, ..., 1] * e
    # axes now (B, v_(k-1), ..., v_0): flattened with v_0 fastest
    return z.reshape(len(coef), 3**k)


def _hull_excludes_zero(z: np.ndarray, err: np.ndarray) -> np.ndarray:
    """Whether 0 is outside the convex hull of the discs z (B, n) +- err (B,): some direction
    e^(j theta) has Re(conj(e^(j theta)) z) > err for every point. Tried first along the
    points' sum (decisive for small boxes, whose values cluster), then along the bisector of
    the widest angular gap between the points (exact: 0 is outside the hull exactly when that
    gap exceeds pi)."""
    total = np.sum(z, axis=1)
    unit = np.conj(total) / np.maximum(np.abs(total), 1e-300)
    out = np.min(np.real(z * unit[:, None]), axis=1) > err
    rest = np.flatnonzero(~out)
    if rest.size:
        zr = z[rest]
        angle = np.sort(np.angle(zr), axis=1)
        gaps = np.diff(angle, axis=1, append=angle[:, :1] + 2 * np.pi)
        widest = np.argmax(gaps, axis=1)
        rows = np.arange(rest.size)
        theta = angle[rows, widest] + 0.5 * gaps[rows, widest] + np.pi
        along = np.real(zr * np.exp(-1j * theta)[:, None])
        out[rest] = np.min(along, axis=1) > err[rest]
    return out


def two_scalars_exact(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mu of matrices M (S, 2, 2) for two real scalar blocks, in rational arithmetic.

    The entries of M are binary fractions, so f(x, y) = det(I - M diag(x, y)) = 1 + a x + b y
    + c x y (a = -m11, b = -m22, c = det M) has exact rational coefficients, however M is
    scaled and however much det M cancels (a nilpotent M: det M at the rounding level of its
    entries, where any floating-point bound is noise). Where f is not real up to a constant
    phase, its real zeros are isolated: from Im f = 0, y = -a_i x / (b_i + c_i x), and Re f
    times (b_i + c_i x) is the quadratic q(x) = q2 x^2 + q1 x + q0, q2 = a_r c_i - c_r a_i,
    q1 = c_i + a_r b_i - b_r a_i, q0 = b_i (the one x with b_i + c_i x = 0 is taken on its
    own). mu = 1 / min max(|x|, |y|) over the zeros (0 where there are none), every step exact
    but the square root of q's discriminant, evaluated in decimal arithmetic at a precision
    doubled until two agree to 1e-30.

    Parameters
    ----------
    M : ndarray, shape (S, 2, 2)
        The matrices, at any scale (finite).

    Returns
    -------
    mu : ndarray, shape (S,)
        mu rounded to the nearest double (nan where not ``handled``).
    xy : ndarray, shape (S, 2)
        The real perturbation (x, y) of least norm max(|x|, |y|) = 1 / mu with det(I - M
        diag(x, y)) = 0, each entry rounded to the nearest double (zero where mu = 0).
    handled : ndarray of bool, shape (S,)
        False where f is real up to a phase (a curve of zeros, left to the other methods) or the
        precision limit was reached.

    Examples
    --------
    M = [[j, 1], [-1, 1]]: f = 1 - j x - y + (1 + j) x y, Im f = x (y - 1), and the one real
    zero is (0, 1), so mu = 1; and a nilpotent M whose determinant, 2^-51 j, is far below the
    rounding of its entries' products in floating point:

    >>> import numpy as np
    >>> from flexsat.robust.realmu import two_scalars_exact
    >>> mu, xy, ok = two_scalars_exact(np.array([[[1j, 1], [-1, 1]]]))
    >>> float(mu[0]), xy[0].tolist(), bool(ok[0])
    (1.0, [0.0, 1.0], True)
    >>> e = 2.0**-52
    >>> M = np.array([[[1 + 1j, 1], [-(1 + 1j) ** 2 * (1 + e), -1 - 1j]]])
    >>> mu, xy, ok = two_scalars_exact(M)
    >>> bool(ok[0]), bool(0 < mu[0] < 1e-7)
    (True, True)
    """
    M = np.asarray(M)
    if M.ndim != 3 or M.shape[1:] != (2, 2):
        raise ValueError(f"two_scalars_exact: M of shape {M.shape}, must be (S, 2, 2)")
    S = M.shape[0]
    mu = np.full(S, np.nan)
    xy = np.zeros((S, 2))
    handled = np.zeros(S, dtype=bool)
    for s in range(S):
        found = _two_scalars_one(M[s])
        if found is not None:
            mu[s], xy[s], handled[s] = found[0], found[1], True
    return mu, xy, handled


def _exact(z: complex) -> tuple[Fraction, Fraction]:
    return Fraction(float(z.real)), Fraction(float(z.imag))


def _two_scalars_one(M: np.ndarray) -> tuple[float, tuple[float, float]] | None:
    """:func:`two_scalars_exact` of one matrix: (mu, (x, y)), or None."""
    (p, q), (r, t) = [[_exact(complex(v)) for v in row] for row in M]
    ar, ai = -p[0], -p[1]
    br, bi = -t[0], -t[1]
    # c = m11 m22 - m12 m21
    cr = p[0] * t[0] - p[1] * t[1] - (q[0] * r[0] - q[1] * r[1])
    ci = p[0] * t[1] + p[1] * t[0] - (q[0] * r[1] + q[1] * r[0])
    if ai == 0 and bi == 0 and ci == 0:
        return None  # f real: a curve of zeros
    points: list[tuple[Fraction, Fraction]] = []  # rational zeros
    roots: list[tuple[Fraction, Fraction, Fraction, int]] = []  # irrational x: (q2, q1, disc, sign)
    special = -bi / ci if ci != 0 else None
    if ci == 0 and bi == 0:
        # Im f = a_i x: x = 0, then Re f = 1 + b_r y
        if br != 0:
            points.append((Fraction(0), -1 / br))
    else:
        q2 = ar * ci - cr * ai
        q1 = ci + ar * bi - br * ai
        q0 = bi
        if q2 == 0 and q1 == 0 and q0 == 0:
            return None  # Re f and Im f share a factor: a curve of zeros
        rational: list[Fraction] = []
        if q2 == 0:
            if q1 != 0:
                rational.append(-q0 / q1)
        else:
            disc = q1 * q1 - 4 * q2 * q0
            if disc == 0:
                rational.append(-q1 / (2 * q2))
            elif disc > 0:
                root = _rational_sqrt(disc)
                if root is not None:
                    rational += [(-q1 + root) / (2 * q2), (-q1 - root) / (2 * q2)]
                else:
                    roots += [(q2, q1, disc, 1), (q2, q1, disc, -1)]
        for x in rational:
            if x == special:
                continue
            points.append((x, -ai * x / (bi + ci * x)))
        if special is not None and ai * special == 0:
            # b_i + c_i x = 0 and Im f = 0 for every y: Re f = 1 + a_r x + (b_r + c_r x) y
            slope, value = br + cr * special, 1 + ar * special
            if slope != 0:
                points.append((special, -value / slope))
            elif value == 0:
                points.append((special, Fraction(0)))  # a line of zeros, y = 0 on it
    best: Fraction | None = None
    point = (0.0, 0.0)
    for x, y in points:
        norm = max(abs(x), abs(y))
        if norm > 0 and (best is None or norm < best):
            best, point = norm, (float(x), float(y))
    for q2, q1, disc, sign in roots:
        found = _irrational_zero(q2, q1, disc, sign, (ar, ai, br, bi, cr, ci))
        if found is None:
            return None
        norm, x, y = found
        if norm > 0 and (best is None or norm < best):
            best, point = norm, (x, y)
    if best is None:
        return 0.0, (0.0, 0.0)
    return float(1 / best), point


def _rational_sqrt(v: Fraction) -> Fraction | None:
    """The square root of v > 0 where it is rational, else None."""
    n, d = math.isqrt(v.numerator), math.isqrt(v.denominator)
    if n * n == v.numerator and d * d == v.denominator:
        return Fraction(n, d)
    return None


def _irrational_zero(
    q2: Fraction, q1: Fraction, disc: Fraction, sign: int, c: tuple[Fraction, ...]
) -> tuple[Fraction, float, float] | None:
    """The zero at x = (-q1 + sign sqrt(disc)) / (2 q2) (irrational): (its norm to about 1e-30
    relative, as a fraction, x, y), the precision doubled until two agree; None past the
    limit."""
    ar, ai, br, bi, cr, ci = c
    last = None
    digits = _DIGITS
    while digits <= _MOST_DIGITS:
        with decimal.localcontext() as ctx:
            ctx.prec = digits

            def dec(v: Fraction) -> decimal.Decimal:
                return decimal.Decimal(v.numerator) / decimal.Decimal(v.denominator)

            root = dec(disc).sqrt()
            # the root without cancellation: the larger one in modulus first, the other from
            # the product of the roots q0 / q2
            lead = -dec(q1) - (root if q1 >= 0 else -root)
            big = lead / (2 * dec(q2))
            # (lead != 0: q1 = 0 and disc = 0 is the rational double root)
            x = big if (sign > 0) == (q1 < 0) else (2 * dec(bi)) / lead
            # y from Im f (denominator b_i + c_i x) or Re f (b_r + c_r x), the larger one
            im_den = dec(bi) + dec(ci) * x
            re_den = dec(br) + dec(cr) * x
            if abs(im_den) >= abs(re_den):
                y = -dec(ai) * x / im_den
            else:
                y = -(1 + dec(ar) * x) / re_den
            norm = max(abs(x), abs(y))
            now = Fraction(norm)
        if last is not None and abs(now - last) <= _AGREE * abs(now):
            return now, float(x), float(y)
        last = now
        digits *= 2
    return None
