"""Bounds on the structured singular value mu, vectorised over a stack of matrices.

For M (n_out x n_in) and a block structure (:mod:`flexsat.robust.blocks`),

    mu(M) = 1 / min { sigma_max(Delta) : Delta in the structure, det(I - M Delta) = 0 }.

Upper bound (Fan, Tits and Doyle 1991): mu(M) <= beta when Hermitian scalings D > 0 and G that
commute with the structure (G nonzero on real blocks only, :mod:`flexsat.robust.scalings`)
satisfy the linear matrix inequality

    M^H D M + j (G M - M^H G) - beta^2 D <= 0.

The optimal beta^2 is the minimum over (D, G) of the largest generalised eigenvalue of the pencil
(M^H D M + j (G M - M^H G), D), a quasi-convex problem. Every matrix is first scaled to unit
Frobenius norm (by an exact power of two times the norm, scaled back at the end), then:

1. Newton's method on the bound itself, in balanced coordinates (:mod:`flexsat.robust.newton`),
   from Osborne balancing on every eighth matrix of the stack, interpolated along it for the
   rest; at a kink (the top two eigenvalues meet) sequential quadratic programming keeps them
   together. Both converge quadratically, on every structure (real, complex, repeated scalars
   with full Hermitian or diagonal scalings, full blocks). An entry is finished when its
   optimality conditions hold (then the bound is the optimal D-G bound), or when the
   perturbation read off the optimum's eigenvector meets it (then the bound is mu). With
   diagonal scalings, the kink rows that a first SQP round leaves unsettled get the cheap
   lower bound (power iteration, then the ascent over real parameters) before the dearer
   rounds, and stop where the bound is within tol / 2 of it; on the final diagonal layout
   those rounds are Dinkelbach's method (:mod:`flexsat.robust.gevp`), settled where the dual
   test with the best multiplier on the top pair (:func:`flexsat.robust.kinks.pair_proved`)
   proves its point, the smoothing continuation only for what it leaves. With full Hermitian
   scalings
   (small structures: K^2 N^2 <= 1e5), the rows Newton's method leaves go first to Dinkelbach's
   method over a primal-dual interior-point method (:mod:`flexsat.robust.gevp`), which does
   not stall at kinks or clusters; those it brings within 1e-5 of their lower bound are done,
   the others go on to the smoothing continuation from Newton's point as before (its point
   stays a candidate).
2. The method of centres (:mod:`flexsat.robust.centres`) for the entries left without either,
   started from Newton's best point and, where that leaves a gap to the lower bound, from the
   Osborne balancing. The lower bounds of those entries are computed first, so that the
   centres stop where they meet them and drop a point whose bound falls below them. Where a
   gap beyond tol is still left (and Dinkelbach's Newton systems are small), Dinkelbach's
   levels posed in the fixed coordinates of the Osborne balancing of the split structure
   (every repeated scalar as independent scalars), from the best point so far,
   then the recentred levels: every stage before works in coordinates recentred at its own
   point, where a face of the scalings' cone (a block of D many decades below the others,
   with the bound tending to a limit above the optimum) looks stationary. With full Hermitian
   scalings (small structures, as for Dinkelbach's method), where neither the full solve nor
   its diagonal layout is proved optimal and a gap is still left, the whole diagonal solve
   joins the candidates too: the full scalings contain the diagonal ones, so the full bound
   does not end above it.
3. The bound returned is the smallest of the candidates (sigma_max(M) with D = I, Osborne
   balancing, Newton's method, Dinkelbach's method, the method of centres), each re-checked
   against its own D and G from scratch: the largest eigenvalue of the balanced pencil plus a
   bound on its rounding error. sigma_max(M) is always among them, so the bound is finite for
   every finite M.

Lower bound: the perturbation read off the bound's top eigenvector (or the best combination of
the top pair), and the power iteration of :mod:`flexsat.robust.lower`, started there; with real
blocks, the ascent over the real parameters (from every vertex of their box) where the gap is
still beyond tol. The bound returned is the exact value of a perturbation: Delta with
det(I - M Delta) = 0, lower = 1 / sigma_max(Delta), never above the upper bound.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from flexsat.robust.blocks import Block, BlockStructure, block_structure
from flexsat.robust.centres import minimise_by_centres
from flexsat.robust.dgdual import dual_lower_bound
from flexsat.robust.gevp import final_level, minimise_by_dinkelbach
from flexsat.robust.kinks import cluster_multiplier, minimise_cluster, pair_proved, proved
from flexsat.robust.lower import ascend, lower_bound
from flexsat.robust.newton import (
    _EXTENSIONS,
    Eigen,
    Frame,
    balanced,
    evaluate,
    frame_from,
    minimise_bound,
    pair_combination,
    top_pair,
)
from flexsat.robust.realmu import real_scalar_mu, two_scalars_exact
from flexsat.robust.realpair import MAX_SIZE as _PAIR_MAX_SIZE
from flexsat.robust.realpair import NEGLIGIBLE as _PAIR_NEGLIGIBLE
from flexsat.robust.realpair import real_pair_mu
from flexsat.robust.scalings import Scalings, hermitian, vector_norm

__all__ = ["MuBounds", "mu", "power_lower_bound"]

_TINY = 1e-300
# Newton's method on the bound: step limit
_NEWTON_MAX_STEPS = 24
# Newton's method stops at a decrement of _DECREMENT tol (relative, see _decrement)
_DECREMENT = 1e-2
# where the diagonal layout is the final one, Newton's main pass stops a row that creeps (its
# decrement fell by less than 10x over 4 iterations, newton.minimise_bound(creep=)) from this
# iteration on, not converged: the cluster stage then finishes it (the mixed class stack's
# rows along a curved valley as a real block's D -> 0, which ran all _NEWTON_MAX_STEPS; from
# 8 or 12 on, more rows near kinks went to the cluster stage than its rounds' fixed costs pay)
_NEWTON_CREEP = 14
# every _COARSE-th matrix of a stack is solved first to start the rest
_COARSE = 8
_COARSE_STEPS = 12
# the coarse solve's step extensions (newton.minimise_bound): none, its points being only the
# rest's starts (the trials cost more than the iterations they save there)
_COARSE_EXTENSIONS = 0
# relative separation of the top two eigenvalues below which the optimum is taken for a kink
_KINK = 1e-2
# Newton's kink test where the diagonal layout is the final one (no full Hermitian solve after
# it): closer, so fewer rows stop at a near kink and need the cluster stage and a second solve
_KINK_FINAL = 5e-3
# sequential quadratic programming at kinks: rounds, steps and the step / spread at which it
# has converged; the relative separation below which Newton's method without the kink test stops
_KINK_ROUNDS = 2
_KINK_STEPS = 16
_KINK_TOL = 1e-8
_SPLIT = 1e-6
# the first smoothing of the bound at a kink, relative to the bound, and its reduction per stage
_SMOOTHING = 0.1
_SMOOTHING_STAGE = 0.1
# Newton steps per call in a stage of the smoothing, and the calls more a stage that has not
# converged gets
_SMOOTHING_STEPS = 8
_SMOOTHING_RETRIES = 2
# the first smoothing where the point is near a kink already, and the top eigenvectors that
# carry the smoothed optimum's dual
_SMOOTHING_KINK = 1e-3
_SOFTMAX_RANK = 4
# a candidate's bound is certified at its claimed value times (1 + margin) plus margin times
# _FLOOR (the matrices have unit Frobenius norm), the first margin that passes
_MARGINS = (0.0, 1e-13, 1e-11, 1e-9, 1e-7, 1e-5, 1e-3, 1e-1)
_FLOOR = 1e-10
# one repeated scalar block: an eigenvalue's rounding allowance tau = _EIG_ROUNDING r eps kappa
# (||M||_F = 1), and the imaginary parts up to _EIG_DOUBT tau that leave the upper bound to the
# D-G solver
_EIG_ROUNDING = 8.0
_EIG_DOUBT = 1e2
# mu(stop_below=): a matrix stops where a solver's bound is this far (relative) inside the
# threshold, room for the rounding allowance that the certificate's re-check adds
_STOP_ROOM = 1e-6
# and its lower bound gets the real-parameter ascent (the cheap part of the lower bound's work)
# only where it is further than this below the upper bound (relative)
_STOPPED_GAP = 0.05
# two or three real scalars: the upper bound proved is the lower bound / (1 - _REAL_MARGIN),
# or / (1 - _REAL_LOOSE tol) where that fails (a candidate found to ~1e-8 only: a double root)
_REAL_MARGIN = 1e-9
_REAL_LOOSE = 0.1
# full Hermitian scalings: the rows that Dinkelbach's method (robust.gevp) brings within this
# (relative, on mu) of their lower bound skip the smoothing and the method of centres (so that
# no bound ends looser than those stages would make it by more than this)
_DINKELBACH_GAP = 1e-5
# K^2 N^2 (K the D and G parameters of an N x N layout) up to which Dinkelbach's dense Newton
# systems are used: with full Hermitian scalings _DINKELBACH_SIZE (the eosat study's
# robust-performance structure, K = 56, N = 21, and a drive angle's 8 x 8 repeated block, K =
# 136, are left to the other stages); with diagonal ones (AB13MD's problem, and the full solve's
# guarantee not to end above it) _DINKELBACH_DIAGONAL_SIZE: without Dinkelbach's method the
# diagonal solve stalled up to 4.1 % above AB13MD's bound on that eosat structure (K = 20: 1.76e5)
# and up to 28 % on the drive-angle study's robust-performance structure ([[-2, 0], [-8, 0],
# [3, 13]], K = 21, N = 23: 2.3e5), the smoothing and the method of centres stopped short
_DINKELBACH_SIZE = 100_000
_DINKELBACH_DIAGONAL_SIZE = 2_000_000
# the cluster stage on the final diagonal layout: the rows its first SQP round leaves get
# Dinkelbach's method, _CLUSTER_LEVELS levels a round for at most _CLUSTER_ROUNDS rounds, each
# followed by the dual test with the best multiplier on the top pair
_CLUSTER_LEVELS = 2
_CLUSTER_ROUNDS = 2
# the level after Dinkelbach's method (robust.gevp.final_level): this far (relative, on mu)
# below the bound reached, D >= _FINAL_FLOOR in the coordinates of the current D (no trust
# region), its SDP solved to a duality gap of _FINAL_GAP |t| (a more accurate solve gives dual
# points further from the G conditions: the Newton systems' rounding near the optimum)
_FINAL_LEVEL = 3e-6
_FINAL_FLOOR = 1e-4
_FINAL_GAP = 0.05
# Dinkelbach's levels in fixed coordinates on the rows the method of centres leaves with a gap
# (_escape; then the recentred levels)
_ESCAPE_LEVELS = 3


@dataclass(frozen=True)
class MuBounds:
    """Bounds on mu for a stack of matrices.

    Attributes
    ----------
    upper : ndarray, shape (...)
        Upper bound, certified by ``D`` and ``G`` (where ``exact`` is False).
    lower : ndarray, shape (...)
        Lower bound, attained by ``perturbation``; ``lower <= upper``.
    D, G : ndarray, shape (..., N, N)
        The scalings of the upper bound: ``M^H D M + 1j (G M - M^H G) - upper**2 D <= 0`` with
        D Hermitian positive definite, normalised to trace N (smaller only where G would
        otherwise overflow: for entries near 1e300). N is the side of the square
        layout (the size of M when every full block is square; otherwise M is padded with zero
        rows and columns, see :meth:`BlockStructure.pad`).
    perturbation : ndarray, shape (..., n_in, n_out)
        Delta in the structure with det(I - M Delta) = 0 and sigma_max(Delta) = 1 / lower (zero
        where ``lower`` is zero).
    structure : BlockStructure
        The validated block structure.
    exact : ndarray of bool, shape (...)
        Where mu was computed exactly instead of bounded by D-G scalings (see :func:`mu`):
        read off the eigenvalues of M (a structure of one repeated scalar block; ``upper`` is
        then mu to the rounding allowance of the eigenvalues), or, for two or three real
        scalars, proved by excluding the zeros of det(I - M Delta) from the cube of radius
        (1 - m) / lower (:mod:`flexsat.robust.realmu`; ``upper = lower / (1 - m)``, m = 1e-9,
        or tol / 10 where the tighter proof fails: a gap within tol already); for two
        real parameters with repetition, the same with polynomials (:mod:`realpair`), or,
        where no zero is found near, ``upper`` = 1 / rho for the largest square of side 2 rho
        proved free of zeros where that is below the D-G bound (``lower`` is then the D-G
        solver's, and may be far below), or at most ||M||_F / 256 without a D-G solve.
        Or mu = 0 from M's zero pattern (M Delta nilpotent for every Delta, see Notes).
        Such a proof is not ``D`` and ``G``'s (D = I, G = 0 there, which prove only
        sigma_max(M)). False elsewhere.
    stopped : ndarray of bool, shape (...)
        Where the solve stopped at ``stop_below`` (see :func:`mu`): ``upper`` is certified by
        ``D`` and ``G`` and is at most ``stop_below`` there, but it may lie more than ``tol``
        above the optimal D-G bound, and ``lower`` (still attained by ``perturbation``) is only
        roughly refined. False elsewhere (and everywhere without ``stop_below``).
    """

    upper: np.ndarray
    lower: np.ndarray
    D: np.ndarray
    G: np.ndarray
    perturbation: np.ndarray
    structure: BlockStructure
    exact: np.ndarray
    stopped: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.stopped is None:
            object.__setattr__(self, "stopped", np.zeros(np.shape(self.upper), dtype=bool))

    @property
    def gap(self) -> np.ndarray:
        """Relative gap (upper - lower) / upper, shape (...); zero where upper is zero."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.upper > 0, (self.upper - self.lower) / self.upper, 0.0)


def mu(
    matrices: np.ndarray | Sequence,
    blocks: Sequence[Sequence[int]] | np.ndarray,
    *,
    tol: float = 1e-4,
    max_iterations: int = 100,
    scalings: str = "full",
    eigenvalues: bool = True,
    stop_below: float | np.ndarray | None = None,
) -> MuBounds:
    """Upper and lower bounds on the structured singular value.

    Parameters
    ----------
    matrices : array_like, shape (n_out, n_in) or (..., n_out, n_in)
        One matrix or a stack (for example a frequency response, frequency first). Pass
        the whole stack in one call: the stages work on every matrix at once, and a call has
        a fixed cost of a few milliseconds (5-14 ms for one 5 x 5 matrix, 3-5x slycot's
        AB13MD; a 1,000-frequency stack 8-17x faster than a loop of AB13MD calls, BENCHMARKS.md).
    blocks : array_like of int, shape (m, 2)
        Block structure in ``mussv``'s convention: ``[-r, 0]`` repeated real scalar,
        ``[r, 0]`` repeated complex scalar, ``[r, c]`` full complex r x c block.
    tol : float, optional
        Relative accuracy, 0 < tol < 1: of the optimal D-G upper bound, and the gap
        (upper - lower) / upper to which the lower bound is refined where the upper bound is
        mu (no stage refines a matrix further once its gap is within tol; a smaller tol
        refines both bounds).
    max_iterations : int, optional
        Limit (>= 1) on the iterations of each upper-bound solver (Newton's method uses at most
        24 of them, the method of centres all).
    scalings : {"full", "diagonal"}, optional
        D and G of a repeated scalar block: full Hermitian (the tightest bound, r^2
        parameters each) or diagonal (r parameters: a valid, possibly larger bound that is
        faster for large repetitions).
    eigenvalues : bool, optional
        For a structure of one repeated scalar block, read mu off the eigenvalues of M, and
        for two or three real scalars, or two real parameters of any repetition, compute it
        exactly, and take mu = 0 where M's zero
        pattern makes M Delta nilpotent (default; see Notes). False: the D-G
        bound for every structure, for callers that need D-G certificates
        (:func:`flexsat.robust.robust_stability_margin` covers frequency intervals with them).
    stop_below : float or array_like, optional
        A threshold on the upper bound, one for all matrices or one per matrix (broadcast to
        the stack's shape). A matrix whose certified upper bound reaches ``stop_below`` or less
        at the end of any stage from Newton's method on (the first, cheap one) is refined no
        further: no more D-G iterations towards ``tol``, and for its lower bound only the
        real-parameter ascent, where it is more than 5 % below the upper bound. It is marked
        in ``MuBounds.stopped``; its upper bound stays certified by its D and G and is at
        most ``stop_below`` (a solver's claim whose re-check lands above it is solved again
        without the threshold). A matrix whose bound stays above the threshold is solved
        exactly as without it. Meant for frequency sweeps after the peak of mu, where a
        certified ceiling is enough far below it (:func:`flexsat.robust.mu_response`'s
        ``stop_fraction``). Default: none.

    Returns
    -------
    MuBounds

    Raises
    ------
    BlockStructureError
        When the structure is malformed or does not fit the matrices.
    ValueError
        When the matrices contain NaN or infinity or are not a (stack of) 2-D numeric arrays,
        or ``tol``, ``max_iterations`` or ``scalings`` are out of range, or ``stop_below`` is
        NaN or does not broadcast to the stack.

    Notes
    -----
    One repeated scalar block delta I_r (M r x r): det(I - delta M) = 0 exactly when 1 / delta
    is an eigenvalue of M, so mu is the largest modulus of a *real* eigenvalue of M for a real
    delta (0 when M has none) and the spectral radius for a complex one. The D-G bound can be
    far above the real case's mu (r >= 2); this one is exact. Each eigenvalue lambda is
    computed with an error below tau = 8 N eps kappa ||M||_F (first order; kappa its condition
    number, from the left and right eigenvectors), so:

    - an eigenvalue with |Im lambda| <= tau is taken for real; the lower bound is |Re lambda|
      and its perturbation delta = 1 / Re lambda times I, which makes I - delta M singular to
      within the same rounding (it is exactly singular for a matrix within eps kappa ||M|| of
      M); the upper bound is the largest |lambda| + tau over them, valid for M itself;
    - a pair with tau < |Im lambda| <= 100 tau is in doubt (a real eigenvalue pair that
      rounding split, or a complex pair that a smaller perturbation of M makes real: mu is only
      upper semicontinuous): there the upper bound comes from the D-G solver, which bounds mu
      of M whatever the pair is, and the lower bound is the better of the solver's and the
      exact one of the eigenvalues taken for real; so are the matrices where tau exceeds
      ``tol`` / 10 times the bound (a defective or ill-conditioned eigenvalue);
    - the other eigenvalues are complex and do not count.

    A repeated complex scalar works the same way with every eigenvalue counted (no doubt).

    Two or three real scalars (``[[-1, 0]] * k``, k = 2, 3): det(I - M diag(delta)) is
    multilinear in delta, and :func:`flexsat.robust.realmu.real_scalar_mu` finds the smallest
    real zero among the candidates of the optimality conditions (polynomials of degree <= 4
    in ||delta||_inf), the lower bound, and proves the upper bound lower / (1 - 1e-9) (or
    lower / (1 - tol / 10) where that fails, and then the D-G bound is computed too and the
    smaller one kept) by
    covering the cube of that radius with boxes on which the multilinear function cannot
    vanish (mu = 0 is proved the same way on the charts of R^k). Where the proof fails (a
    degenerate zero set, such as a nilpotent M's, or too many boxes) the D-G solver takes the
    matrix, keeping the better lower bound. The lower bound's perturbation makes I - M Delta
    singular to rounding, or to about 1e-8 relative where the candidate is a double root (a
    zero set with a surface in it, as for a diagonal M).

    Two real scalars, one or both repeated (``[[-r1, 0], [-r2, 0]]``, r1 + r2 <= 12):
    det(I - M diag(x I_r1, y I_r2)) is a polynomial of degrees r1, r2, and
    :func:`flexsat.robust.realpair.real_pair_mu` finds its smallest real zero among the roots
    of resultants (of the polynomial and its conjugate, and of the polynomial and its partial
    derivatives for a real M) and the corners, and proves the upper bound the same way, with
    Bernstein coefficients on the boxes in place of the vertices. There the D-G bound can be
    far above mu: on a solar-array drive angle repeated 8 times beside a hub inertia repeated
    twice, 0.99 where mu <= 7e-5 ||M||_F is proved. The D-G bound is computed too, and the
    smaller one kept, wherever mu is not proved: where a zero was found but the square below
    it is proved free only by halves (a 2x gap), and where none was found and the largest
    square proved free is narrower than 256 / ||M||_F; only where mu <= ||M||_F / 256 is
    proved and no zero found is the D-G solve (seconds for a large repeated scalar) skipped.

    Whatever the structure, a matrix whose zero pattern makes M Delta nilpotent for every
    Delta of the structure (the directed graph of the entries of M Delta that can be nonzero
    has no cycle: M strictly triangular with scalar blocks, block-triangular with full ones,
    after any permutation that keeps the blocks) has det(I - M Delta) = 1, so mu = 0 exactly;
    the D-G bound reaches 0 there only in the limit of D spanning infinitely many decades.
    Exact zeros decide it (a pattern made by rounding is left to the solvers).

    ``exact`` marks the matrices solved so; their D and G are the identity and zero.
    ``eigenvalues=False`` skips the four exact paths.

    Examples
    --------
    Structures whose mu is known in closed form. One full complex 2 x 2 block: mu is the
    largest singular value, here sqrt(15 + sqrt(221)) = 5.4650:

    >>> import numpy as np
    >>> from flexsat.robust import mu
    >>> M = np.array([[1.0, 2.0], [3.0, 4.0]])
    >>> bounds = mu(M, [[2, 2]])
    >>> f"{float(bounds.upper):.4f} {float(bounds.lower):.4f}"
    '5.4650 5.4650'

    Two complex scalars on a diagonal matrix: mu = max |M_ii| = |-2 + 1j| = sqrt(5) = 2.2361:

    >>> f"{float(mu(np.diag([0.5, -2.0 + 1.0j]), [[1, 0], [1, 0]]).upper):.4f}"
    '2.2361'

    Rank one, M = a b^T with a = (1, 1), b = (1, 1j): det(I - M Delta) = 1 - sum_i delta_i a_i
    b_i = 1 - delta_1 - 1j delta_2. Complex scalars align the phases: mu = sum |a_i b_i| = 2
    (= sigma_max(M) here). Real scalars cannot rotate the 1j term, so only delta_1 = 1 closes
    the loop: mu = 1, and the perturbation found is diag(1, 0):

    >>> M = np.outer([1.0, 1.0], [1.0, 1.0j])
    >>> complex_bounds = mu(M, [[1, 0], [1, 0]])
    >>> f"{float(complex_bounds.upper):.4f} {float(complex_bounds.lower):.4f}"
    '2.0000 2.0000'
    >>> real_bounds = mu(M, [[-1, 0], [-1, 0]])
    >>> f"{float(real_bounds.upper):.4f} {float(real_bounds.lower):.4f}"
    '1.0000 1.0000'
    >>> np.round(real_bounds.perturbation.real, 6) + 0.0
    array([[1., 0.],
           [0., 0.]])

    A stack (for example a frequency response, frequency first) gives one bound per matrix:

    >>> stack = np.stack([np.diag([1.0, 3.0]), np.diag([-4.0, 2.0])])
    >>> np.round(mu(stack, [[1, 0], [1, 0]]).upper, 4)
    array([3., 4.])
    """
    M = np.asarray(matrices)
    if M.ndim < 2:
        raise ValueError(f"matrices must be (..., n_out, n_in), got shape {M.shape}")
    if not np.issubdtype(M.dtype, np.number) or np.issubdtype(M.dtype, np.timedelta64):
        raise ValueError(f"matrices must be numeric, got dtype {M.dtype}")
    structure = block_structure(blocks, M.shape[-2:])
    _check_options(tol, max_iterations, scalings)
    if not np.all(np.isfinite(M)):
        bad = np.argwhere(~np.isfinite(M))[0]
        raise ValueError(f"matrices contain NaN or infinity (first at index {tuple(bad)})")
    batch = M.shape[:-2]
    threshold = _stop_threshold(stop_below, batch)
    Mp = structure.pad(M.astype(complex)).reshape(-1, structure.size, structure.size)
    scale = _scale(Mp)
    live = scale > 0
    Ms = np.zeros_like(Mp)
    Ms[live] = Mp[live] / scale[live, None, None]

    N = structure.size
    S = Mp.shape[0]
    upper, lower = np.zeros(S), np.zeros(S)
    delta = np.zeros_like(Mp)
    D = np.broadcast_to(np.eye(N, dtype=complex), (S, N, N)).copy()
    G = np.zeros_like(Mp)
    exact = np.zeros(S, dtype=bool)
    stopped = np.zeros(S, dtype=bool)
    # M Delta nilpotent for every Delta (a zero pattern with no cycle): mu = 0, proved
    nilpotent = np.zeros(S, dtype=bool)
    if eigenvalues:
        nilpotent = live & _structurally_nilpotent(Ms, structure)
    exact[nilpotent] = True
    live = live & ~nilpotent
    if eigenvalues and len(structure.blocks) == 1 and structure.blocks[0].repeated:
        # one repeated scalar: mu from the eigenvalues of M, the D-G solver only where they
        # leave a doubt (its lower bound is kept where it is the better one)
        rows = np.flatnonzero(live)
        found = _single_scalar(Ms[rows], structure.blocks[0].kind == "real", float(tol))
        upper[rows], lower[rows], delta[rows], exact[rows] = found
        rows = rows[~exact[rows]]
        loose, loose_upper = np.zeros(0, dtype=int), np.zeros(0)
    elif eigenvalues and (_few_real_scalars(structure) or _two_real_parameters(structure)):
        # two or three real scalars, or two real parameters one or both repeated: mu itself
        # (candidates of the optimality conditions, or real zeros of resultants; the upper
        # bound proved by excluding zeros from a box), the D-G solver where not proved
        rows = np.flatnonzero(live)
        sizes = tuple(b.size for b in structure.blocks)
        with np.errstate(all="ignore"):
            margins = (_REAL_MARGIN, _REAL_LOOSE * float(tol))
            if _few_real_scalars(structure):
                up, low, found, settled, _ = real_scalar_mu(Ms[rows], margins)
                if N == 2:
                    # two real scalars: what the floating-point proof leaves (a nilpotent
                    # M, det M at the rounding level of its entries), in rational arithmetic
                    # on M's own entries (exact, unlike M / scale)
                    _two_scalars_rational(Mp[rows], scale[rows], up, low, found, settled)
            else:
                up, low, found, settled, _ = real_pair_mu(Ms[rows], sizes, margins)
        upper[rows], lower[rows], exact[rows] = up, low, settled
        # each block's parameter on its slots of the diagonal
        delta[rows[:, None], np.arange(N), np.arange(N)] = np.repeat(found, sizes, axis=1)
        # the D-G solver too where mu is only bounded (two parameters: a square proved free of
        # zeros; ``up`` is inf elsewhere), the smaller upper bound kept; not where mu is proved
        # at the looser margin (a double-root candidate: the gap is _REAL_LOOSE tol, and a D-G
        # bound, never below mu, could lower it by no more), nor where no zero was found and
        # none lies within 256 ||M||_F (the largest square proved free, up to realpair.FAR
        # times ||M||_F): mu <= ||M||_F / 256 is proved, and the D-G solve (seconds for a large
        # repeated scalar) would only refine a negligible bound. Where a zero was found the
        # solve runs: the square below it may be proved only by halves (a 2x gap)
        wide = ~settled & (low == 0) & (up <= 1.0 / _PAIR_NEGLIGIBLE)
        exact[rows[wide]] = True
        settled |= wide
        loose = rows[~settled & np.isfinite(up)]
        loose_upper = upper[loose]
        rows = rows[~settled]
    else:
        rows = np.flatnonzero(live)
        loose, loose_upper = np.zeros(0, dtype=int), np.zeros(0)
    if rows.size:
        basis = Scalings(structure, hermitian=scalings == "full")
        # rejected trial points may overflow on the way: every result is checked finite. The
        # work is many small dense problems (N of a few tens): BLAS threads on them only
        # contend (a stack of 200 Hermitian 54 x 54 eigenproblems: 2.4 s with OpenBLAS's
        # threads on a loaded 2-core machine, 0.09 s with one)
        with np.errstate(all="ignore"), _blas().limit(limits=1, user_api="blas"):
            # the threshold in the unit-norm coordinates (inf where the scale underflows)
            limit = None if threshold is None else threshold[rows] / scale[rows]
            parts, stopped[rows] = _bounds_until(
                Ms[rows], basis, float(tol), int(max_iterations), limit
            )
        # an exact lower bound of the eigenvalue stage (a real eigenvalue beside a doubtful
        # pair) stays where the solver's is below it
        kept = rows[lower[rows] > parts[1]]
        kept_lower, kept_delta = lower[kept], delta[kept]
        for full, part in zip((upper, lower, delta, D, G), parts, strict=True):
            full[rows] = part
        lower[kept], delta[kept] = kept_lower, kept_delta
        ours = loose[loose_upper <= upper[loose]]
        upper[ours], D[ours], G[ours] = loose_upper[loose_upper <= upper[loose]], np.eye(N), 0
        exact[np.setdiff1d(loose, ours)] = False
        exact[ours] = True  # the proof's bound, not D and G's
        stopped[ours] = False  # the exact proof's bound kept, not a stopped D-G solve
    # back to the caller's scale: D is scale-free, G and the bounds scale with M, Delta inversely
    upper = upper * scale
    lower = np.minimum(lower * scale, upper)
    with np.errstate(over="ignore"):
        delta = np.where(
            (lower > 0)[:, None, None], delta / np.where(live, scale, 1.0)[:, None, None], 0
        )
    # D and G scale together: where G times the scale would overflow, both are scaled down
    size = np.max(np.abs(G), axis=(1, 2))
    factor = np.maximum(1.0, size * (scale / 1e300))
    D = D / factor[:, None, None]
    G = G * (scale / factor)[:, None, None]
    return MuBounds(
        upper=upper.reshape(batch),
        lower=lower.reshape(batch),
        D=D.reshape(*batch, N, N),
        G=G.reshape(*batch, N, N),
        perturbation=structure.unpad_perturbation(delta).reshape(
            *batch, structure.n_in, structure.n_out
        ),
        structure=structure,
        exact=exact.reshape(batch),
        stopped=stopped.reshape(batch),
    )


def power_lower_bound(
    matrices: np.ndarray | Sequence,
    blocks: Sequence[Sequence[int]] | np.ndarray,
    *,
    restarts: int = 2,
) -> np.ndarray:
    """Cheap lower bounds on mu: the power iteration alone, for every matrix of a stack.

    The power iteration of :mod:`flexsat.robust.lower` (``restarts`` starts per matrix, from
    the Osborne balancing), without the upper bound. Each value is that of an exact
    destabilising perturbation, so it never exceeds mu; it may be far below it (0 where no start
    closes a loop, which is frequent without complex blocks). :func:`flexsat.robust.mu_response`
    locates its peak with it to set its first ``stop_below`` threshold.

    Parameters
    ----------
    matrices : array_like, shape (..., n_out, n_in)
        The matrices (finite entries).
    blocks : array_like of int, shape (m, 2)
        Block structure (as :func:`mu` takes it).
    restarts : int, optional
        Power-iteration starts per matrix (>= 1).

    Returns
    -------
    ndarray, shape (...)
        The lower bounds, >= 0.

    Examples
    --------
    Two complex scalars on diagonal matrices: mu = max |M_ii|:

    >>> import numpy as np
    >>> from flexsat.robust.mu import power_lower_bound
    >>> stack = np.stack([np.diag([1.0, 3.0]), np.diag([-4.0, 2.0])])
    >>> np.round(power_lower_bound(stack, [[1, 0], [1, 0]]), 6)
    array([3., 4.])
    """
    M = np.asarray(matrices)
    if M.ndim < 2:
        raise ValueError(f"matrices must be (..., n_out, n_in), got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError("matrices contain NaN or infinity")
    if isinstance(restarts, bool) or not isinstance(restarts, int | np.integer) or restarts < 1:
        raise ValueError(f"restarts = {restarts!r}: must be a whole number >= 1")
    structure = block_structure(blocks, M.shape[-2:])
    batch = M.shape[:-2]
    Mp = structure.pad(M.astype(complex)).reshape(-1, structure.size, structure.size)
    scale = _scale(Mp)
    live = np.flatnonzero(scale > 0)
    out = np.zeros(Mp.shape[0])
    if live.size:
        Ms = Mp[live] / scale[live, None, None]
        with np.errstate(all="ignore"), _blas().limit(limits=1, user_api="blas"):
            low, _, _ = _power_iteration(Ms, structure, _osborne(Ms, structure), int(restarts))
        values = low * scale[live]
        out[live] = np.where(np.isfinite(values), values, 0.0)
    return out.reshape(batch)


def _stop_threshold(stop_below: object, batch: tuple[int, ...]) -> np.ndarray | None:
    """``stop_below`` validated and flattened to the stack (S,), or None without one."""
    if stop_below is None:
        return None
    try:
        value = np.asarray(stop_below, dtype=float)
        value = np.broadcast_to(value, batch).reshape(-1).copy()
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"stop_below = {stop_below!r}: must be a number or an array that broadcasts to the "
            f"stack's shape {batch}"
        ) from exc
    if np.any(np.isnan(value)):
        raise ValueError(f"stop_below = {stop_below!r}: must not be NaN")
    return value


def _bounds_until(
    Ms: np.ndarray, basis: Scalings, tol: float, max_iterations: int, limit: np.ndarray | None
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """:func:`_bounds` stopping each matrix where its bound reaches ``limit`` (S,; None: no
    limit), and where that happened. A matrix stopped on a solver's claim whose certificate
    (the re-check of :func:`_best_certified`) lands above its limit is solved again without
    one: every matrix is either certified below its limit or solved as without it."""
    parts, stopped = _bounds(Ms, basis, tol, max_iterations, limit)
    if limit is None:
        return parts, stopped
    # (room for the rounding of scaling the bound back to the caller's units)
    missed = np.flatnonzero(stopped & ~(parts[0] <= limit * (1 - 1e-12)))
    if missed.size:
        again, _ = _bounds(Ms[missed], basis, tol, max_iterations)
        for full, part in zip(parts, again, strict=True):
            full[missed] = part
        stopped[missed] = False
    return parts, stopped


def _single_scalar(
    M: np.ndarray, real: bool, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """mu of matrices M (S, r, r) of unit Frobenius norm for one repeated scalar block (real or
    complex) from their eigenvalues: upper, lower (S,), delta (S, r, r) and where the result is
    settled (S,); see the Notes of :func:`mu` for the tolerances. Unsettled rows keep their
    exact lower bound (0 where no eigenvalue counts) and an upper bound of inf."""
    S, r, _ = M.shape
    upper, lower = np.full(S, np.inf), np.zeros(S)
    delta = np.zeros_like(M)
    settled = np.zeros(S, dtype=bool)
    if S == 0:
        return upper, lower, delta, settled
    lam, V = np.linalg.eig(M)
    # kappa_i = ||x_i|| ||y_i|| / |y_i^H x_i| with the left eigenvectors the rows of V^-1
    try:
        W = np.linalg.inv(V)
        kappa = np.linalg.norm(V, axis=1) * np.linalg.norm(W, axis=2)
    except np.linalg.LinAlgError:
        kappa = np.full(lam.shape, np.inf)
    kappa = np.where(np.isfinite(kappa), kappa, np.inf)
    tau = _EIG_ROUNDING * r * np.finfo(float).eps * kappa
    size = np.abs(lam)
    if real:
        counted = np.abs(lam.imag) <= tau
        doubt = ~counted & (np.abs(lam.imag) <= _EIG_DOUBT * tau)
        value = np.where(counted, np.abs(lam.real), 0.0)
    else:
        counted = np.ones(lam.shape, dtype=bool)
        doubt = np.zeros(lam.shape, dtype=bool)
        value = size
    top = np.argmax(value, axis=1)
    every = np.arange(S)
    lower = value[every, top]
    closing = lam[every, top].real if real else lam[every, top]
    hit = lower > 0
    delta[hit] = (1.0 / closing[hit])[:, None, None] * np.eye(r)
    reach = np.max(np.where(counted, size + tau, 0.0), axis=1)
    settled = ~np.any(doubt, axis=1) & np.isfinite(reach)
    settled &= np.max(np.where(counted, tau, 0.0), axis=1) <= 0.1 * tol * np.maximum(reach, _TINY)
    upper = np.where(settled, np.maximum(reach, lower), np.inf)
    return upper, lower, delta, settled


def _structurally_nilpotent(M: np.ndarray, structure: BlockStructure) -> np.ndarray:
    """Whether M Delta is nilpotent for every Delta of the structure, from M's zero pattern.

    (M Delta)_pq can be nonzero only if M_ps != 0 for some s with Delta_sq free: s = q for a
    scalar block (Delta is diagonal there), s in q's block for a full one. When the directed
    graph of those possible entries has no cycle (no self-loop either), M Delta is strictly
    triangular after a permutation for every Delta, so det(I - M Delta) = 1 and mu = 0 exactly
    (M strictly triangular with scalar blocks, or block-triangular with full blocks, as in a
    loop whose channels feed one another only one way). Exact zeros only: a pattern decided by
    rounding is left to the solvers. Returns shape (S,).
    """
    S, N, _ = M.shape
    free = np.eye(N, dtype=bool)  # Delta_sq can be nonzero
    for blk in structure.blocks:
        if blk.kind == "full":
            free[blk.slots, blk.slots] = True
    edges = (np.abs(M) > 0).astype(float) @ free.astype(float) > 0
    # a self-loop is a cycle (every dense matrix has them: only zero patterns go further)
    out = np.zeros(S, dtype=bool)
    rows = np.flatnonzero(~np.any(np.diagonal(edges, axis1=1, axis2=2), axis=1))
    # nilpotent (as a 0-1 matrix) <=> no cycle <=> its N-th power is zero: square until 2^m >= N
    power = edges[rows].astype(float)
    for _ in range(max(1, int(np.ceil(np.log2(N))))):
        power = ((power @ power) > 0).astype(float)
    out[rows] = ~np.any(power > 0, axis=(1, 2))
    return out


@functools.cache
def _blas() -> ThreadpoolController:
    """The process's BLAS libraries, found once (about 20 ms; limiting them then costs
    microseconds, against about 1 ms for a fresh ``threadpool_limits`` each call)."""
    return ThreadpoolController()


def _few_real_scalars(structure: BlockStructure) -> bool:
    """Whether the structure is two or three non-repeated real scalars (:mod:`realmu`)."""
    blocks = structure.blocks
    return 2 <= len(blocks) <= 3 and all(b.kind == "real" and b.size == 1 for b in blocks)


def _two_real_parameters(structure: BlockStructure) -> bool:
    """Whether the structure is two real scalars, at least one repeated, in at most
    :data:`flexsat.robust.realpair.MAX_SIZE` slots (:mod:`realpair`)."""
    blocks = structure.blocks
    return (
        len(blocks) == 2
        and all(b.kind == "real" for b in blocks)
        and max(b.size for b in blocks) > 1
        and structure.size <= _PAIR_MAX_SIZE
    )


def _check_options(tol: object, max_iterations: object, scalings: object) -> None:
    """Refuse accuracy, iteration and scaling options out of range, naming the value."""
    if isinstance(tol, bool) or not isinstance(tol, int | float | np.floating | np.integer):
        raise ValueError(f"tol = {tol!r}: must be a number with 0 < tol < 1")
    if not 0 < float(tol) < 1:
        raise ValueError(f"tol = {tol!r}: must satisfy 0 < tol < 1")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise ValueError(f"max_iterations = {max_iterations!r}: must be a whole number >= 1")
    if max_iterations < 1:
        raise ValueError(f"max_iterations = {max_iterations!r}: must be >= 1")
    if scalings not in ("full", "diagonal"):
        raise ValueError(f"scalings = {scalings!r}: must be 'full' or 'diagonal'")


def _two_scalars_rational(
    M: np.ndarray,
    scale: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    delta: np.ndarray,
    settled: np.ndarray,
) -> None:
    """mu by :func:`flexsat.robust.realmu.two_scalars_exact` on the rows of M (S, 2, 2), as the
    caller gave them, not ``settled``: bounds in the unit-norm coordinates (divided by
    ``scale``) widened by 8 eps, which covers the roundings to and from them, and the
    perturbation (x, y) times the scale (in place)."""
    rows = np.flatnonzero(~settled)
    if rows.size == 0:
        return
    value, xy, handled = two_scalars_exact(M[rows])
    rows, value, xy = rows[handled], value[handled], xy[handled]
    s = scale[rows]
    eps = np.finfo(float).eps
    upper[rows] = value / s * (1 + 8 * eps)
    lower[rows] = value / s * (1 - 8 * eps)
    with np.errstate(over="ignore"):
        delta[rows] = np.where((value > 0)[:, None], xy * s[:, None], 0.0)
    settled[rows] = True


def _scale(M: np.ndarray) -> np.ndarray:
    """A scale of each matrix (S,): 2^e times the Frobenius norm of M / 2^e, 2^e near the
    largest entry, so that neither 1e-300 nor 1e300 entries underflow or overflow (0 for a zero
    matrix). M / scale has Frobenius norm 1, hence sigma_max <= 1."""
    largest = np.max(np.abs(M), axis=(-2, -1))
    live = largest > 0
    exponent = np.zeros(largest.shape, dtype=int)
    exponent[live] = np.frexp(largest[live])[1]
    power = np.ldexp(1.0, exponent)
    unit = M / power[:, None, None]
    return np.where(live, np.sqrt(np.sum(np.abs(unit) ** 2, axis=(-2, -1))) * power, 0.0)


def _bounds(
    Ms: np.ndarray,
    basis: Scalings,
    tol: float,
    max_iterations: int,
    limit: np.ndarray | None = None,
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """upper, lower, delta, D, G for matrices Ms (S, N, N) of unit Frobenius norm, and where
    the solve stopped at ``limit`` (S,) on mu (None: nowhere).

    Each stage works on the entries not yet settled, either by the optimality conditions of
    the bound (``trusted``) or by a lower bound within ``tol`` of it, or (with ``limit``) by a
    bound at or below the limit (``stopped``: no stage runs on them any more; the rows that
    are never stopped go through the same stages, from the same starts, as without a limit).
    """
    structure = basis.structure
    S, N, _ = Ms.shape
    d_osborne = _osborne(Ms, structure)
    steps = min(max_iterations, _NEWTON_MAX_STEPS)
    identity = np.broadcast_to(np.eye(N, dtype=complex), Ms.shape).copy()
    osborne = _frame_of_block_scalings(d_osborne, basis)
    candidates = [
        (identity, np.zeros_like(Ms), _GramClaim(Ms)),
        (*_normalised(*osborne.matrices()), _GramClaim(balanced(Ms, osborne))),
    ]

    def add_candidate(
        rows: np.ndarray, D: np.ndarray, G: np.ndarray, claim: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Scalings D, G of some rows, and the bound on mu^2 their solver claims, as a
        candidate of :func:`_best_certified` (D = I, G = 0 and no claim on the other rows);
        returns its D, G (S, N, N)."""
        D_all, G_all = identity.copy(), np.zeros_like(Ms)
        D_all[rows], G_all[rows] = D, G
        claimed = np.full(S, np.inf)
        claimed[rows] = claim
        candidates.append((D_all, G_all, claimed))
        return D_all, G_all

    # full Hermitian scalings contain the diagonal ones: the diagonal optimum first (a smaller,
    # better conditioned problem), then the full one from there where that is not settled
    first = basis if basis.diagonal else Scalings(structure, hermitian=False)
    osborne = _frame_of_block_scalings(d_osborne, first)
    # (the coarse solve without step extensions only where the diagonal layout is the final
    # one: the full Hermitian layout's stages are sensitive to their start, and the repeated
    # class stack's bounds moved by -1.8e-3 to +7.5e-3 with them)
    extensions = _COARSE_EXTENSIONS if basis.diagonal else _EXTENSIONS
    frame, start_eig = _warm_start(
        Ms, first, osborne, candidates[1][2], _decrement(tol), min(steps, _COARSE_STEPS), extensions
    )
    # (the first stage takes every row: the bound there is set by it)
    bound = np.full(S, np.inf)
    trusted = np.zeros(S, dtype=bool)
    lower, delta = np.zeros(S), np.zeros_like(Ms)
    vector = np.zeros((S, N), complex)
    # the limit on the bound on mu^2, a little inside the limit on mu (the certificate's
    # re-check adds its rounding allowance); -inf: none (no bound is below it)
    cap = np.full(S, -np.inf)
    if limit is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            cap = np.where(limit >= 0, (limit * (1 - _STOP_ROOM)) ** 2, -np.inf)
    stopped = np.zeros(S, dtype=bool)

    def unsettled() -> np.ndarray:
        upper = np.sqrt(np.maximum(bound, 0.0))
        with np.errstate(invalid="ignore"):
            return ~np.isfinite(upper) | (upper - lower > tol * upper)

    def open_rows() -> np.ndarray:
        return np.flatnonzero(unsettled() & ~stopped)

    def stop(rows: np.ndarray, value: np.ndarray) -> None:
        """Stop the unsettled ``rows`` whose bound on mu^2 ``value`` reaches the cap."""
        stopped[rows[(value <= cap[rows]) & unsettled()[rows]]] = True

    # the rows whose lower bound has had the power iteration and the ascent (see lower_of)
    refined = np.zeros(S, dtype=bool)

    # a purely real structure's lower bound is the ascent's (the power iteration closes no
    # loop without a complex block)
    purely_real = all(b.kind == "real" for b in structure.blocks)

    def lower_of(rows: np.ndarray) -> np.ndarray:
        """The lower bounds of some rows, improved first where not done yet: the power
        iteration from the vector read off their point, and with real blocks only, the ascent
        over the real parameters (the cheap part of the lower bound, done before the dearer
        kink stages so that they can stop where the upper bound meets it). With complex blocks
        too the ascent is left to the final polish, which runs on these rows anyway: on the
        mixed and today's stacks it settled no row here that the power iteration had not
        (every upper bound the same without it; lower bounds the same to 1e-7)."""
        todo = rows[~refined[rows]]
        if todo.size:
            low, low_delta, _ = _power_iteration(
                Ms[todo], structure, d_osborne[todo], 2, start=vector[todo]
            )
            gain = low > lower[todo]
            lower[todo[gain]], delta[todo[gain]] = low[gain], low_delta[gain]
            if purely_real:
                lower[todo], delta[todo] = ascend(Ms[todo], structure, delta[todo], lower[todo])
            refined[todo] = True
        return lower[rows]

    # Dinkelbach's method where its dense Newton systems are small (a drive angle's 8 x 8
    # repeated block, K = 136, is left to the stages after); the same test for the diagonal
    # layout of a full Hermitian solve
    dinkelbach = _dinkelbach_fits(basis, N)
    small_diagonal = _dinkelbach_fits(first, N)

    def by_dinkelbach(rows: np.ndarray, at: Frame) -> np.ndarray:
        """Dinkelbach's method on the full Hermitian bound of some rows from their frame
        ``at``: its point joins the candidates, and the rows it settles (certified within
        _DINKELBACH_GAP of a lower bound, or of the D-G optimum by a dual certificate (then
        ``trusted``), or at the limit) take it and are done; returns which
        of ``rows`` are left (their frames, bounds and lower bounds untouched: the stages after
        start from where they did without it)."""
        low, low_delta, _ = _power_iteration(
            Ms[rows], structure, d_osborne[rows], 2, start=vector[rows]
        )
        gain = low > lower[rows]
        low, low_delta = (
            np.where(gain, low, lower[rows]),
            np.where(gain[:, None, None], low_delta, delta[rows]),
        )
        # (a row stops once within half the gap of its lower bound: it settles there)
        found, D, G = minimise_by_dinkelbach(
            Ms[rows], basis, *at.matrices(), low, tol, settle=_DINKELBACH_GAP / 2
        )
        proof = _certify(Ms[rows], D, G, found)
        add_candidate(rows, D, G, found)
        reached = np.sqrt(np.maximum(proof, 0.0))
        with np.errstate(invalid="ignore"):
            done = (proof < bound[rows]) & (
                (reached - low <= _DINKELBACH_GAP * reached) | (proof <= cap[rows])
            )
        # the rows left: one level just below their bound with no trust region (a better point
        # where the optimum lies lower, often approached as a block of D tends to singular),
        # and its dual point, whose certificate can prove the bound within _DINKELBACH_GAP of
        # the D-G optimum (trusted: no solver after this could lower it by more)
        optimal = np.zeros(rows.size, dtype=bool)
        rest = np.flatnonzero(~done & np.isfinite(proof) & (proof > 0) & (proof < bound[rows]))
        if rest.size:
            level = proof[rest] * (1 - _FINAL_LEVEL) ** 2
            duals, D_l, G_l, claim = final_level(
                Ms[rows[rest]], basis, D[rest], G[rest], level, _FINAL_FLOOR, _FINAL_GAP
            )
            proof_l = _certify(Ms[rows[rest]], D_l, G_l, claim)
            add_candidate(rows[rest], D_l, G_l, claim)
            lower_l = np.max([dual_lower_bound(Ms[rows[rest]], basis, W) for W in duals], axis=0)
            better = proof_l < proof[rest]
            proof[rest[better]] = proof_l[better]
            D[rest[better]], G[rest[better]] = D_l[better], G_l[better]
            reached = np.sqrt(np.maximum(proof, 0.0))
            optimal[rest] = np.sqrt(lower_l) >= reached[rest] * (1 - _DINKELBACH_GAP)
            with np.errstate(invalid="ignore"):
                done = (proof < bound[rows]) & (
                    (reached - low <= _DINKELBACH_GAP * reached) | (proof <= cap[rows]) | optimal
                )
        take = rows[done]
        proved = rows[done & optimal]
        trusted[proved] = True
        if proved.size:
            # their lower bounds as the method of centres' rows have them (which they skip)
            more, more_delta, _ = _power_iteration(
                Ms[proved], structure, d_osborne[proved], 8, seed=1
            )
            i = np.flatnonzero(done & optimal)
            gain = more > low[i]
            low[i[gain]], low_delta[i[gain]] = more[gain], more_delta[gain]
            if structure.has_real:
                low[i], low_delta[i] = ascend(Ms[proved], structure, low_delta[i], low[i])
        if take.size:
            frame.put(take, frame_from(D[done], G[done], basis))
            bound[take] = proof[done]
            lower[take], delta[take] = low[done], low_delta[done]
            stopped[take[proof[done] <= cap[take]]] = True
        return ~done

    def solve(
        layout: Scalings, rows: np.ndarray, start: Frame, start_eig: Eigen | None = None
    ) -> None:
        """Newton's method, then the kink stage where needed, on some rows from ``start``
        (their frame; ``start_eig``: the eigen-decomposition there, if known), keeping what
        improves on the current bound."""
        keep = ~stopped[rows]
        rows, local = rows[keep], start.take(np.flatnonzero(keep))
        # the decomposition at ``local`` where known (the start's, where the warm start formed
        # it; then the Newton stage's, handed to the cluster stage: the same evaluation, row by
        # row, that it would form again)
        local_eig = None if start_eig is None else start_eig.take(np.flatnonzero(keep))
        for stage in (_newton_stage, _cluster_stage):
            if stage is _cluster_stage:
                keep = np.isin(rows, open_rows())
                keep &= ~trusted[rows] & np.isfinite(bound[rows]) & (bound[rows] > 0)
                rows, local = rows[keep], local.take(np.flatnonzero(keep))
                local_eig = local_eig.take(np.flatnonzero(keep))
                if dinkelbach and not layout.diagonal and rows.size:
                    keep = by_dinkelbach(rows, local)
                    rows, local = rows[keep], local.take(np.flatnonzero(keep))
                    local_eig = local_eig.take(np.flatnonzero(keep))
            if rows.size == 0:
                return
            if stage is _cluster_stage:
                # (only where the layout is the final one, and diagonal: with full Hermitian
                # scalings the smoothing starts far above the lower bound, 0.1 to 10 % on the
                # repeated class stack, and the diagonal layout before them is their start)
                meet = functools.partial(_rows_of, lower_of, rows) if basis.diagonal else None
                found, found_bound, settled, found_eig = stage(
                    Ms[rows], layout, local, tol, steps, meet, local_eig
                )
            else:
                kink = _KINK_FINAL if basis.diagonal else _KINK
                found, found_bound, settled, found_eig = stage(
                    Ms[rows], layout, local, tol, steps, kink, basis.diagonal, local_eig
                )
            local, local_eig = found, found_eig
            better = found_bound <= bound[rows]
            take = rows[better]
            frame.put(take, found.take(np.flatnonzero(better)))
            bound[take] = found_bound[better]
            trusted[rows] = np.where(better, settled, trusted[rows])
            if take.size == 0:
                continue
            # the lower bound read off the new point: where it meets the upper bound, done
            upper = np.sqrt(np.maximum(bound[take], 0.0))
            at = None if found_eig is None else found_eig.take(np.flatnonzero(better))
            low, low_delta, vector[take] = _lower_from_newton(
                Ms[take], basis, frame.take(take), upper, tol, at
            )
            gain = low > lower[take]
            lower[take[gain]], delta[take[gain]] = low[gain], low_delta[gain]
            stop(take, bound[take])

    for layout in (first,) if basis.diagonal else (first, basis):
        if layout is basis and not basis.diagonal:
            # optimal among diagonal scalings says nothing about the full ones
            frame = frame_from(*frame.matrices(), basis)
            trusted[:] = False
        solve(layout, np.arange(S), frame.copy(), start_eig if layout is first else None)
        if layout is first and not basis.diagonal:
            diagonal_frame, diagonal_bound = frame.copy(), bound.copy()
            diagonal_trusted = trusted.copy()
        if basis.diagonal and S >= 4 * _COARSE:
            # the rows that a start interpolated along the stack left unsettled, again from
            # their own balancing (a matrix's bounds should not depend on its neighbours; with
            # full Hermitian scalings the diagonal optimum is only the next layout's start)
            again = np.intersect1d(np.flatnonzero(~trusted), open_rows())
            if again.size:
                solve(layout, again, osborne.take(again))
        candidates.append((*_normalised(*frame.matrices()), bound.copy()))
    # the power iteration where a gap is left, from the perturbation read off the optimum
    # (and on the stopped rows that have no lower bound)
    gap = np.union1d(open_rows(), np.flatnonzero(stopped & (lower <= 0)))
    if gap.size:
        low, low_delta, _ = _power_iteration(
            Ms[gap], structure, d_osborne[gap], 2, start=vector[gap]
        )
        gain = low > lower[gap]
        lower[gap[gain]], delta[gap[gain]] = low[gain], low_delta[gain]
    # the method of centres where neither a certificate of optimality nor the lower bound
    # settles the entry, from Newton's best point
    hard = np.intersect1d(np.flatnonzero(~trusted), open_rows())
    # the lower bounds first on those (more starts for the power iteration, the ascent over
    # the real parameters): the centres stop where they meet the bound, and drop a point
    # whose bound falls below them (rounding in recentred coordinates)
    ascended = np.full(S, -1.0)
    if hard.size:
        low, low_delta, _ = _power_iteration(Ms[hard], structure, d_osborne[hard], 8, seed=1)
        gain = low > lower[hard]
        lower[hard[gain]], delta[hard[gain]] = low[gain], low_delta[gain]
        if structure.has_real:
            lower[hard], delta[hard] = ascend(Ms[hard], structure, delta[hard], lower[hard])
            ascended[hard] = lower[hard]
        hard = np.intersect1d(hard, open_rows())
    if hard.size:
        # two starts: Newton's best point, and the Osborne balancing (Newton's point can be a
        # trap for the centres: with a D parameter near its floor they stalled 0.5 % above
        # the optimum that they reach from the balancing), the second one only where the
        # first leaves a gap to the lower bound (its bound certified first)

        def by_centres(
            layout: Scalings, at: Frame, g0: np.ndarray, rows: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """The method of centres on ``rows`` from frame ``at``: its point joins the
            candidates; returns the bound it claims and its D, G."""
            found, Dc, Gc = minimise_by_centres(
                balanced(Ms[rows], at), layout, g0, lower[rows], tol, max_iterations
            )
            return (found, *add_candidate(rows, *_composed(at, Dc, Gc), found))

        rows = hard
        # each row's best point of the centres (its certified bound on mu^2, D and G)
        centred = np.full(S, np.inf)
        centred_D, centred_G = identity.copy(), np.zeros_like(Ms)
        for k in range(2):
            if k == 0:
                at = frame.take(rows)
                g0 = basis.g_coordinates(_as_matrix(at.Gh))
            else:
                at = _frame_of_block_scalings(d_osborne[rows], basis)
                g0 = np.zeros((rows.size, basis.n_g))
            found, D, G = by_centres(basis, at, g0, rows)
            proof = _certify(Ms[rows], D[rows], G[rows], found)
            gain = proof < centred[rows]
            better = rows[gain]
            centred[better] = proof[gain]
            centred_D[better], centred_G[better] = D[better], G[better]
            reached = np.sqrt(np.maximum(proof, 0.0))
            stopped[rows[proof <= cap[rows]]] = True
            rows = rows[(reached - lower[rows] > tol * reached) & ~stopped[rows]]
            if rows.size == 0:
                break
        left = rows
        if rows.size and basis.diagonal and dinkelbach:
            # and the cluster stage again (its Dinkelbach rounds) from the centres' best point,
            # where a gap is left: from Newton's point it can stop far above the optimum, which
            # the centres approach (issue 11's large class, mu_classes seed 64 case 292, a
            # nilpotent 19 x 12 M with three real scalars repeated 3 times, split: the cluster
            # stage from Newton's point 0.0813 of ||M||, the centres 0.0569, AB13MD's 0.0358)
            gapped = rows[np.isfinite(centred[rows])]
            if gapped.size:
                at = frame_from(centred_D[gapped], centred_G[gapped], basis)
                meet = functools.partial(_rows_of, lower_of, gapped)
                found, found_bound, _, _ = _cluster_stage(Ms[gapped], basis, at, tol, steps, meet)
                add_candidate(gapped, *_normalised(*found.matrices()), found_bound)
        if rows.size and not basis.diagonal:
            # and the centres among diagonal scalings, from the diagonal layout's point: with
            # a large repeated real scalar the full ones can stop far above the optimum
            # (approached as D becomes singular), even above the diagonal optimum (a drive
            # angle's 8 x 8 block: 1.29 where the diagonal scalings prove 0.993)
            at = diagonal_frame.take(rows)
            found, _, _ = by_centres(first, at, first.g_coordinates(_as_matrix(at.Gh)), rows)
            # and the cluster stage of the diagonal solve from there (its Dinkelbach rounds,
            # which the full solve's first layout leaves out: from their point the full
            # layout's stages stall on the repeated class stack), where the full layout did
            # not get below the diagonal scalings by tol (it stalled): so that the full solve
            # does not end above what the diagonal one proves (the drive angle: 0.8875, where
            # the diagonal centres stop at 0.9928 and the full layout at 1.290)
            stalled = found * (1 - tol) ** -2 <= bound[rows]
            rows = rows[stalled | (bound[rows] >= diagonal_bound[rows] * (1 - tol) ** 2)]
            at = diagonal_frame.take(rows)
            if rows.size and small_diagonal:
                meet = functools.partial(_rows_of, lower_of, rows)
                found, found_bound, _, _ = _cluster_stage(Ms[rows], first, at, tol, steps, meet)
                add_candidate(rows, *_normalised(*found.matrices()), found_bound)
        if left.size and dinkelbach:
            _escape(Ms, basis, left, candidates, lower, tol, add_candidate)
        elif left.size and not basis.diagonal and small_diagonal:
            # the full Hermitian layout's Newton systems too large: the escape among diagonal
            # scalings (contained in the full ones), from the diagonal points so far
            diagonal = [
                c
                for c in candidates
                if np.all(_off_diagonal(c[0][left]) == 0) and np.all(_off_diagonal(c[1][left]) == 0)
            ]
            _escape(Ms, first, left, diagonal, lower, tol, add_candidate)
    if (dinkelbach or small_diagonal) and not basis.diagonal:
        # the diagonal scalings are among the full ones, so the full bound should never end
        # above the diagonal solve's: where no certificate proves the full solve optimal, nor
        # the diagonal layout before it optimal among diagonal scalings, and a gap is left,
        # the whole diagonal solve (its Dinkelbach rounds and centres, which the full solve's
        # diagonal layout leaves out) joins the candidates. (A repeated real and a repeated
        # complex scalar of 3, entries from 1e-7 to 6e3, issue 11's mu_classes seed 12 case
        # 366: every full-layout stage stalled near 18.7, the diagonal layout at 38.7, where
        # the diagonal solve reaches AB13MD's 0.987.) Also where only the diagonal layout's
        # Newton systems are small: on the eosat study's robust-performance structure (N = 21,
        # three real scalars repeated 3 times, a 3 x 3 complex and a 3 x 9 full block) the
        # full layout's Newton, kink and centres stages stopped up to 9.7 % above AB13MD's
        # bound, above the diagonal solve's, on rows far below the stack's peak. (The
        # drive-angle study, whose full solve's rows are seldom proved: with this and the
        # diagonal layouts' size its CPU time grew from ~230 to ~410 s, no number of the study
        # moved, and its robust-performance rows came down from up to 28 % above AB13MD.)
        # (the claims of those rows only: the lazy ones are formed where asked)
        open_ = np.flatnonzero(~trusted & ~stopped & ~diagonal_trusted)
        claims = np.min([c[open_] for _, _, c in candidates], axis=0, initial=np.inf)
        claimed = np.sqrt(np.maximum(claims, 0.0))
        with np.errstate(invalid="ignore"):
            wide = ~(claimed - lower[open_] <= tol * claimed)
        unproved = open_[wide]
        if unproved.size:
            (up_d, low_d, delta_d, D_d, G_d), stopped_d = _bounds(
                Ms[unproved], first, tol, max_iterations, None if limit is None else limit[unproved]
            )
            add_candidate(unproved, D_d, G_d, up_d**2)
            gain = low_d > lower[unproved]
            lower[unproved[gain]], delta[unproved[gain]] = low_d[gain], delta_d[gain]
            stopped[unproved[stopped_d]] = True
    upper, D, G = _best_certified(Ms, candidates)
    # where a gap beyond tol is left with real blocks: descent over the perturbation's real
    # parameters (where it has not run from the same bound); and on the stopped rows where the
    # lower bound is far below (a curve's lower bound). A gap within tol is what was asked
    # for, as everywhere else: the bounds are not refined past it (a smaller tol refines both)
    gap = upper - lower
    wanted = np.where(stopped, gap > _STOPPED_GAP * upper, gap > tol * upper)
    rest = np.flatnonzero(wanted & (lower != ascended))
    if rest.size and structure.has_real:
        lower[rest], delta[rest] = ascend(Ms[rest], structure, delta[rest], lower[rest])
    return (upper, np.minimum(lower, upper), delta, D, G), stopped


def _dinkelbach_fits(scalings: Scalings, N: int) -> bool:
    """Whether Dinkelbach's dense Newton systems are small for these scalings of N x N
    matrices: K^2 N^2 products per matrix and iteration (K the D and G parameters) at most
    ``_DINKELBACH_SIZE`` (full Hermitian scalings) or ``_DINKELBACH_DIAGONAL_SIZE`` (diagonal
    ones)."""
    limit = _DINKELBACH_DIAGONAL_SIZE if scalings.diagonal else _DINKELBACH_SIZE
    return (scalings.n_d + scalings.n_g) ** 2 * N**2 <= limit


def _decrement(tol: float) -> float:
    """The relative Newton decrement at which Newton's method on the bound stops: the decrease
    left is about half of it (on mu^2), so ``_DECREMENT`` tol leaves mu within a small fraction
    of tol of the optimum (tighter for small tol, where the last quadratic step is cheap)."""
    return min(_DECREMENT * tol, 0.1 * tol**1.5)


def _newton_stage(
    Ms: np.ndarray,
    basis: Scalings,
    start: Frame,
    tol: float,
    steps: int,
    kink: float = _KINK,
    final: bool = False,
    eig: Eigen | None = None,
) -> tuple[Frame, np.ndarray, np.ndarray, Eigen]:
    """Newton's method on the bound, stopping at kinks (top two eigenvalues closer than
    ``kink`` times the top one): the point, its certified bound on mu^2, whether its optimality
    conditions hold (within ``tol``) and the eigen-decomposition there. ``final``: the layout
    is the last one (diagonal scalings are the structure's), so that a point Newton calls
    optimal is trusted: not where the bound is merely flat as a D -> 0 (``flat_limits``; on
    the diagonal layout before full Hermitian scalings, which start from it, the test moved
    the eosat study's LQR bounds both ways, -8.9e-6 to +3.3e-6, through the full layout's
    other starts), and rows that creep stop from iteration ``_NEWTON_CREEP`` on (not
    settled: the cluster stage takes them). ``eig``: the eigen-decomposition at ``start``, if
    known."""
    creep = _NEWTON_CREEP if final else None
    result = minimise_bound(
        Ms, basis, start, _decrement(tol), steps, kink, eig=eig, flat_limits=final, creep=creep
    )
    settled = result.converged.copy()
    # where it stopped short of its own test (at a kink, or near an optimum approached only as a
    # block's D -> 0), the dual test may show the point optimal already
    rows = np.flatnonzero(~settled & np.isfinite(result.bound))
    if rows.size and Ms.shape[-1] >= 2:
        eig = result.eig.take(rows)
        Y = cluster_multiplier(eig, basis, 2)
        settled[rows[proved(Ms[rows], basis, result.frame.take(rows), eig, Y, tol)]] = True
    return result.frame, result.bound, settled, result.eig


def _rows_of(
    function: Callable[[np.ndarray], np.ndarray], rows: np.ndarray, part: np.ndarray
) -> np.ndarray:
    """``function`` of the rows ``rows[part]`` (a stage's local rows in the stack's)."""
    return function(rows[part])


def _cluster_stage(
    M: np.ndarray,
    basis: Scalings,
    frame: Frame,
    tol: float,
    steps: int,
    lower: Callable[[np.ndarray], np.ndarray] | None = None,
    eig: Eigen | None = None,
) -> tuple[Frame, np.ndarray, np.ndarray, Eigen]:
    """The bound's minimum where Newton's method stopped short of it (at a kink, or where a
    near eigenvalue limits its steps): the point, its certified bound on mu^2, whether it is
    settled (proved optimal within ``tol`` by the dual test of :mod:`flexsat.robust.kinks`) and
    the eigen-decomposition there (``evaluate`` of the point, row by row; ``eig``: the one at
    ``frame``, where the caller has it).

    Rounds of sequential quadratic programming on the top pair (:func:`minimise_cluster`),
    settled where the dual test proves its point, and of Newton's method without the kink test
    from the better point where the pair should split (an indefinite multiplier) or the SQP
    did not settle; what is left (a larger cluster, an optimum approached only in the limit)
    goes to the smoothing continuation
    (:func:`_kink_stage`) from the better point, started at a small smoothing (the point is
    near a kink already), and is settled where the dual test on the top one, two or three
    eigenvectors proves the result.

    ``lower`` (local rows -> their lower bounds on mu, improved on the first call): the rows
    that the first SQP round leaves unsettled, and those going to the smoothing, stop where
    their bound is within tol / 2 of it (not settled by the dual test, but by the gap). With
    it (the final diagonal layout), the rows that the first SQP round leaves go to
    Dinkelbach's method instead of the Newton split, the second round and the smoothing
    (:func:`_by_dinkelbach`), where its Newton systems are small (``_DINKELBACH_SIZE``).
    """
    S = M.shape[0]
    best = frame.copy()
    at_start = evaluate(M, frame) if eig is None else eig
    best_bound = at_start.certified
    # (a copy: the rows' decompositions are written in place as their points improve)
    best_eig = at_start.take(np.arange(S))
    settled = np.zeros(S, dtype=bool)
    if M.shape[-1] < 2:
        return best, best_bound, settled, best_eig
    # with dense D blocks the cluster conditions are nearly dependent and the SQP makes no
    # headway (eosat: none of 130 kinks converged): the smoothing alone
    rows = np.arange(S)
    for attempt in range(_KINK_ROUNDS if basis.diagonal else 0):
        # the cluster: the eigenvalues within _KINK of the top, at least two, and no more than
        # the parameters can hold together (p^2 - 1 conditions)
        # (the first round starts where the stage does: that decomposition is known)
        here = at_start if attempt == 0 else evaluate(M[rows], best.take(rows))
        lam = here.lam
        top = lam[:, -1:]
        size = np.sum(lam >= top - _KINK * np.abs(top), axis=1)
        limit = max(2, int(np.sqrt(basis.n_d + basis.n_g)))
        size = np.clip(size, 2, min(limit, M.shape[-1]))
        shown = np.zeros(rows.size, dtype=bool)
        for p in np.unique(size):
            part = np.flatnonzero(size == p)
            r = rows[part]
            c = minimise_cluster(
                M[r], basis, best.take(r), int(p), _KINK_TOL, _KINK_STEPS, tol, here.take(part)
            )
            _keep_better(r, c.frame, c.bound, c.eig, best, best_bound, best_eig)
            # (the dual test on the converged rows only: the others are not settled whatever
            # it says, and each row's test is its own)
            conv = np.flatnonzero(c.converged)
            if conv.size:
                shown[part[conv]] = proved(
                    M[r[conv]], basis, c.frame.take(conv), c.eig.take(conv), c.multiplier[conv], tol
                )
        settled[rows[shown]] = True
        rows = _unmet(rows[~shown], best_bound, lower, tol)
        if rows.size == 0 or attempt == _KINK_ROUNDS - 1:
            break
        if lower is not None and _dinkelbach_fits(basis, M.shape[-1]):
            rows = _by_dinkelbach(M, basis, rows, best, best_bound, settled, lower, tol, best_eig)
            if rows.size == 0:
                return best, best_bound, settled, best_eig
        # where the pair should split (an indefinite multiplier) or the SQP did not settle:
        # Newton's method without the kink test from the better point
        r = minimise_bound(M[rows], basis, best.take(rows), _decrement(tol), steps, _SPLIT)
        _keep_better(rows, r.frame, r.bound, r.eig, best, best_bound, best_eig)
        # on the final layout its convergence settles a row only where the dual test proves it:
        # near a face of the cone (a D entry 1e-6 of the largest) the bound's derivatives
        # vanish with D and Newton's test passes far above the optimum (issue 11's seed 13 case
        # 430, kind "scaled": trusted at 0.408, where the escape reaches 0.0617)
        converged = r.converged.copy()
        if lower is not None and np.any(converged):
            c = np.flatnonzero(converged)
            eig = r.eig.take(c)
            dual = np.zeros(c.size, dtype=bool)
            for p in (1, 2):
                Y = cluster_multiplier(eig, basis, p)
                dual |= proved(M[rows[c]], basis, r.frame.take(c), eig, Y, tol)
            converged[c] = dual
        settled[rows[converged]] = True
        rows = rows[~converged]
    rows = _unmet(rows, best_bound, lower, tol)
    if rows.size:
        found, found_bound, _, last, s, found_eig = _kink_stage(
            M[rows], basis, best.take(rows), tol, steps, _SMOOTHING_KINK
        )
        _keep_better(rows, found, found_bound, found_eig, best, best_bound, best_eig)
        # the smoothed optimum's own dual: its softmax weights on the top eigenvectors make
        # every derivative vanish there, so the dual test proves the bound to about s log N
        eig = evaluate(M[rows], last)
        p = min(_SOFTMAX_RANK, M.shape[-1])
        lam = eig.lam[:, -p:]
        with np.errstate(all="ignore"):
            w = np.exp((lam - lam[:, -1:]) / s[:, None])
        w = np.where(np.isfinite(w), w, 0.0)
        Y = (w / np.sum(w, axis=1, keepdims=True))[:, :, None] * np.eye(p)
        settled[rows] = proved(M[rows], basis, last, eig, Y.astype(complex), tol, best_bound[rows])
    return best, best_bound, settled, best_eig


def _keep_better(
    rows: np.ndarray,
    found: Frame,
    found_bound: np.ndarray,
    found_eig: Eigen,
    best: Frame,
    best_bound: np.ndarray,
    best_eig: Eigen,
) -> None:
    """Where a stage's points ``found`` on ``rows`` (their certified bounds on mu^2 and
    decompositions) are below ``best_bound[rows]``, they become the rows' best (in place on
    ``best``, ``best_bound`` and ``best_eig``)."""
    gain = found_bound < best_bound[rows]
    kept = np.flatnonzero(gain)
    best.put(rows[gain], found.take(kept))
    best_bound[rows[gain]] = found_bound[gain]
    best_eig.put(rows[gain], found_eig.take(kept))


def _unmet(
    rows: np.ndarray,
    bound: np.ndarray,
    lower: Callable[[np.ndarray], np.ndarray] | None,
    tol: float,
) -> np.ndarray:
    """The rows whose bound on mu^2 is not within tol / 2 (relative, on mu) of their lower
    bound ``lower(rows)`` (all of them without one)."""
    if lower is None or rows.size == 0:
        return rows
    upper = np.sqrt(np.maximum(bound[rows], 0.0))
    return rows[~(upper - lower(rows) <= 0.5 * tol * upper)]


def _by_dinkelbach(
    M: np.ndarray,
    basis: Scalings,
    rows: np.ndarray,
    best: Frame,
    best_bound: np.ndarray,
    settled: np.ndarray,
    lower: Callable[[np.ndarray], np.ndarray],
    tol: float,
    best_eig: Eigen,
) -> np.ndarray:
    """The cluster stage's rows that its SQP round left, by Dinkelbach's method (diagonal
    scalings, in place on ``best``, ``best_bound``, ``settled`` and the decompositions at the
    best points, ``best_eig``); returns the rows left.

    The interior-point method sees no kinks: from the SQP's better point, _CLUSTER_LEVELS
    levels bring the bound to about 1e-7 of the optimum, where a Newton split, a second SQP
    round and the smoothing continuation took several times as long (their steps are at a
    kink, or follow an optimum approached only as a D block -> 0). A round's point is kept
    where its bound (on mu^2, certified by :func:`evaluate`) is lower; the rows it brings
    within tol / 2 of their lower bound ``lower(rows)`` are done, and those that the dual test
    with the best multiplier on the top pair (:func:`pair_proved`) shows optimal within tol
    are settled. The others get another round, _CLUSTER_ROUNDS at most; the rows left then go
    on to the Newton split, the second SQP round and the smoothing from there (an optimum
    approached only as a D block -> 0 from far above, where each level moves D by a bounded
    factor: a drive angle's 8 x 8 repeated real scalar).
    """
    for _ in range(_CLUSTER_ROUNDS):
        D0, G0 = best.take(rows).matrices()
        _, D, G = minimise_by_dinkelbach(M[rows], basis, D0, G0, lower(rows), tol, _CLUSTER_LEVELS)
        at = frame_from(D, G, basis)
        eig = evaluate(M[rows], at)
        _keep_better(rows, at, eig.certified, eig, best, best_bound, best_eig)
        # (a multiplier's bound holds whatever the point: it proves the better bound kept)
        shown = pair_proved(M[rows], basis, at, eig, tol, best_bound[rows])
        settled[rows[shown]] = True
        rows = _unmet(rows[~shown], best_bound, lower, tol)
        if rows.size == 0:
            break
    return rows


def _escape(
    M: np.ndarray,
    basis: Scalings,
    rows: np.ndarray,
    candidates: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    lower: np.ndarray,
    tol: float,
    add_candidate: Callable[..., object],
) -> None:
    """Dinkelbach's method posed in the fixed coordinates of the Osborne balancing of the
    split structure (every repeated scalar as independent scalars, :func:`_split`: diagonal
    scalings, among both layouts'; no recentring, no trust region:
    :func:`minimise_by_dinkelbach` with ``fixed``) on the rows
    that the method of centres leaves with a gap beyond tol, from the best point claimed so
    far (over ``candidates``); its point joins them.

    Every stage before works in coordinates recentred at its current point (Newton's method in
    balanced coordinates, the recentred levels and centres): there a point near a face of the
    cone, a block of D many decades below the others, is stationary where the bound tends to
    a limit above the optimum along that face (in D's linear geometry it is no minimum: the
    bound falls along the segment to the optimum), and each of those stages stalls at it.
    Four real scalars, issue 11's mu_classes seed 25 case 423: every stage ended 0.43 % above
    AB13MD's certified 0.119376 (still 0.38 % at tol = 1e-8, D_4 / trace D ~ 1e-20 there;
    AB13MD's D_4 is its largest block); five, seed 21 case 39: 0.0396755, 0.32 % above
    0.0395504. From the best point so far, the fixed levels' first gain puts the bound below
    the face's limit, so that the recentred levels after them (their bound only falls) cannot
    return to it: they run where the fixed ones gained more than tol / 2. The balancing by
    block (one scale for all of a repeated block's slots) cannot undo row and column scalings
    that differ within a repeated block: issue 11's seed 14 case 134 (kind "scaled", real 3,
    complex 2, real 3), diagonal scalings, ended at 115.3 in it, 2.5 times AB13MD's 45.70;
    32.38 now.
    """
    claims = np.array([c[rows] for _, _, c in candidates])
    claims = np.where(np.isfinite(claims), claims, np.inf)
    pick = np.argmin(claims, axis=0)
    D0, G0 = np.empty((2, rows.size, *M.shape[1:]), complex)
    for c in np.unique(pick):
        part = np.flatnonzero(pick == c)
        D0[part], G0[part] = candidates[c][0][rows[part]], candidates[c][1][rows[part]]
    split = _split(basis.structure)
    fixed = _as_matrix((_osborne(M[rows], split) ** 2 @ split.membership()).astype(complex))
    found, D, G = minimise_by_dinkelbach(
        M[rows], basis, D0, G0, lower[rows], tol, _ESCAPE_LEVELS, 0.5 * tol, fixed=fixed
    )
    add_candidate(rows, *_normalised(D, G), found)
    # then the recentred levels (which converge fast from a point off the face) where those
    # left it: the bound lower than the start's claim by more than tol / 2
    with np.errstate(invalid="ignore"):
        moved = np.flatnonzero(
            np.sqrt(found) < np.sqrt(claims[pick, np.arange(rows.size)]) * (1 - 0.5 * tol)
        )
    if moved.size:
        found, D, G = minimise_by_dinkelbach(
            M[rows[moved]], basis, D[moved], G[moved], lower[rows[moved]], tol, settle=0.5 * tol
        )
        add_candidate(rows[moved], *_normalised(D, G), found)


def _kink_stage(
    M: np.ndarray,
    basis: Scalings,
    frame: Frame,
    tol: float,
    steps: int,
    first: float | None = None,
) -> tuple[Frame, np.ndarray, np.ndarray, Frame, np.ndarray, Eigen]:
    """The bound's minimum where it is a kink (or a cluster of any size, or an optimum
    approached only in the limit), by continuation on the smoothed bound.

    Newton's method minimises s log sum exp(lambda_i / s), which lies between lambda_max and
    lambda_max + s log N and is smooth whatever the multiplicity of the top eigenvalue, from
    s = ``first`` (default _SMOOTHING) times the bound down by _SMOOTHING_STAGE per stage, each
    stage starting where
    the last one stopped. Once s log N is below a fifth of ``tol`` times the bound and the last
    stage converged, the bound is within ``tol`` of its minimum (relatively, on mu). Returns
    the best point reached, its certified bound (on mu^2), whether it is settled so, the last
    stage's point, its smoothing and the decomposition at the best point.
    """
    S, N, _ = M.shape
    best_eig = evaluate(M, frame)
    bound = best_eig.certified
    best = frame.copy()
    best_bound = bound.copy()
    settled = np.zeros(S, dtype=bool)
    current = frame.copy()
    rows = np.arange(S)
    scale = np.abs(bound)
    smoothing = (_SMOOTHING if first is None else first) * scale
    final = 0.2 * tol * scale / np.log(max(N, 2))
    retries = np.zeros(S, dtype=int)
    # the decomposition where each row stopped, and its derivatives where a retry at the same
    # smoothing starts from there (what the next call would form again)
    eig, terms = None, None
    while rows.size:
        s = smoothing[rows]
        r = minimise_bound(
            M[rows],
            basis,
            current.take(rows),
            0.1 * s / scale[rows],
            min(steps, _SMOOTHING_STEPS),
            smoothing=s,
            eig=eig,
            terms=terms,
        )
        current.put(rows, r.frame)
        _keep_better(rows, r.frame, r.bound, r.eig, best, best_bound, best_eig)
        # a stage that did not converge goes on at the same smoothing (a point handed on
        # unconverged may stop the continuation 1 % above the minimum)
        done = r.converged | (retries[rows] >= _SMOOTHING_RETRIES)
        retries[rows] = np.where(done, 0, retries[rows] + 1)
        last = done & (s <= final[rows])
        settled[rows[last & r.converged]] = True
        smoothing[rows[done & ~last]] *= _SMOOTHING_STAGE
        going = np.flatnonzero(~last)
        eig = r.eig.take(going)
        terms = None if r.terms is None else r.terms.take(going, known=~done[going])
        rows = rows[~last]
    return best, best_bound, settled, current, smoothing, best_eig


def _largest_gram(M: np.ndarray) -> np.ndarray:
    """sigma_max(M)^2 for a stack (S, N, N): the top eigenvalue of M^H M."""
    gram = np.conj(np.swapaxes(M, -1, -2)) @ M
    return np.linalg.eigvalsh(hermitian(gram))[:, -1]


# Rayleigh quotients of M^H M after this many power steps from a fixed vector: the floor of
# sigma_max(M)^2 that lets most rows skip the eigenvalue (see _GramClaim)
_FLOOR_STEPS = 3
# the floor's allowance for the rounding of the eigenvalue it stands for, relative to
# tr(M^H M) >= sigma_max(M)^2 (eigvalsh's error is a few eps of it)
_FLOOR_ROOM = 1e-12


class _GramClaim:
    """The claim sigma_max(M)^2 of a candidate with D = I in M's coordinates (for the balanced
    M of the Osborne candidate, the Osborne D), formed lazily: ``_best_certified`` needs it only
    where it could beat the other candidates' certified bounds, which a cheap floor (a Rayleigh
    quotient of M^H M, less an allowance for the eigenvalue's rounding) rules out on most rows
    (on today's and the mixed stack, all but a few of 1,000 rows each: two ``eigvalsh`` of
    the whole stack saved).

    Indexing (``claim[rows]``) forms the missing values of those rows: each row's is
    :func:`_largest_gram`'s to the last bit (LAPACK works matrix by matrix), whichever rows are
    formed together.
    """

    def __init__(self, M: np.ndarray) -> None:
        self.M = M
        self.values = np.full(M.shape[0], np.nan)
        self.formed = np.zeros(M.shape[0], dtype=bool)
        self._floor: np.ndarray | None = None

    def __getitem__(self, rows: np.ndarray | slice) -> np.ndarray:
        rows = np.arange(self.M.shape[0])[rows]
        missing = rows[~self.formed[rows]]
        if missing.size:
            self.values[missing] = _largest_gram(self.M[missing])
            self.formed[missing] = True
        return self.values[rows]

    def floor(self) -> np.ndarray:
        """A value (S,) below the claim of every row (the eigenvalue as LAPACK computes it),
        formed once."""
        if self._floor is not None:
            return self._floor
        M = self.M
        gram = np.conj(np.swapaxes(M, -1, -2)) @ M
        v = np.ones(M.shape[:2], complex)
        with np.errstate(all="ignore"):
            for _ in range(_FLOOR_STEPS):
                v = np.einsum("sij,sj->si", gram, v)
                v /= vector_norm(v, 1, keepdims=True)
            rq = np.real(np.einsum("si,si->s", np.conj(v), np.einsum("sij,sj->si", gram, v)))
            trace = np.real(np.einsum("sii->s", gram))
            floor = rq - _FLOOR_ROOM * trace
        self._floor = np.where(np.isfinite(floor), floor, -np.inf)
        return self._floor


def _off_diagonal(X: np.ndarray) -> np.ndarray:
    """The matrices of a stack (..., N, N) with their diagonals zeroed."""
    return X * (1 - np.eye(X.shape[-1]))


def _as_matrix(X: np.ndarray) -> np.ndarray:
    """A stack of matrices (S, N, N) from one of diagonals (S, N) or matrices."""
    if X.ndim == 3:
        return X
    out = np.zeros((*X.shape, X.shape[-1]), complex)
    idx = np.arange(X.shape[-1])
    out[:, idx, idx] = X
    return out


def _frame_of_block_scalings(d: np.ndarray, basis: Scalings) -> Frame:
    """The frame of D = diag(d_i^2 I) by block (d shape (S, m)), G = 0."""
    slots = np.repeat(np.arange(d.shape[1]), [b.size for b in basis.structure.blocks])
    D = _as_matrix((d**2)[:, slots].astype(complex))
    return frame_from(D, np.zeros_like(D), basis)


def _normalised(D: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """D and G scaled together so that trace D = N (the bound does not change)."""
    N = D.shape[-1]
    trace = np.real(np.einsum("snn->s", D))
    factor = np.where((trace > 0) & np.isfinite(trace), N / np.where(trace > 0, trace, 1.0), 1.0)
    return D * factor[:, None, None], G * factor[:, None, None]


def _warm_start(
    M: np.ndarray,
    basis: Scalings,
    osborne: Frame,
    osborne_bound: _GramClaim,
    tol: float,
    steps: int,
    extensions: int = _EXTENSIONS,
) -> tuple[Frame, Eigen | None]:
    """Start for Newton's method: Osborne balancing, or for a long stack the solution on every
    ``_COARSE``-th matrix interpolated along it (``extensions``: the coarse solve's step
    extensions, :func:`flexsat.robust.newton.minimise_bound`'s), on the matrices where that is
    below the bound at the balancing, ``osborne_bound`` (S,: sigma_max^2 of the balanced M);
    and the eigen-decomposition at the start (None at the balancing: Newton's method forms it).

    A stack is usually a frequency response, whose optimal scalings vary smoothly from one
    matrix to the next: solving a coarse subset from the balancing start and interpolating the
    scalings along the stack gives the rest a start a step or two from their optimum (log D for
    diagonal scalings, D itself otherwise: a convex combination of positive definite matrices
    is one). Where the stack is not ordered so, the start is merely worse.
    """
    S = M.shape[0]
    if S < 4 * _COARSE:
        return osborne, None
    coarse = np.unique(np.r_[np.arange(0, S, _COARSE), S - 1])
    first = minimise_bound(
        M[coarse], basis, osborne.take(coarse), tol, steps, _KINK, extensions=extensions
    )
    D, G = _normalised(*first.frame.matrices())
    where = np.arange(S)
    if basis.diagonal:
        d = np.real(np.einsum("snn->sn", D))
        g = np.real(np.einsum("snn->sn", G)) / d[:, :1]
        y = np.concatenate([np.log(d / d[:, :1]), g], axis=1)
        full = np.stack([np.interp(where, coarse, y[:, k]) for k in range(y.shape[1])], axis=1)
        N = M.shape[-1]
        warm = frame_from(
            _as_matrix(np.exp(full[:, :N]).astype(complex)), _as_matrix(full[:, N:] + 0j), basis
        )
    else:

        def along(X: np.ndarray) -> np.ndarray:
            flat = X.reshape(len(coarse), -1)
            parts = [np.interp(where, coarse, flat[:, k].real) for k in range(flat.shape[1])]
            parts_i = [np.interp(where, coarse, flat[:, k].imag) for k in range(flat.shape[1])]
            return (np.stack(parts, 1) + 1j * np.stack(parts_i, 1)).reshape(S, *X.shape[1:])

        warm = frame_from(along(D), along(G), basis)
    # where the interpolation is worse than the balancing itself (across a resonance the
    # scalings do not vary smoothly), the balancing is the start: from the interpolated one
    # Newton's method can stall at a kink far above the optimum (eosat's robust-performance
    # stack, N = 21 with three repeated real scalars: 0.171450 at its peak against AB13MD's
    # 0.171254, and 0.110 against 0.0875 below it; from the balancing 0.171252 and 0.0839)
    with np.errstate(all="ignore"):
        eig = evaluate(M, warm)
        top = eig.lam[:, -1]
        # (the balancing's bound formed only where the interpolated one is above its floor)
        doubt = np.flatnonzero(~(top <= osborne_bound.floor()))
        rows = doubt[~(top[doubt] <= osborne_bound[doubt])]
        if rows.size:
            warm.put(rows, osborne.take(rows))
            eig.put(rows, evaluate(M[rows], osborne.take(rows)))
    return warm, eig


def _composed(at: Frame, D: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scalings D, G found for the balanced matrices L M L^-1 of frame ``at``, in M's
    coordinates: L^H D L and L^H G L."""
    L = _as_matrix(at.L)
    LH = np.conj(np.swapaxes(L, -1, -2))
    return _normalised(LH @ D @ L, LH @ G @ L)


def _certify(M: np.ndarray, D: np.ndarray, G: np.ndarray, claimed: np.ndarray) -> np.ndarray:
    """The bound on mu^2 that scalings D, G prove for M (S, N, N), near the value ``claimed``.

    The certificate is the LMI t D - A >= 0, A = M^H D M + j (G M - M^H G). It is checked in
    M's own coordinates, where it is well conditioned even when D spans many decades (at an
    optimum approached in the limit D -> 0 on a block, with G finite): F = t D - A is
    equilibrated by its diagonal, S F S with S = diag(F_ii)^-1/2, and passes when its smallest
    eigenvalue exceeds a bound on the rounding error of forming F (elementwise, from |M|, |D|
    and |G|) and of the eigenvalue itself. The smallest t = claimed (1 + m) + m _FLOOR that
    passes, m in _MARGINS, is returned; inf where none does (the candidate proves nothing).
    """
    S, N, _ = M.shape
    MH = np.conj(np.swapaxes(M, -1, -2))
    A = MH @ D @ M + 1j * (G @ M - MH @ G)
    A = hermitian(A)
    aM, aD, aG = np.abs(M), np.abs(D), np.abs(G)
    size = np.swapaxes(aM, -1, -2) @ aD @ aM + 2 * (aG @ aM + np.swapaxes(aM, -1, -2) @ aG)
    gamma = 4 * (N + 2) * np.finfo(float).eps
    base = np.maximum(claimed, 0.0)
    out = np.full(S, np.inf)
    todo = np.flatnonzero(np.isfinite(base) & np.isfinite(A).all(axis=(1, 2)))
    # D itself must be positive definite, beyond its rounding (equilibrated by its diagonal)
    d = np.real(np.einsum("sii->si", D[todo]))
    definite = (d > 0).all(axis=1)
    scale = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    De = scale[:, :, None] * D[todo] * scale[:, None, :]
    dense = np.flatnonzero(definite & (np.abs(De - np.eye(N) * De) > 0).any(axis=(1, 2)))
    if dense.size:
        smallest = np.linalg.eigvalsh(hermitian(De[dense]))
        definite[dense] = smallest[:, 0] > gamma * N
    todo = todo[definite]

    def check(todo: np.ndarray, base: np.ndarray) -> np.ndarray:
        """The rows of ``todo`` that pass at no margin from ``base``."""
        for margin in _MARGINS:
            if todo.size == 0:
                break
            t = base[todo] * (1 + margin) + margin * _FLOOR
            F = t[:, None, None] * D[todo] - A[todo]
            diagonal = np.real(np.einsum("sii->si", F))
            positive = (diagonal > 0).all(axis=1)
            scale = 1.0 / np.sqrt(np.where(diagonal > 0, diagonal, 1.0))
            Fs = scale[:, :, None] * F * scale[:, None, :]
            error = (
                scale[:, :, None] * (t[:, None, None] * aD[todo] + size[todo]) * scale[:, None, :]
            )
            allowance = gamma * (vector_norm(error, (1, 2)) + vector_norm(Fs, (1, 2)))
            smallest = np.linalg.eigvalsh(np.where(positive[:, None, None], Fs, np.eye(N)))[:, 0]
            passed = positive & (smallest >= allowance)
            out[todo[passed]] = t[passed]
            todo = todo[~passed]
        return todo

    todo = check(todo, base)
    if todo.size:
        # a claim that no margin proves (a solver's bound computed in ill-conditioned
        # coordinates can be far off, even below a valid lower bound): the scalings' own
        # bound, the pencil's largest eigenvalue in M's coordinates, D equilibrated
        d = np.real(np.einsum("sii->si", D[todo]))
        e = 1.0 / np.sqrt(d)
        De = e[:, :, None] * D[todo] * e[:, None, :]
        Ae = e[:, :, None] * A[todo] * e[:, None, :]
        w, U = np.linalg.eigh(hermitian(De))
        ok = w[:, 0] > gamma * N
        T = U / np.sqrt(np.where(ok[:, None], w, 1.0))[:, None, :]
        C = np.conj(np.swapaxes(T, 1, 2)) @ Ae @ T
        C = hermitian(C)
        ok &= np.isfinite(C).all(axis=(1, 2))
        top = np.linalg.eigvalsh(np.where(ok[:, None, None], C, np.eye(N)))[:, -1]
        again = np.full(S, np.inf)
        again[todo] = np.where(ok, np.maximum(top, 0.0), np.inf)
        check(todo[ok & (again[todo] > base[todo])], again)
    return out


def _best_certified(
    M: np.ndarray, candidates: list[tuple[np.ndarray, np.ndarray, np.ndarray | _GramClaim]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The smallest bound among the candidates (D, G, the bound on mu^2 their solver claims),
    each re-checked against its own certificate (:func:`_certify`). Returns upper (S,), D, G
    (S, N, N).

    A certified value is never below its claim, so the candidates are checked in the order of
    their claims, each row until no unchecked claim is below its best certified value: usually
    one check per row. The smallest certified value does not depend on that order (a candidate
    skipped has a claim, hence a certified value, at or above the best), so the lazy claims
    (:class:`_GramClaim`) are checked after the others, and formed only on the rows where
    their floor is below the best certified value by then.
    """
    S = M.shape[0]
    best = np.full(S, np.inf)
    which = np.zeros(S, dtype=int)
    every = np.arange(S)

    def check(indices: list[int], claims: np.ndarray) -> None:
        """Certify the candidates ``indices`` (their claims (len(indices), S), inf where not
        to be checked) in the order of their claims, row by row, into best and which."""
        order = np.argsort(claims, axis=0, kind="stable")
        # the Hermitian parts: the certificate is checked with them (A's Hermitian part is the
        # one of G's Hermitian part), and they are what is returned (a solver's G may carry
        # rounding); formed on the rows checked and returned only (entry by entry, the same
        # numbers)
        for rank in range(len(indices)):
            pick = order[rank]
            claim = claims[pick, every]
            rows = np.flatnonzero(np.isfinite(claim) & (claim < best))
            if rows.size == 0:
                break
            for k in np.unique(pick[rows]):
                r = rows[pick[rows] == k]
                c = indices[k]
                D, G, _ = candidates[c]
                value = _certify(M[r], hermitian(D[r]), hermitian(G[r]), claim[r])
                take = value < best[r]
                best[r[take]], which[r[take]] = value[take], c

    # a claim below zero (the LMI holds with room at t = 0) proves mu = 0 if it certifies
    def usable(c: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(c), np.maximum(c, 0.0), np.inf)

    lazy = [i for i, (_, _, c) in enumerate(candidates) if isinstance(c, _GramClaim)]
    eager = [i for i in range(len(candidates)) if i not in lazy]
    if eager:
        check(eager, np.array([usable(candidates[i][2]) for i in eager]))
    if lazy:
        claims = np.full((len(lazy), S), np.inf)
        for k, i in enumerate(lazy):
            claim = candidates[i][2]
            with np.errstate(invalid="ignore"):
                rows = np.flatnonzero(~(claim.floor() >= best))
            claims[k, rows] = usable(claim[rows])
        check(lazy, claims)
    best_D, best_G = np.zeros_like(M), np.zeros_like(M)
    for c, (D, G, _) in enumerate(candidates):
        rows = np.flatnonzero(which == c)
        if rows.size:
            best_D[rows], best_G[rows] = hermitian(D[rows]), hermitian(G[rows])
    return np.sqrt(np.maximum(best, 0.0)), best_D, best_G


def _lower_from_newton(
    M: np.ndarray,
    basis: Scalings,
    frame: Frame,
    upper: np.ndarray,
    tol: float,
    eig: Eigen | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower bound and perturbation read off the bound's top eigenvector and, where a gap is
    left, off the best combination of the top pair (:func:`_meet`); and that vector (S, N), a
    start for the power iteration. ``eig`` is the eigen-decomposition at ``frame`` if known."""
    S, N, _ = M.shape
    pair, eig = top_pair(M, frame, eig)
    vector = pair[:, :, -1].copy()
    if not any(b.kind != "real" for b in basis.structure.blocks):
        # no complex block to close the loop with: the power iteration alone
        return np.zeros(S), np.zeros_like(M), vector
    lower, delta = _meet(M, basis.structure, vector, upper)
    hard = np.flatnonzero(upper - lower > tol * upper)
    if hard.size and N >= 2:
        combination = pair_combination(eig.take(hard), basis, frame.take(hard))
        vector[hard] = combination
        # the second vector of the pair and the combination in one call (each row's closing
        # is its own: the same bounds as two calls, without the second call's fixed cost)
        n = hard.size
        met, met_delta = _meet(
            np.concatenate([M[hard], M[hard]]),
            basis.structure,
            np.concatenate([pair[hard, :, -2], combination]),
            np.concatenate([upper[hard], upper[hard]]),
        )
        for part in (slice(0, n), slice(n, 2 * n)):
            gain = met[part] > lower[hard]
            lower[hard[gain]], delta[hard[gain]] = met[part][gain], met_delta[part][gain]
    return lower, delta, vector


def _power_iteration(
    M: np.ndarray,
    structure: BlockStructure,
    d: np.ndarray,
    restarts: int,
    seed: int = 0,
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`flexsat.robust.lower.lower_bound` on a stack, made safe: the rows on which it
    breaks down (a singular solve on a defective matrix) get the valid bound 0, the others keep
    theirs, and non-finite results count as 0."""
    S = M.shape[0]
    try:
        with np.errstate(all="ignore"):
            low, delta, fixed = lower_bound(M, structure, d, restarts, seed=seed, start=start)
    except np.linalg.LinAlgError:
        if S == 1:
            return np.zeros(1), np.zeros_like(M), np.ones_like(d)
        half = S // 2
        parts = [
            _power_iteration(
                M[rows], structure, d[rows], restarts, seed, None if start is None else start[rows]
            )
            for rows in (slice(0, half), slice(half, S))
        ]
        low, delta, fixed = (np.concatenate(x) for x in zip(*parts, strict=True))
    ok = np.isfinite(low) & (low >= 0) & np.isfinite(delta).all(axis=(1, 2))
    return np.where(ok, low, 0.0), np.where(ok[:, None, None], delta, 0), fixed


def _split(structure: BlockStructure) -> BlockStructure:
    """The structure with every repeated scalar of multiplicity r as r scalars of its kind
    (full blocks kept): its block scalings are the diagonal scalings of the slots, one per
    scalar."""
    blocks: list[Block] = []
    for b in structure.blocks:
        if b.repeated:
            blocks += [Block(b.kind, 1, 1, b.start + k) for k in range(b.size)]
        else:
            blocks.append(b)
    return BlockStructure(tuple(blocks), structure.n_out, structure.n_in, structure.size)


def _osborne(M: np.ndarray, structure: BlockStructure, sweeps: int = 12) -> np.ndarray:
    """Osborne balancing by block: d (S, m) reducing ||diag(d) M diag(d)^-1||_F."""
    P = structure.membership()
    W = np.abs(M) ** 2
    B = np.einsum("ik,skl,jl->sij", P, W, P)  # squared Frobenius norms of the block pairs
    m = P.shape[0]
    off = 1.0 - np.eye(m)
    logd = np.zeros((M.shape[0], m))
    # only block i's row and column of the weights exp(2 (logd_i - logd_j)), written with the
    # strides of the full (S, m, m) array's, so that the sums are its row's and column's to the
    # last bit
    B_row = [B[:, i, :] * off[i] for i in range(m)]
    B_col = [B[:, :, i] * off[:, i] for i in range(m)]
    weights = np.empty((M.shape[0], m, m))
    for _ in range(sweeps):
        for i in range(m):
            along, across = weights[:, i, :], weights[:, :, i]
            np.exp(2 * (logd[:, i, None] - logd), out=along)
            row = np.einsum("sj,sj->s", B_row[i], along)
            np.exp(2 * (logd - logd[:, i, None]), out=across)
            col = np.einsum("sj,sj->s", B_col[i], across)
            ok = (row > _TINY) & (col > _TINY)
            logd[:, i] += np.where(
                ok, 0.25 * np.log(np.where(ok, col / np.where(ok, row, 1), 1)), 0.0
            )
        logd -= logd.mean(axis=1, keepdims=True)
        # scalings beyond e^+-6 only chase blocks that M does not couple
        np.clip(logd, -6, 6, out=logd)
    return np.exp(logd)


def _meet(
    M: np.ndarray, structure: BlockStructure, v: np.ndarray, beta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The lower bound of the perturbation read off the bound's top eigenvector v (S, N).

    At the optimum, with a = M v, stationarity in D gives |a_i| = beta |v_i| on every block
    whose scaling is interior, and |a_i| >= beta |v_i| where it has gone to zero (the block
    does not limit the bound); stationarity in G makes a_i^H v_i real on real blocks. So Delta
    with Delta a = v block by block, of norm 1 / beta, makes I - M Delta singular. Built from
    an approximate v, Delta is made exact: the real blocks are fixed at their least-squares
    values (at most 1 / beta) and the complex ones close the remaining loop as Q_c / mu, mu
    the eigenvalue of that loop nearest beta (inverse iteration from a). Returns the exact
    lower bound 1 / sigma_max(Delta) (0 where the loop does not close) and Delta (S, N, N).
    """
    with np.errstate(all="ignore"):
        return _meet_exact(M, structure, np.where(np.isfinite(v), v, 0.0), beta)


def _meet_exact(
    M: np.ndarray, structure: BlockStructure, v: np.ndarray, beta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The body of :func:`_meet` (rows that break down give 0)."""
    S, N, _ = M.shape
    a = np.einsum("sij,sj->si", M, v)
    usable = np.isfinite(beta) & (beta > 0)
    safe_beta = np.where(usable, beta, 1.0)
    # Q: beta times the block-wise least-squares solution of Q_i a_i = v_i, norms at most 1
    Q = np.zeros((S, N, N), complex)
    norms = []
    for blk in structure.blocks:
        sl = blk.slots
        aa = np.maximum((np.abs(a[:, sl]) ** 2).sum(axis=1), _TINY)
        av = (np.conj(a[:, sl]) * v[:, sl]).sum(axis=1) * safe_beta / aa
        if blk.kind == "full":
            size = vector_norm(v[:, sl], 1) * safe_beta / np.sqrt(aa)
            outer = v[:, sl, None] * np.conj(a[:, None, sl])
            Q[:, sl, sl] = outer * (safe_beta / aa / np.maximum(size, 1.0))[:, None, None]
        else:
            value = np.real(av) if blk.kind == "real" else av
            size = np.abs(value)
            value = np.where(size > 1, value / np.maximum(size, _TINY), value)
            Q[:, sl, sl] = value[:, None, None] * np.eye(blk.size)
        norms.append(np.minimum(size, 1.0))
    norms = np.array(norms).T  # (S, m)
    owner_real = np.concatenate([np.full(b.size, b.kind == "real") for b in structure.blocks])
    block_real = np.array([b.kind == "real" for b in structure.blocks])
    r, c = np.flatnonzero(owner_real), np.flatnonzero(~owner_real)
    Qc = Q[:, c[:, None], c[None, :]]
    if r.size:
        Dr = Q[:, r[:, None], r[None, :]] / safe_beta[:, None, None]
        F = np.eye(r.size) - M[:, r[:, None], r[None, :]] @ Dr
        closable = np.abs(np.linalg.det(F)) > 1e-10
        F[~closable] = np.eye(r.size)
        loop = M[:, c[:, None], c[None, :]] + M[:, c[:, None], r[None, :]] @ Dr @ np.linalg.solve(
            F, M[:, r[:, None], c[None, :]]
        )
    else:
        loop, closable = M, np.ones(S, dtype=bool)
    mu_c, ok = _eigenvalue_near(loop @ Qc, a[:, c], safe_beta)
    ok &= closable & (np.abs(mu_c) > 0)
    safe_mu = np.where(ok, mu_c, 1.0)
    delta = np.zeros((S, N, N), complex)
    delta[:, c[:, None], c[None, :]] = Qc / safe_mu[:, None, None]
    # sigma_max(Delta): the largest block norm (real blocks / beta, complex ones / |mu|)
    size = np.where(block_real, norms / safe_beta[:, None], norms / np.abs(safe_mu)[:, None])
    if r.size:
        delta[:, r[:, None], r[None, :]] = Dr
    largest = size.max(axis=1)
    ok &= usable & np.isfinite(largest) & (largest > 0) & np.isfinite(delta).all(axis=(1, 2))
    delta[~ok] = 0
    return np.where(ok, 1.0 / np.maximum(largest, _TINY), 0.0), delta


def _eigenvalue_near(
    L: np.ndarray, z: np.ndarray, shift: np.ndarray, iterations: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """The eigenvalue of L (S, n, n) nearest ``shift`` (S,), by inverse iteration from z (S, n).

    Returns the eigenvalue (S,) and where it converged (residual below 1e-10 of its modulus).
    """
    n = L.shape[-1]
    z = z / np.maximum(vector_norm(z, 1)[:, None], _TINY)
    shifted = L - (shift * (1 + 1e-9))[:, None, None] * np.eye(n)
    try:
        for _ in range(iterations):
            z = np.linalg.solve(shifted, z[:, :, None])[:, :, 0]
            z /= np.maximum(vector_norm(z, 1)[:, None], _TINY)
    except np.linalg.LinAlgError:  # an exactly singular shift: the eigenvalue is the shift
        ev = np.linalg.eigvals(L)
        near = ev[np.arange(len(ev)), np.abs(ev - shift[:, None]).argmin(axis=1)]
        return near, np.isfinite(near)
    Lz = np.einsum("sij,sj->si", L, z)
    value = (np.conj(z) * Lz).sum(axis=1)
    residual = vector_norm(Lz - value[:, None] * z, 1)
    return value, np.isfinite(value) & (residual <= 1e-10 * np.abs(value))
