"""No destabilising real perturbation below a size, at any frequency of a range: a certificate
for two real parameters of any repetition.

For a stable loop in modal form M(s) = D + sum_k R_k / (s - lambda_k) (N x N, R_k = C_k B_k)
closed by Delta = diag(x I_r1, y I_r2) with real x and y,

    f(x, y; omega) = det(I - M(j omega) Delta) = sum_ij c_ij(omega) x^i y^j

(:func:`flexsat.robust.realpair.pair_coefficients`). The loop stays stable for every
|x|, |y| <= k when f has no zero in that square at any frequency. The D-G bound's certificates
over frequency intervals can be far above mu for such structures (a drive angle repeated 8
times beside a hub inertia: 0.84 where mu is below 0.1); this module proves the square free of
zeros over whole intervals instead.

On an interval [a, b] each c_ij is analytic inside the Bernstein ellipse of parameter rho
(foci a and b, semi-axes sum rho (b - a) / 2) when the ellipse avoids the poles of M, and is
bounded there by H_ij: Hadamard's bound on its minors, from bounds on the entries of M on the
ellipse (each pole's term by its distance to the ellipse's bounding box). Its Chebyshev
coefficients then satisfy |a_l| <= 2 H_ij rho^-l, and its interpolant in K Chebyshev points
is within E_ij = 4 H_ij rho^(1 - K) / (rho - 1) of it on [a, b] (the aliased terms;
Trefethen, *Approximation Theory and Approximation Practice*, Thm 8.1). On a piece
[tau0 - h, tau0 + h] of the interval's coordinate tau in [-1, 1] the interpolant is its value
and slope at tau0 to within (h^2 / 2) sum_l |a_l| l^2 (l^2 - 1) / 3 (the bound on |T_l''|). So
on each piece f is within a known bound of the segment of polynomials
p(tau0) + t p'(tau0), |t| <= h, in (x, y), and the square is proved free of zeros for every
polynomial within that bound of the segment
(:func:`flexsat.robust.realpair.no_zero_in_square`, the segment's ends as its vertices). Pieces
that fail are halved; intervals
whose pieces fail at the last depth are halved. Beyond Omega (above the poles), frequencies
are covered in u = 1 / omega on [0, 1 / Omega], where M(u) = D + sum_k R_k u / (j - lambda_k u)
is analytic too.

General code: nothing here knows where the loop comes from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.robust.realmu import _ROUNDING
from flexsat.robust.realpair import no_zero_in_square, pair_coefficients

__all__ = ["PairCertificate", "certify_pair_margin"]

# Chebyshev points per interval, and the ellipse parameters tried (the one giving the
# smallest error bound on the square is used)
_POINTS = 12
_RHOS = (1.5, 2.0, 4.0, 8.0, 16.0, 64.0)
# pieces of an interval's coordinate first, and the halvings of a piece before the interval
# itself is halved
_PIECES = 2
_PIECE_DEPTH = 6
# intervals halved at most this often, and processed at most this many in all
_INTERVAL_DEPTH = 40
_BUDGET = 3000
# the last finite frequency covered directly, in units of the largest pole's modulus
_FAR = 16.0


@dataclass(frozen=True)
class PairCertificate:
    """The outcome of :func:`certify_pair_margin`.

    Attributes
    ----------
    proved : bool
        Whether f has no zero in the square of half-side ``size`` at any frequency of the range.
    size : float
        The half-side of the square tried (normalised units of the parameters).
    intervals : int
        Frequency intervals processed (the halved ones counted again).
    pieces : int
        Pieces proved or tried.
    """

    proved: bool
    size: float
    intervals: int
    pieces: int


def certify_pair_margin(
    poles: np.ndarray,
    residues: np.ndarray,
    feedthrough: np.ndarray,
    sizes: tuple[int, int],
    size: float,
    omega_limits: tuple[float, float],
    omega: np.ndarray,
    budget: int = _BUDGET,
) -> PairCertificate:
    """Prove that no real perturbation diag(x I_r1, y I_r2) with |x|, |y| <= ``size`` makes
    I - M(j omega) Delta singular at any frequency of ``omega_limits``.

    Parameters
    ----------
    poles : ndarray, shape (n,)
        The poles lambda_k of M (all with negative real part), rad/s.
    residues : ndarray, shape (n, N, N)
        The residues R_k: M(s) = feedthrough + sum_k R_k / (s - lambda_k).
    feedthrough : ndarray, shape (N, N)
        M(inf).
    sizes : tuple of int
        (r1, r2), r1 + r2 = N: the first parameter on the first r1 rows and columns.
    size : float
        Half-side of the square of parameters to clear (> 0).
    omega_limits : (float, float)
        The frequency range, rad/s, 0 <= low < high <= inf.
    omega : ndarray
        Frequencies that start the intervals (rad/s; those in range are used).
    budget : int, optional
        The most intervals processed (halved ones counted again); beyond it the result is
        not proved.

    Returns
    -------
    PairCertificate

    Examples
    --------
    M(s) = diag(-1, -2) / (s + 1) with one parameter on each entry: det(I - M Delta) =
    (1 + x / (s + 1)) (1 + 2 y / (s + 1)) vanishes for real x, y only at s = 0 (x = -1 or
    y = -1/2): the square of half-side 0.45 is clear, that of 0.55 is not.

    >>> import numpy as np
    >>> from flexsat.robust.paircert import certify_pair_margin
    >>> R = np.diag([-1.0, -2.0])[None].astype(complex)
    >>> args = (np.array([-1.0 + 0j]), R, np.zeros((2, 2)), (1, 1))
    >>> certify_pair_margin(*args, 0.45, (0.0, np.inf), np.array([0.1, 1.0, 10.0])).proved
    True
    >>> certify_pair_margin(*args, 0.55, (0.0, np.inf), np.array([0.1, 1.0, 10.0]),
    ...                     budget=400).proved
    False
    """
    poles = np.asarray(poles, dtype=complex).ravel()
    residues = np.asarray(residues, dtype=complex)
    feedthrough = np.asarray(feedthrough, dtype=complex)
    low, high = (float(v) for v in omega_limits)
    if not (size > 0 and np.isfinite(size)):
        raise ValueError(f"size = {size!r}: must be positive and finite")
    if poles.size and np.max(poles.real) >= 0:
        raise ValueError("certify_pair_margin: every pole must have a negative real part")
    model = _Model(poles, residues, feedthrough, sizes)
    far = _FAR * (float(np.max(np.abs(poles))) if poles.size else 1.0)
    points = np.asarray(omega, dtype=float).ravel()
    points = points[np.isfinite(points) & (points > low) & (points < high)]
    top = min(high, max(far, float(points.max()) if points.size else low + 1.0))
    edges = np.unique(np.concatenate([[low, top], points[points < top]]))
    lo, hi = edges[:-1], edges[1:]
    kind = np.zeros(lo.size, dtype=int)
    if top < high:
        # [top, high] in u = 1 / omega: [1 / high, 1 / top]
        lo = np.append(lo, 0.0 if np.isinf(high) else 1.0 / high)
        hi = np.append(hi, 1.0 / top)
        kind = np.append(kind, 1)
    depth = np.zeros(lo.size, dtype=int)
    done = pieces = 0
    while lo.size:
        if done + lo.size > budget or np.any(depth > _INTERVAL_DEPTH):
            return PairCertificate(False, float(size), done, pieces)
        done += lo.size
        ok, used = _prove_intervals(model, lo, hi, kind, float(size))
        pieces += used
        lo, hi, kind, depth = lo[~ok], hi[~ok], kind[~ok], depth[~ok] + 1
        mid = 0.5 * (lo + hi)
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
        kind, depth = np.concatenate([kind, kind]), np.concatenate([depth, depth])
    return PairCertificate(True, float(size), done, pieces)


class _Model:
    """M in modal form, as a function of omega (kind 0) or u = 1 / omega (kind 1)."""

    def __init__(self, poles, residues, feedthrough, sizes) -> None:
        self.poles, self.residues, self.D = poles, residues, feedthrough
        self.sizes = tuple(int(s) for s in sizes)
        self.abs_residues = np.abs(residues)
        self.abs_D = np.abs(feedthrough)

    def at(self, v: np.ndarray, kind: np.ndarray) -> np.ndarray:
        """M at real points v (P,) of the given kinds, (P, N, N)."""
        with np.errstate(divide="ignore"):
            omega = np.where(kind == 0, v, 1.0 / v)
        out = np.broadcast_to(self.D, (v.size, *self.D.shape)).copy()
        finite = np.isfinite(omega)
        if self.poles.size and np.any(finite):
            w = 1.0 / (1j * omega[finite, None] - self.poles[None, :])
            out[finite] += np.einsum("pk,kij->pij", w, self.residues)
        return out

    def entry_bounds(
        self, c: np.ndarray, h: np.ndarray, kind: np.ndarray, rho: float
    ) -> np.ndarray:
        """Bounds (P, N, N) on |M(z)| entrywise for z in the Bernstein ellipse of parameter rho
        of each interval [c - h, c + h] (inf where the ellipse's box meets a pole)."""
        A, B = h * 0.5 * (rho + 1 / rho), h * 0.5 * (rho - 1 / rho)
        out = np.broadcast_to(self.abs_D, (c.size, *self.D.shape)).copy()
        if self.poles.size == 0:
            return out
        # the poles in the variable's plane: omega = -j lambda; u = j / lambda
        plane = np.where(kind[:, None] == 0, -1j * self.poles[None, :], 1j / self.poles[None, :])
        dx = np.maximum(np.abs(plane.real - c[:, None]) - A[:, None], 0.0)
        dy = np.maximum(np.abs(plane.imag) - B[:, None], 0.0)
        dist = np.hypot(dx, dy)
        with np.errstate(divide="ignore"):
            # omega: |1 / (j z - lambda)| = 1 / |z - p|; u: |z / (j - lambda z)| =
            # |z| / (|lambda| |z - p|), |z| at most the box's farthest corner
            weight = np.where(
                kind[:, None] == 0,
                1.0 / dist,
                np.hypot(np.abs(c) + A, B)[:, None] / (np.abs(self.poles)[None, :] * dist),
            )
        return out + np.einsum("pk,kij->pij", weight, self.abs_residues)


def _prove_intervals(
    model: _Model, lo: np.ndarray, hi: np.ndarray, kind: np.ndarray, size: float
) -> tuple[np.ndarray, int]:
    """Whether each interval is proved free of zeros on the square (see the module), and the
    pieces tried."""
    P, K = lo.size, _POINTS
    r1, r2 = model.sizes
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    x = np.cos(np.pi * (np.arange(K) + 0.5) / K)  # Chebyshev points of the first kind
    v = c[:, None] + h[:, None] * x[None, :]
    M = model.at(v.ravel(), np.repeat(kind, K)).reshape(P, K, *model.D.shape)
    # each interval scaled by its largest Frobenius norm (the square's side scales inversely)
    scale = np.max(np.linalg.norm(M, axis=(2, 3)), axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    coef, mag = pair_coefficients(
        (M / scale[:, None, None, None]).reshape(P * K, *model.D.shape), (r1, r2)
    )
    coef = coef.reshape(P, K, r1 + 1, r2 + 1)
    mag = np.max(mag.reshape(P, K, r1 + 1, r2 + 1), axis=1)
    T = np.cos(np.outer(np.arange(K), np.arccos(x)))  # T_l(x_m), (l, m)
    cheb = 2.0 / K * np.einsum("lm,pmab->plab", T, coef)
    cheb[:, 0] *= 0.5
    half = size * scale
    powers = half[:, None, None] ** np.add.outer(np.arange(r1 + 1), np.arange(r2 + 1))[None]
    # the interpolation error bound, at the ellipse giving the smallest weighted error
    error = np.full((P, r1 + 1, r2 + 1), np.inf)
    best = np.full(P, np.inf)
    for rho in _RHOS:
        bound = model.entry_bounds(c, h, kind, rho) / scale[:, None, None]
        usable = np.all(np.isfinite(bound), axis=(1, 2))
        if not np.any(usable):
            continue
        _, hadamard = pair_coefficients(bound[usable].astype(complex), (r1, r2))
        E = 4.0 * hadamard * rho ** (1 - K) / (rho - 1)
        E[:, 0, 0] = 0.0  # c_00 = 1 exactly
        weighted = np.sum(E * powers[usable], axis=(1, 2))
        rows = np.flatnonzero(usable)
        take = weighted < best[rows]
        best[rows[take]] = weighted[take]
        error[rows[take]] = E[take]
    # the nodes' rounding carried through the sums of the Chebyshev coefficients
    eps = np.finfo(float).eps
    error = error + 2 * K * _ROUNDING * eps * (r1 + r2) * mag
    # |T_l''| <= l^2 (l^2 - 1) / 3 on [-1, 1]: the curvature bound of each coefficient
    l = np.arange(K, dtype=float)
    curvature = np.einsum("l,plab->pab", l**2 * (l**2 - 1) / 3, np.abs(cheb))
    # f(0, 0) = 1: an error bound above 1 on the square leaves nothing to prove (the interval
    # is halved instead)
    ok = best < 1.0
    # pieces of [-1, 1]: (interval, centre, half-width), halved where not proved, but only
    # where the part of the bound that a narrower piece shrinks is the larger one
    owner = np.repeat(np.flatnonzero(ok), _PIECES)
    centre = np.tile(-1 + (2 * np.arange(_PIECES) + 1) / _PIECES, int(np.sum(ok)))
    width = np.full(owner.size, 1.0 / _PIECES)
    tried = 0
    for level in range(_PIECE_DEPTH + 1):
        if owner.size == 0:
            break
        tried += owner.size
        # on the piece: p(tau0) + p'(tau0) (tau - tau0) within (width^2 / 2) max |p''|, the
        # affine part a family with the two ends as vertices
        theta = np.arccos(centre)
        T0 = np.cos(np.outer(theta, l))
        T1 = l * np.sin(np.outer(theta, l)) / np.sin(theta)[:, None]
        value = np.einsum("ql,qlab->qab", T0, cheb[owner])
        step = width[:, None, None] * np.einsum("ql,qlab->qab", T1, cheb[owner])
        family = np.stack([value - step, value + step], axis=1)
        extra = error[owner] + 0.5 * width[:, None, None] ** 2 * curvature[owner]
        free = no_zero_in_square(
            family, np.repeat(mag[owner][:, None], 2, axis=1), half[owner], extra
        )
        fixed = np.sum(error[owner] * powers[owner], axis=(1, 2))
        moving = np.sum((np.abs(step) + extra - error[owner]) * powers[owner], axis=(1, 2))
        owner, centre, width = owner[~free], centre[~free], width[~free]
        if level == _PIECE_DEPTH:
            break
        worth = (moving > fixed)[~free]
        ok[np.unique(owner[~worth])] = False
        keep = ok[owner]
        owner, centre, width = owner[keep], centre[keep], width[keep]
        width = width / 2
        centre = np.stack([centre - width, centre + width], axis=1).ravel()
        owner, width = np.repeat(owner, 2), np.repeat(width, 2)
    ok[np.unique(owner)] = False
    return ok, tried
