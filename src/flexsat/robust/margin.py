"""Robust stability margin of an uncertain LTI loop, with certified bounds (like MATLAB's robstab).

The loop is an LFT: a stable ``control.StateSpace`` M(s) whose first outputs z feed a
normalised uncertainty Delta = blockdiag(delta_1 I_r1, ..., complex blocks) (MATLAB mussv's block
convention, :mod:`flexsat.robust.blocks`) driving its first inputs w = Delta z. The margin is
the size of the smallest destabilising perturbation,

    margin = min { sigma_max(Delta) : Delta in the structure, the loop closed by Delta has a
             pole on the imaginary axis (or is ill-posed) } = 1 / sup_omega mu(M(j omega)),

for omega over [0, inf] (or the limits given). :func:`robust_stability_margin` returns bounds
[lower, upper] on it:

- **upper**: the size of a destabilising perturbation that was found and verified: closing
  the loop with it puts a pole on j omega_c. Candidates are the exact perturbations of the mu
  lower bound on the frequency grid (:mod:`flexsat.robust.lower`), refined by golden-section
  search in frequency around the largest ones, and, with real blocks, the smallest real
  perturbation along rays of the real parameters that moves a closed-loop pole onto the
  imaginary axis, found by bisection on the spectral abscissa and refined by projected
  gradient steps on the ray's direction (this finds the critical frequency of purely real
  problems, where mu is discontinuous in frequency and a grid misses the peak).
- **lower**: 1 / beta with beta an upper bound on mu at *every* frequency of the range, not
  only on the grid. Each D-G certificate (D, G) of the grid (from :func:`flexsat.robust.mu`,
  D regularised and the bound it proves recomputed here; each point's bound also tried with
  the certificates of the points next to it in frequency, the smaller kept) proves
  M^H D M + j (G M - M^H G) - beta^2 D <= 0 on a set of whole frequency intervals, found
  exactly: the frequencies where this frequency-dependent Hermitian matrix becomes singular
  are the imaginary-axis eigenvalues of a Hamiltonian-type matrix built from the state-space
  data and (D, G, beta) (the KYP argument behind Boyd-Balakrishnan's H-infinity norm
  algorithm), and the sign between them is tested at interior points. Frequencies are added in
  the gaps the certificates leave (and beta raised to what is found there) until the intervals
  cover the whole range, infinity included. This is the guarantee: no frequency is trusted to
  a grid. For two real parameters (of any repetition), where the D-G bound can be far above
  mu, the square of parameters just below the destabilising perturbation's size is proved
  free of destabilising values over whole frequency intervals instead
  (:mod:`flexsat.robust.paircert`), and the lower bound is then its size.

General code: nothing here knows where the loop comes from.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg

from flexsat.robust.blocks import BlockStructure, block_structure
from flexsat.robust.crossings import real_scalar_crossings
from flexsat.robust.lft import closed_loop_matrix
from flexsat.robust.lower import exact_lower_bound
from flexsat.robust.mu import MuBounds, mu
from flexsat.robust.paircert import certify_pair_margin
from flexsat.robust.realpair import MAX_SIZE as _PAIR_MAX_SIZE
from flexsat.robust.scalings import hermitian
from flexsat.robust.sweep import neighbour_polish

__all__ = ["MarginError", "StabilityMargin", "robust_stability_margin"]

_TINY = 1e-300
# relative distance from the imaginary axis below which an eigenvalue of the Hamiltonian-type
# matrix counts as a crossing frequency: a spurious crossing only splits an interval (harmless),
# a missed one could merge two (the interior tests below guard against that too)
_AXIS = 1e-6
# interior test points per interval between crossings, as fractions of its log-width
_TESTS = (0.25, 0.5, 0.75)
# a certificate's D is lifted to at least this fraction of its largest eigenvalue
_REGULARISE = 1e-13
# rays of real parameters refined by projected gradient steps
_DESCENTS = 4


class MarginError(ValueError):
    """The loop cannot be analysed (nominally unstable, wrong channels, not continuous-time)."""


@dataclass(frozen=True)
class StabilityMargin:
    """Robust stability margin of an uncertain loop, with certified bounds.

    Attributes
    ----------
    margin_bounds : (float, float)
        [lower, upper] on the stability margin, the size (largest singular value) of the
        smallest destabilising normalised perturbation; 1 / (peak of mu). The loop is stable
        for every perturbation in the structure of size below ``lower`` (guaranteed over the
        whole frequency range), and ``perturbation`` of size ``upper`` destabilises it. upper is
        inf only when no destabilising perturbation was found (``destabilised`` False); both
        are inf when mu is 0 at every frequency.
    critical_frequency : float
        Frequency of the destabilising perturbation, rad/s (0 for a real pole crossing, inf
        for a loss of well-posedness); nan when none was found.
    real_parameters : ndarray, shape (n_real,)
        The destabilising values delta_i of the real blocks, in block order (normalised:
        1 is the edge of the uncertainty range).
    complex_blocks : tuple of ndarray
        The complex blocks of the destabilising perturbation in block order (a repeated scalar
        as its r x r matrix delta I, a full block as its rows x cols matrix).
    perturbation : ndarray, shape (n_in, n_out)
        The whole destabilising Delta (zero when none was found).
    pole : complex
        The pole of the loop closed by ``perturbation`` nearest j omega_c, rad/s (inf when
        the critical frequency is infinite: I - D Delta is singular there).
    pole_distance : float
        |pole - j omega_c|, rad/s (for an infinite critical frequency: the smallest singular
        value of I - D Delta, which is zero to rounding).
    destabilised : bool
        Whether a destabilising perturbation was found.
    omega : ndarray, shape (n,)
        The finite frequencies analysed, rad/s, sorted (the grid and the points added where the
        certificates left gaps).
    mu_upper, mu_lower : ndarray, shape (n,)
        Bounds on mu at ``omega``: the upper one as proved by its D-G certificate, the lower
        one attained by an exact perturbation.
    mu_peak_bound : float
        Upper bound on mu at every frequency of ``omega_limits`` (1 / margin_bounds[0]).
    omega_limits : (float, float)
        The frequency range covered, rad/s.
    structure : BlockStructure
        The block structure.
    """

    margin_bounds: tuple[float, float]
    critical_frequency: float
    real_parameters: np.ndarray
    complex_blocks: tuple[np.ndarray, ...]
    perturbation: np.ndarray
    pole: complex
    pole_distance: float
    destabilised: bool
    omega: np.ndarray
    mu_upper: np.ndarray
    mu_lower: np.ndarray
    mu_peak_bound: float
    omega_limits: tuple[float, float]
    structure: BlockStructure

    @property
    def gap(self) -> float:
        """Relative gap (upper - lower) / upper of the margin bounds (0 when both are inf)."""
        lower, upper = self.margin_bounds
        if np.isinf(upper):
            return 0.0 if np.isinf(lower) else 1.0
        return (upper - lower) / upper

    def plot(self, ax=None) -> control.ControlPlot:
        """mu bounds against frequency, the certified peak bound and the critical point.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; a new figure (no pyplot) when omitted.

        Returns
        -------
        control.ControlPlot
            ``lines`` (upper, lower, peak bound, critical point), ``axes``, ``figure``.
        """
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure(figsize=(7, 4), layout="constrained").add_subplot()
        positive = self.omega > 0
        w = self.omega[positive]
        upper = ax.semilogx(w, self.mu_upper[positive], color="C0", label="mu upper bound")
        lower = ax.semilogx(
            w, self.mu_lower[positive], color="C0", linestyle="--", label="mu lower bound"
        )
        peak = ax.axhline(
            self.mu_peak_bound,
            color="C3",
            linewidth=0.8,
            label=f"certified peak bound (margin >= {self.margin_bounds[0]:.4g})",
        )
        lines = [upper[0], lower[0], peak]
        wc = self.critical_frequency
        if self.destabilised and np.isfinite(wc) and wc > 0:
            point = ax.plot(
                [wc],
                [1 / self.margin_bounds[1]],
                "o",
                color="C3",
                label=f"destabilising, {wc:.4g} rad/s (margin <= {self.margin_bounds[1]:.4g})",
            )
            lines.append(point[0])
        ax.set_xlabel("frequency (rad/s)")
        ax.set_ylabel("mu")
        legend = ax.legend(loc="best", fontsize="small")
        return control.ControlPlot(
            np.array(lines, dtype=object), np.array([[ax]]), ax.figure, legend
        )


def robust_stability_margin(
    system: control.StateSpace,
    blocks: Sequence[Sequence[int]] | np.ndarray,
    *,
    omega_limits: tuple[float, float] | None = None,
    omega: np.ndarray | Sequence[float] | None = None,
    rtol: float = 1e-3,
    scalings: str = "full",
    max_rounds: int = 60,
) -> StabilityMargin:
    """Robust stability margin of an uncertain loop, with certified bounds and the smallest
    destabilising perturbation found.

    Parameters
    ----------
    system : control.StateSpace
        M(s), continuous-time and stable: its first ``sum c`` outputs feed the uncertainty,
        its first ``sum r`` inputs are driven by it (further channels are ignored).
    blocks : array_like of int, shape (m, 2)
        Block structure, mussv's convention: ``[-r, 0]`` a repeated real scalar delta I_r,
        ``[r, 0]`` a repeated complex scalar, ``[r, c]`` a full complex r x c block; each
        normalised (|delta| <= 1 is the uncertainty modelled).
    omega_limits : (float, float), optional
        Frequency range to cover, rad/s, 0 <= low < high <= inf; default [0, inf].
    omega : array_like, optional
        Starting frequency grid, rad/s (default: around the poles of ``system``); points
        outside the limits are dropped.
    rtol : float, optional
        Relative slack of the certified peak bound over the largest pointwise bound: smaller
        is tighter (the lower margin bound rises to 1 / peak upper bound) but needs more
        frequencies to cover the range.
    scalings : {"full", "diagonal"}, optional
        Scalings of repeated scalar blocks in the mu upper bound (see :func:`mu`).
    max_rounds : int, optional
        Limit on rounds of frequencies added in the certificates' gaps; if gaps remain after
        them, the peak bound is raised until they close.

    Returns
    -------
    StabilityMargin

    Raises
    ------
    MarginError
        When the system is not continuous-time, its channels do not fit the blocks, or the
        nominal loop is not asymptotically stable (the margin is then 0: the nominal loop
        itself is unstable).
    BlockStructureError
        When the block structure is malformed.

    Examples
    --------
    A mass-spring-damper x'' + c x' + x = 0 whose damping c = 1 + delta is uncertain by
    +-100 % (MATLAB's "Getting Reliable Estimates of Robustness Margins"): pulling delta out,
    w = delta z with z = x' and x'' = -x' - x - w, so M(s) = -s / (s^2 + s + 1). It loses
    stability at delta = -1 (no damping), at 1 rad/s, so the margin is 1 (the upper end of
    the bounds, the size of the destabilising delta = -1 found, is 1 to rounding: a few ulps
    either side):

    >>> import control
    >>> from flexsat.robust import robust_stability_margin
    >>> M = control.ss([[0.0, 1.0], [-1.0, -1.0]], [[0.0], [-1.0]], [[0.0, 1.0]], [[0.0]])
    >>> result = robust_stability_margin(M, [[-1, 0]])
    >>> lower, upper = result.margin_bounds
    >>> bool(lower <= 1.0 <= upper + 1e-12 and result.gap < 1e-2)
    True
    >>> round(result.critical_frequency, 6), round(float(result.real_parameters[0]), 6)
    (1.0, -1.0)
    """
    if not 0 < rtol < 1:
        raise ValueError(f"rtol = {rtol!r}: must be in (0, 1)")
    if not isinstance(system, control.StateSpace):
        raise MarginError(f"system must be a control.StateSpace, got {type(system).__name__}")
    if system.dt not in (0, None):
        raise MarginError(f"system must be continuous-time (dt = 0), got dt = {system.dt!r}")
    loop = _Loop(system, blocks)
    low, high = (0.0, np.inf) if omega_limits is None else map(float, omega_limits)
    if not (0 <= low < high) or np.isnan(high):
        raise ValueError(f"omega_limits = {omega_limits!r}: need 0 <= low < high <= inf")
    sweep = _Sweep(loop, rtol, scalings)
    sweep.add(_grid(loop, low, high, omega))
    if sweep.gain == 0 and sweep.omega.size > loop.A.shape[0] + 1:
        # M vanishes at more points than its numerators' degree: M = 0, nothing destabilises
        return _result(loop, sweep, 0.0, None, (low, high))
    # the destabilising perturbation first: its frequency (where mu can jump, for real
    # parameters) joins the grid, so that the certificates are sought at the right level
    best = _destabilise(loop, sweep, sweep.floor(), low, high)
    if best is not None:
        sweep.add(np.array([best.omega]))
    beta = _one_real_scalar_peak(loop, best) if (low, high) == (0.0, np.inf) else None
    if beta is None:
        beta = sweep.cover(low, high, max_rounds)
    certified = np.inf if beta == 0 else 1 / beta
    again = _destabilise(loop, sweep, certified, low, high)
    if again is not None and (best is None or again.size < best.size):
        best = again
    if best is not None and best.size < (1 - 1e-9) * certified:
        raise RuntimeError(
            f"internal inconsistency: a destabilising perturbation of size {best.size:.10g} "
            f"below the certified margin {certified:.10g} (please report)"
        )
    raised = _pair_certificate(loop, sweep, best, beta, rtol, (low, high))
    if raised is not None:
        beta = raised
    return _result(loop, sweep, beta, best, (low, high))


def _pair_certificate(
    loop: _Loop,
    sweep: _Sweep,
    best: _Destabiliser | None,
    beta: float,
    rtol: float,
    limits: tuple[float, float],
) -> float | None:
    """For two real parameters (of any repetition) where the D-G certificates leave a gap: a
    lower peak bound 1 / k, k just below the destabilising perturbation's size (1 - rtol, then
    1 - 10 rtol, 1 - 100 rtol of it), proved by :func:`flexsat.robust.paircert.
    certify_pair_margin` free of zeros at every frequency of the range; the grid's bounds
    become mu's exact ones there. None where it does not apply or nothing is proved."""
    blocks = loop.structure.blocks
    if (
        best is None
        or not loop.modal
        or len(blocks) != 2
        or any(b.kind != "real" for b in blocks)
        or loop.structure.size > _PAIR_MAX_SIZE
    ):
        return None
    certified = np.inf if beta == 0 else 1 / beta
    if best.size <= certified * (1 + 2 * rtol):
        return None
    residues = np.einsum("ik,kj->kij", loop.Cf, loop.Bf)
    sizes = (blocks[0].size, blocks[1].size)
    for fraction in (rtol, 10 * rtol, 100 * rtol):
        size = best.size * (1 - fraction)
        if size <= certified:
            return None
        proof = certify_pair_margin(loop.Af, residues, loop.Dp, sizes, size, limits, sweep.omega)
        if proof.proved:
            exact = mu(sweep.M, loop.blocks)
            sweep.upper = np.minimum(sweep.upper, exact.upper)
            sweep.lower = np.minimum(np.maximum(sweep.lower, exact.lower), sweep.upper)
            return 1 / size
    return None


# ---------------------------------------------------------------------------------------------
# The loop in the square layout of the structure


class _Loop:
    """M(s) = C (sI - A)^-1 B + D in the structure's square layout, checked stable.

    Frequency-domain work (responses, the certificates' Hamiltonian-type matrices) uses a
    realisation (Af, Bf, Cf) chosen for its conditioning: modal coordinates with each mode's
    input and output vectors scaled to equal norms where A is diagonalisable, else A
    balanced by a diagonal similarity. Closing the loop uses the system's own (A, B, C).
    """

    def __init__(self, system: control.StateSpace, blocks) -> None:
        n_out_total, n_in_total = system.noutputs, system.ninputs
        structure = block_structure(blocks)
        self.blocks = blocks
        if structure.n_out > n_out_total or structure.n_in > n_in_total:
            raise MarginError(
                f"blocks {np.asarray(blocks).tolist()!r} need {structure.n_out} outputs and "
                f"{structure.n_in} inputs, the system has {n_out_total} and {n_in_total}"
            )
        A = np.asarray(system.A, dtype=float)
        B = np.asarray(system.B, dtype=float)[:, : structure.n_in]
        C = np.asarray(system.C, dtype=float)[: structure.n_out]
        D = np.asarray(system.D, dtype=float)[: structure.n_out, : structure.n_in]
        poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
        if poles.size and np.max(poles.real) >= 0:
            worst = poles[np.argmax(poles.real)]
            raise MarginError(
                f"the nominal loop is not asymptotically stable (pole {worst:.6g}): the robust "
                "stability margin is 0"
            )
        N, n = structure.size, A.shape[0]
        rows, cols = structure.row_slots(), structure.col_slots()
        self.Cp = np.zeros((N, n))
        self.Cp[rows] = C
        self.Bp = np.zeros((n, N))
        self.Bp[:, cols] = B
        self.Dp = np.zeros((N, N))
        self.Dp[np.ix_(rows, cols)] = D
        self.A, self.poles, self.structure = A, poles, structure
        self.system = system
        self.Af, self.Bf, self.Cf, self.modal = _realisation(A, self.Bp, self.Cp)

    def response(self, omega: np.ndarray) -> np.ndarray:
        """M(j omega) (len, N, N) in the square layout; omega = inf gives D."""
        omega = np.asarray(omega, dtype=float)
        out = np.empty((omega.size, *self.Dp.shape), complex)
        finite = np.isfinite(omega)
        out[~finite] = self.Dp
        w = omega[finite]
        if w.size and self.Af.size:
            if self.modal:
                resolvent = 1.0 / (1j * w[:, None] - self.Af[None, :])
                out[finite] = np.einsum("ik,fk,kj->fij", self.Cf, resolvent, self.Bf) + self.Dp
            else:
                pencil = 1j * w[:, None, None] * np.eye(self.Af.shape[0]) - self.Af
                out[finite] = self.Cf @ np.linalg.solve(pencil, self.Bf) + self.Dp
        elif w.size:
            out[finite] = self.Dp
        return out


def _realisation(
    A: np.ndarray, B: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """A well-conditioned realisation of C (sI - A)^-1 B: modal (Af the eigenvalues, each
    mode's B row and C column scaled to equal norms) where the eigenvectors are well enough
    conditioned, else A balanced by a diagonal similarity. Returns Af, Bf, Cf, modal."""
    if A.size == 0:
        return A, B, C, False
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e10:
        Bm, Cm = np.linalg.solve(V, B), C @ V
        b, c = np.linalg.norm(Bm, axis=1), np.linalg.norm(Cm, axis=0)
        scale = np.where((b > 0) & (c > 0), np.sqrt(c / np.where(b > 0, b, 1.0)), 1.0)
        return lam, Bm * scale[:, None], Cm / scale[None, :], True
    Ab, (d, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return Ab, B / d[:, None], C * d[None, :], False


def _grid(loop: _Loop, low: float, high: float, omega) -> np.ndarray:
    """Starting frequencies: the given ones in range, or a log grid around the poles with
    points on each lightly damped resonance, plus the limits themselves."""
    if omega is not None:
        points = np.asarray(omega, dtype=float).ravel()
        if not np.all(np.isfinite(points)) or np.any(points < 0):
            raise ValueError("omega must be finite non-negative frequencies (rad/s)")
    else:
        wn = np.abs(loop.poles)
        wn = wn[wn > 0]
        span = (wn.min() / 10, wn.max() * 10) if wn.size else (1e-2, 1e2)
        points = np.geomspace(*span, 120)
        poles = loop.poles[loop.poles.imag > 0]
        zeta = -poles.real / np.abs(poles)
        light = zeta < 0.2
        offsets = np.array([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
        around = poles.imag[light, None] * (1 + np.maximum(zeta[light, None], 1e-6) * offsets)
        points = np.concatenate([points, around.ravel()])
    points = points[(points >= low) & (points <= high)]
    return np.unique(np.concatenate([points, [low, high]]))


# ---------------------------------------------------------------------------------------------
# mu on frequencies, and the certificates' coverage of the range


class _Sweep:
    """mu bounds and D-G certificates at the frequencies analysed so far."""

    def __init__(self, loop: _Loop, rtol: float, scalings: str) -> None:
        self.loop, self.rtol, self.scalings = loop, rtol, scalings
        N = loop.structure.size
        self.omega = np.zeros(0)
        self.upper = np.zeros(0)
        self.lower = np.zeros(0)
        self.delta = np.zeros((0, N, N), complex)
        # M(j omega) and the D-G certificate of each point (see _certificates)
        self.M = np.zeros((0, N, N), complex)
        self.D = np.zeros((0, N, N), complex)
        self.G = np.zeros((0, N, N), complex)
        self.covered: list[list[tuple[float, float]]] = []
        self.level = np.zeros(0)
        self.gain = 0.0  # largest sigma_max(M(j omega)) on the grid

    def add(self, omega: np.ndarray) -> None:
        """mu at new frequencies (inf allowed), each bound re-proved by its certificate."""
        omega = np.setdiff1d(np.unique(omega), self.omega)
        if omega.size == 0:
            return
        M = self.loop.response(omega)
        structure = self.loop.structure
        unpadded = M[:, structure.row_slots()[:, None], structure.col_slots()[None, :]]
        # the D-G bound even for one repeated scalar: its certificates cover whole intervals
        bounds: MuBounds = mu(unpadded, self.loop.blocks, scalings=self.scalings, eigenvalues=False)
        D, G = _certificates(structure, bounds.D, bounds.G)
        proved = np.sqrt(np.maximum(_level_of(M, D, G), 0.0))
        delta = _square(self.loop.structure, bounds.perturbation)
        self.omega = np.concatenate([self.omega, omega])
        self.upper = np.concatenate([self.upper, proved])
        self.lower = np.concatenate([self.lower, np.minimum(bounds.lower, proved)])
        self.delta = np.concatenate([self.delta, delta])
        self.M = np.concatenate([self.M, M])
        self.D = np.concatenate([self.D, D])
        self.G = np.concatenate([self.G, G])
        self.covered += [[] for _ in omega]
        self.level = np.concatenate([self.level, np.zeros(omega.size)])
        self.gain = max(self.gain, float(np.max(np.linalg.norm(M, ord=2, axis=(1, 2)))))
        self._polish()

    def _polish(self) -> None:
        """Each point's bound with its neighbours' certificates (in frequency order) where
        they prove less there (a solve that stopped above the optimum would otherwise set the
        level; :func:`flexsat.robust.sweep.neighbour_polish`, with this module's level); a point
        whose intervals were found keeps its certificate (they were proved with it)."""
        order = np.argsort(self.omega)
        self.upper[order], self.D[order], self.G[order] = neighbour_polish(
            self.M[order],
            self.upper[order],
            self.D[order],
            self.G[order],
            prove=lambda M, D, G, claim: np.sqrt(np.maximum(_level_of(M, D, G), 0.0)),
            fixed=self.level[order] != 0,
        )
        self.lower = np.minimum(self.lower, self.upper)

    def cover(self, low: float, high: float, max_rounds: int) -> float:
        """The smallest level beta found such that the certificates prove mu <= beta on the
        whole of [low, high]; frequencies are added where they leave gaps."""
        if self.gain == 0:
            return 0.0  # M = 0 on the grid: mu is 0 wherever the certificates reach
        beta = self._level()
        rounds = 0
        while True:
            self._intervals(beta)
            gaps = _gaps(self.covered, low, high)
            if not gaps:
                return beta
            rounds += 1
            if rounds > max_rounds:
                # the gaps are where the certificates only just fail: a higher level closes them
                beta *= 1 + 10 * self.rtol
                continue
            self.add(np.array([_inside(a, b) for a, b in gaps]))
            beta = max(beta, self._level())

    def _level(self) -> float:
        """The level tried: the largest pointwise bound with the slack rtol, and at least a
        tiny fraction of the largest gain (a level of 0 proves nothing between the points)."""
        peak = float(np.max(self.upper)) if self.upper.size else 0.0
        return max(peak * (1 + self.rtol), 1e-12 * self.gain)

    def floor(self) -> float:
        """Where the search for real crossings starts before a margin is certified: mu <=
        sigma_max(M), so no perturbation below 1 / max sigma_max(M) destabilises at the grid's
        frequencies; a factor 10 leaves room for what lies between them."""
        return 0.1 / self.gain if self.gain > 0 else np.inf

    def _intervals(self, beta: float) -> None:
        """Intervals where each certificate proves mu <= beta (kept from a lower level: the
        set only grows with beta)."""
        todo = np.flatnonzero(self.level < beta)
        todo = todo[self.upper[todo] < beta]
        if todo.size == 0:
            return
        # half the slack to beta relaxes the certificate towards D = I, G = 0, which then
        # holds over a wider band of frequencies
        target = 0.5 * (self.upper[todo] ** 2 + beta**2)
        D, G = _relaxed(self.M[todo], self.D[todo], self.G[todo], target)
        T, Gs = _scaled(D, G)
        Ti = np.linalg.inv(T)
        finite = np.isfinite(self.omega)
        for i, k in enumerate(todo):
            intervals = _certified(self.loop, T[i], Gs[i], beta)
            # a second check that no exact crossing was missed: the certificate must hold at
            # every analysed frequency inside the intervals it claims
            inside = [finite & (self.omega >= a) & (self.omega <= b) for a, b in intervals]
            points = np.flatnonzero(np.any(inside, axis=0)) if intervals else []
            if len(points):
                Mt = T[i] @ self.M[points] @ Ti[i]
                fails = self.omega[points][
                    _scaled_max(Mt, np.broadcast_to(Gs[i], Mt.shape)) >= beta**2
                ]
                intervals = [
                    (a, b) for a, b in intervals if not np.any((fails >= a) & (fails <= b))
                ]
            self.covered[k] = intervals
            self.level[k] = beta

    def arrays(self) -> tuple[np.ndarray, ...]:
        order = np.argsort(self.omega)
        return tuple(x[order] for x in (self.omega, self.upper, self.lower, self.delta))


def _square(structure: BlockStructure, delta: np.ndarray) -> np.ndarray:
    """A perturbation (S, n_in, n_out) in the square layout (S, N, N)."""
    N = structure.size
    out = np.zeros((delta.shape[0], N, N), complex)
    out[:, structure.col_slots()[:, None], structure.row_slots()[None, :]] = delta
    return out


def _certificates(
    structure: BlockStructure, D: np.ndarray, G: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """D-G scalings (S, N, N) projected onto those that commute with the structure (D
    Hermitian on each repeated scalar, a multiple of I on each full block, G on the real blocks
    only), D lifted to be positive definite and both scaled so that D's largest eigenvalue is
    1."""
    N = D.shape[-1]
    Dp = np.zeros_like(D, dtype=complex)
    Gp = np.zeros_like(G, dtype=complex)
    for b in structure.blocks:
        sl = b.slots
        block = hermitian(D[:, sl, sl])
        if b.kind == "full":
            mean = np.real(np.trace(block, axis1=1, axis2=2)) / b.size
            block = mean[:, None, None] * np.eye(b.size)
        Dp[:, sl, sl] = block
        if b.kind == "real":
            Gp[:, sl, sl] = hermitian(G[:, sl, sl])
    w = np.linalg.eigvalsh(Dp)
    top = np.maximum(w[:, -1], _TINY)
    lift = np.maximum(0.0, _REGULARISE * top - w[:, 0])
    Dp = (Dp + lift[:, None, None] * np.eye(N)) / top[:, None, None]
    return Dp, Gp / top[:, None, None]


def _scaled(D: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The certificate in scaled form: T with D = T^H T (block diagonal like the structure, so
    T M T^-1 has the same mu) and Gs = T^-H G T^-1. There it reads
    Mt^H Mt + j (Gs Mt - Mt^H Gs) <= beta^2 I with Mt = T M T^-1, a congruence of the original
    inequality, far better conditioned when the scalings span many decades."""
    T = np.conj(np.swapaxes(np.linalg.cholesky(D), -1, -2))
    Ti = np.linalg.inv(T)
    return T, hermitian(np.conj(np.swapaxes(Ti, -1, -2)) @ G @ Ti)


def _level_of(M: np.ndarray, D: np.ndarray, G: np.ndarray) -> np.ndarray:
    """beta^2 proved by (D, G) at M: the largest eigenvalue of the pencil
    (M^H D M + j (G M - M^H G), D), shape (S,)."""
    T, Gs = _scaled(D, G)
    return _scaled_max(T @ M @ np.linalg.inv(T), Gs)


def _relaxed(
    M: np.ndarray, D: np.ndarray, G: np.ndarray, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The certificate moved along D_t = (1 - t) D + t I, G_t = (1 - t) G as far as its level
    at M stays below ``target`` (S,) (bisection on t; t = 0 is the certificate itself)."""
    eye = np.eye(D.shape[-1])
    lo, hi = np.zeros(len(M)), np.ones(len(M))

    def at(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (1 - t)[:, None, None] * D + t[:, None, None] * eye, (1 - t)[:, None, None] * G

    for _ in range(16):
        mid = 0.5 * (lo + hi)
        ok = _level_of(M, *at(mid)) <= target
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return at(lo)


def _scaled_max(Mt: np.ndarray, Gs: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of Mt^H Mt + j (Gs Mt - Mt^H Gs), shape (S,): beta^2 proved."""
    MH = np.conj(np.swapaxes(Mt, -1, -2))
    return np.linalg.eigvalsh(hermitian(MH @ Mt + 1j * (Gs @ Mt - MH @ Gs)))[:, -1]


def _certified(
    loop: _Loop, T: np.ndarray, Gs: np.ndarray, beta: float
) -> list[tuple[float, float]]:
    """The frequency intervals (in [0, inf]) where the certificate (T, Gs) proves
    mu(M(j omega)) <= beta.

    With Mt(s) = T M(s) T^-1 = Ct (sI - A)^-1 Bt + Dt, Phi(omega) = [Mt; I]^H Pi [Mt; I],
    Pi = [[I, -j Gs], [j Gs, -beta^2 I]], is singular exactly at the imaginary-axis eigenvalues
    j omega of H = A_Phi - B_Phi R^-1 C_Phi, the zeros of the para-Hermitian
    Phi(s) = [Mt; I]~(s) Pi [Mt; I](s), R = Phi(inf). Between consecutive crossings the
    inertia of Phi is constant; it is tested at interior points of each interval.
    """
    Ti = np.linalg.inv(T)
    A = np.diag(loop.Af) if loop.modal else loop.Af
    B, C, Dm = loop.Bf @ Ti, T @ loop.Cf, T @ loop.Dp @ Ti
    N, n = Dm.shape[0], A.shape[0]
    H_ = lambda X: np.conj(X.T)  # noqa: E731
    R = hermitian(H_(Dm) @ Dm + 1j * (Gs @ Dm - H_(Dm) @ Gs) - beta**2 * np.eye(N))
    if n == 0:
        return [(0.0, np.inf)] if np.linalg.eigvalsh(R)[-1] < 0 else []
    if np.linalg.cond(R) > 1e12:
        return []
    Rinv = np.linalg.inv(R)
    Q = H_(C) @ C
    S = H_(C) @ (Dm - 1j * Gs)
    H = np.block(
        [
            [A - B @ Rinv @ H_(S), -B @ Rinv @ H_(B)],
            [-Q + S @ Rinv @ H_(S), -H_(A) + S @ Rinv @ H_(B)],
        ]
    )
    ev = np.linalg.eigvals(H)
    # crossings at negative frequencies only split intervals further
    on_axis = np.abs(ev.real) <= _AXIS * np.maximum(1.0, np.abs(ev))
    crossings = np.unique(np.abs(ev.imag[on_axis]))
    edges = np.concatenate([[0.0], crossings[crossings > 0], [np.inf]])
    tests, owner = [], []
    for i, (a, b) in enumerate(itertools.pairwise(edges)):
        tests += [_between(a, b, t) for t in _TESTS]
        owner += [i] * len(_TESTS)
    tests = np.array(tests)
    Mt = T @ loop.response(tests) @ Ti
    values = _scaled_max(Mt, np.broadcast_to(Gs, Mt.shape)) - beta**2
    ok = np.ones(edges.size - 1, dtype=bool)
    np.logical_and.at(ok, np.array(owner), values < 0)
    # infinity itself: Phi(inf) = R
    ok[-1] &= np.linalg.eigvalsh(R)[-1] < 0
    return [(float(edges[i]), float(edges[i + 1])) for i in np.flatnonzero(ok)]


def _between(a: float, b: float, t: float) -> float:
    """A point a fraction t into (a, b), logarithmically where both ends are positive."""
    if np.isinf(b):
        return max(2 * a, 1.0) * 2**t if a > 0 else 10.0**t
    if a == 0:
        return b * t
    return float(np.exp(np.log(a) + t * (np.log(b) - np.log(a))))


def _inside(a: float, b: float) -> float:
    """A new frequency in the gap (a, b) (b may be inf)."""
    if np.isinf(b):
        return max(10 * a, 1.0)
    return _between(a, b, 0.5)


def _gaps(
    covered: list[list[tuple[float, float]]], low: float, high: float
) -> list[tuple[float, float]]:
    """The open parts of [low, high] outside every closed interval (touching ones join)."""
    gaps = []
    reach = low
    for a, b in sorted(iv for ivs in covered for iv in ivs):
        if b < low or a > high:
            continue
        if a > reach:
            gaps.append((reach, a))
        reach = max(reach, b)
    if reach < high:
        gaps.append((reach, high))
    return gaps


# ---------------------------------------------------------------------------------------------
# The smallest destabilising perturbation


@dataclass(frozen=True)
class _Destabiliser:
    size: float
    omega: float
    delta: np.ndarray  # square layout


def _destabilise(
    loop: _Loop, sweep: _Sweep, floor: float, low: float, high: float
) -> _Destabiliser | None:
    """The smallest destabilising perturbation among the candidates, its frequency in
    [low, high]."""
    omega, _, lower, delta = sweep.arrays()
    candidates = []
    if np.any(lower > 0):
        candidates.append(_refine_in_frequency(loop, omega, lower, delta))
    if loop.structure.has_real:
        best = min((c.size for c in candidates), default=np.inf)
        real = _real_crossing(loop, omega, lower, delta, floor, best)
        if real is not None and low <= real.omega <= high:
            candidates.append(real)
    candidates = [c for c in candidates if c is not None and np.isfinite(c.size)]
    return min(candidates, key=lambda c: c.size) if candidates else None


def _refine_in_frequency(
    loop: _Loop, omega: np.ndarray, lower: np.ndarray, delta: np.ndarray, peaks: int = 3
) -> _Destabiliser:
    """Golden-section search of the exact lower bound in frequency around its largest local
    maxima on the grid (all at once), warm-started from the neighbouring perturbations."""
    n = omega.size
    interior = [k for k in range(n) if lower[k] > 0 and lower[k] >= lower[max(k - 1, 0)]
                and lower[k] >= lower[min(k + 1, n - 1)]]  # fmt: skip
    interior = sorted(interior, key=lambda k: -lower[k])[:peaks]
    k_best = int(np.argmax(lower))
    best = _Destabiliser(1 / lower[k_best], float(omega[k_best]), delta[k_best])
    finite = [k for k in interior if np.isfinite(omega[k]) and 0 < k < n - 1]
    if not finite:
        return best
    structure = loop.structure
    a = np.array([omega[k - 1] if omega[k - 1] > 0 else omega[k] / 10 for k in finite])
    b = np.array([omega[k + 1] if np.isfinite(omega[k + 1]) else 2 * omega[k] for k in finite])
    a, b = np.log(a), np.log(b)
    directions = np.stack([_real_values(structure, delta[k]) * lower[k] for k in finite])
    ratio = (np.sqrt(5) - 1) / 2
    x1, x2 = b - ratio * (b - a), a + ratio * (b - a)

    def value(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        low, d = exact_lower_bound(loop.response(np.exp(x)), structure, directions=directions)
        return low, d

    f1, d1 = value(x1)
    f2, d2 = value(x2)
    found = [(f1, x1, d1), (f2, x2, d2)]
    for _ in range(20):
        left = f1 > f2  # keep the maximum inside
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        x_new = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        f_new, d_new = value(x_new)
        found.append((f_new, x_new, d_new))
        x1, x2 = np.where(left, x_new, x2), np.where(left, x1, x_new)
        f1, f2 = np.where(left, f_new, f2), np.where(left, f1, f_new)
    for f, x, d in found:
        i = int(np.argmax(f))
        if f[i] > 1 / best.size:
            best = _Destabiliser(1 / f[i], float(np.exp(x[i])), d[i])
    return best


def _real_values(structure: BlockStructure, delta: np.ndarray) -> np.ndarray:
    """The values of the real blocks of a square-layout perturbation, block order."""
    return np.array(
        [np.real(delta[b.start, b.start]) for b in structure.blocks if b.kind == "real"]
    )


def _real_crossing(
    loop: _Loop,
    omega: np.ndarray,
    lower: np.ndarray,
    delta: np.ndarray,
    floor: float,
    ceiling: float,
) -> _Destabiliser | None:
    """The smallest real perturbation found that puts a closed-loop pole on the imaginary
    axis, the complex blocks at zero.

    Along a ray x = s q of the real blocks' values (q in [-1, 1]^m), the spectral abscissa of
    A(x) = A + B X (I - D X)^-1 C is scanned from s = ``floor`` (no crossing can be smaller:
    it is the certified lower margin bound) and the first crossing bisected; rays start at the
    vertices of the box, the single parameters and the real parts of the grid's largest
    perturbations, and the best are refined by projected gradient steps on q.
    """
    structure = loop.structure
    real = [b for b in structure.blocks if b.kind == "real"]
    m = len(real)
    slots = np.concatenate([np.arange(b.start, b.start + b.size) for b in real])
    owner = np.concatenate([np.full(b.size, i) for i, b in enumerate(real)])
    Br, Cr, Drr = loop.Bp[:, slots], loop.Cp[slots], loop.Dp[np.ix_(slots, slots)]
    if loop.A.shape[0] == 0:
        return None
    top = np.argsort(lower)[::-1][:4]
    rays = [np.array(v, dtype=float) for v in np.ndindex(*(2,) * m)] if m <= 5 else []
    rays = [2 * r - 1 for r in rays] + list(np.eye(m)) + list(-np.eye(m))
    for k in top:
        if lower[k] > 0:
            rays.append(_real_values(structure, delta[k]) * lower[k])
    q = np.array([r / np.max(np.abs(r)) for r in rays if np.max(np.abs(r)) > 0])
    s_hi = ceiling if np.isfinite(ceiling) else 1e3 * max(floor, 1e-3)
    s_lo = floor * (1 - 1e-9) if np.isfinite(floor) else 1e-6
    if not s_hi > s_lo:
        return None
    crossing = _Crossings(loop.A, Br, Cr, Drr, owner)
    s, q = crossing.first(q, s_lo, s_hi)
    found = np.flatnonzero(np.isfinite(s))
    if found.size == 0:
        return None
    # the best few rays descend
    found = found[np.argsort(s[found])[:_DESCENTS]]
    s, q = crossing.descend(s[found], q[found])
    i = int(np.argmin(s))
    x = s[i] * q[i]
    lam = crossing.critical(x)
    delta_sq = np.zeros((structure.size, structure.size), complex)
    delta_sq[slots, slots] = x[owner]
    wc = abs(lam.imag) if np.isfinite(lam) else np.inf
    return _Destabiliser(float(np.max(np.abs(x))), float(wc), delta_sq)


class _Crossings:
    """Imaginary-axis crossings of A(x) = A + Br X (I - Drr X)^-1 Cr along rays x = s q."""

    def __init__(self, A, Br, Cr, Drr, owner) -> None:
        self.A, self.Br, self.Cr, self.Drr, self.owner = A, Br, Cr, Drr, owner
        self.collect = (owner[:, None] == np.arange(owner.max() + 1)[None, :]).astype(float)

    def matrices(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A(x) (P, n, n) and whether I - Drr X is invertible (P,)."""
        X = x[:, self.owner]
        inner = np.eye(self.owner.size) - self.Drr * X[:, None, :]
        ok = np.abs(np.linalg.det(inner)) > 1e-12
        inner = np.where(ok[:, None, None], inner, np.eye(self.owner.size))
        return self.A + (self.Br * X[:, None, :]) @ np.linalg.solve(inner, self.Cr), ok

    def abscissa(self, x: np.ndarray) -> np.ndarray:
        """Spectral abscissa of A(x) (inf where the loop is ill-posed), shape (P,)."""
        Ax, ok = self.matrices(x)
        alpha = np.max(np.linalg.eigvals(Ax).real, axis=1)
        return np.where(ok, alpha, np.inf)

    def first(self, q: np.ndarray, s_lo: float, s_hi: float) -> tuple[np.ndarray, np.ndarray]:
        """The first s in (s_lo, s_hi] where the abscissa reaches 0 along each ray q (inf where
        none): a geometric scan, then bisection."""
        scan = np.geomspace(s_lo, s_hi, 48)
        P = q.shape[0]
        alpha = self.abscissa((scan[None, :, None] * q[:, None, :]).reshape(-1, q.shape[1]))
        alpha = alpha.reshape(P, scan.size)
        unstable = alpha >= 0
        hit = np.any(unstable, axis=1)
        j = np.argmax(unstable, axis=1)
        lo = np.where(j > 0, scan[np.maximum(j - 1, 0)], 0.0)
        hi = scan[j]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            bad = self.abscissa(mid[:, None] * q) >= 0
            hi = np.where(bad, mid, hi)
            lo = np.where(bad, lo, mid)
        return np.where(hit, hi, np.inf), q

    def critical(self, x: np.ndarray) -> complex:
        """The eigenvalue of A(x) with the largest real part (inf where ill-posed)."""
        Ax, ok = self.matrices(x[None])
        if not ok[0]:
            return complex(np.inf)
        ev = np.linalg.eigvals(Ax[0])
        return complex(ev[np.argmax(ev.real)])

    def _gradient(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Re lambda of the rightmost eigenvalue of A(x) and its gradient in x, (P,), (P, m)."""
        Ax, _ = self.matrices(x)
        ev, V = np.linalg.eig(Ax)
        k = np.argmax(ev.real, axis=1)
        idx = np.arange(x.shape[0])
        right = V[idx, :, k]
        left = np.linalg.inv(V)[idx, k, :]
        X = x[:, self.owner]
        nr = self.owner.size
        # dA/dx_i = Br (I - X Drr)^-1 E_i (I - Drr X)^-1 Cr
        lB = np.einsum("si,sij->sj", left, np.broadcast_to(self.Br, (x.shape[0], *self.Br.shape)))
        lB = np.linalg.solve(
            np.swapaxes(np.eye(nr) - X[:, :, None] * self.Drr, -1, -2), lB[:, :, None]
        )[:, :, 0]
        Cv = np.einsum("ij,sj->si", self.Cr, right)
        Cv = np.linalg.solve(np.eye(nr) - self.Drr * X[:, None, :], Cv[:, :, None])[:, :, 0]
        return ev[idx, k].real, np.real(lB * Cv) @ self.collect

    def descend(
        self, s: np.ndarray, q: np.ndarray, iterations: int = 30
    ) -> tuple[np.ndarray, np.ndarray]:
        """Projected gradient steps on the ray directions q, s(q) solving Re lambda(s q) = 0
        for the rightmost eigenvalue lambda; returns the smallest crossings found."""
        tau = np.full(s.size, 0.1)
        for _ in range(iterations):
            re, g = self._gradient(s[:, None] * q)
            slope = np.sum(q * g, axis=1)  # d Re lambda / ds along the ray
            usable = slope > 0
            safe = np.where(usable, slope, 1.0)
            ds_dq = np.where(usable[:, None], -s[:, None] * g / safe[:, None], 0.0)
            blocked = ((q >= 1) & (ds_dq < 0)) | ((q <= -1) & (ds_dq > 0))
            direction = np.where(blocked, 0.0, -ds_dq)
            scale = np.max(np.abs(direction), axis=1)
            q1 = np.clip(q + direction * (tau / np.maximum(scale, _TINY))[:, None], -1, 1)
            s1 = s - np.where(usable, re / safe, 0.0) + np.sum(ds_dq * (q1 - q), axis=1)
            s1 = self.polish(np.clip(s1, 0.5 * s, 1.5 * s), q1)
            better = s1 < s * (1 - 1e-13)
            s = np.where(better, s1, s)
            q = np.where(better[:, None], q1, q)
            tau = np.where(better, np.minimum(1.5 * tau, 0.5), 0.2 * tau)
            if np.all(tau < 1e-7):
                break
        return s, q

    def polish(self, s: np.ndarray, q: np.ndarray, steps: int = 4) -> np.ndarray:
        """Newton steps on Re lambda(s q) = 0 from s, then a check that the abscissa is < 0
        just below and >= 0 at the s returned (a crossing), inf where it is not."""
        for _ in range(steps):
            re, g = self._gradient(s[:, None] * q)
            slope = np.sum(q * g, axis=1)
            step = np.where(slope > 0, re / np.where(slope > 0, slope, 1.0), 0.0)
            s = np.clip(s - step, 0.9 * s, 1.1 * s)
        hi = s * (1 + 1e-12)
        below = self.abscissa((s * (1 - 1e-9))[:, None] * q) < 0
        at = self.abscissa(hi[:, None] * q) >= 0
        return np.where(below & at, hi, np.inf)


# ---------------------------------------------------------------------------------------------
# The result


def _result(
    loop: _Loop,
    sweep: _Sweep,
    beta: float,
    best: _Destabiliser | None,
    limits: tuple[float, float],
) -> StabilityMargin:
    structure = loop.structure
    omega, upper, lower, _ = sweep.arrays()
    finite = np.isfinite(omega)
    margin_lower = np.inf if beta == 0 else 1 / beta
    N = structure.size
    if best is None:
        delta_sq = np.zeros((N, N), complex)
        size, wc, pole, distance = np.inf, np.nan, complex(np.nan), np.nan
    else:
        delta_sq, size, wc = best.delta, best.size, best.omega
        pole, distance = _verify(loop, delta_sq, wc)
    cols, rows = structure.col_slots(), structure.row_slots()
    complex_blocks = tuple(
        delta_sq[b.start : b.start + b.rows, b.start : b.start + b.cols].copy()
        for b in structure.blocks
        if b.kind != "real"
    )
    return StabilityMargin(
        margin_bounds=(float(margin_lower), float(max(size, margin_lower))),
        critical_frequency=float(wc),
        real_parameters=_real_values(structure, delta_sq),
        complex_blocks=complex_blocks,
        perturbation=delta_sq[np.ix_(cols, rows)],
        pole=pole,
        pole_distance=float(distance),
        destabilised=best is not None,
        omega=omega[finite],
        mu_upper=upper[finite],
        mu_lower=lower[finite],
        mu_peak_bound=float(beta),
        omega_limits=limits,
        structure=structure,
    )


def _one_real_scalar_peak(loop: _Loop, best: _Destabiliser | None) -> float | None:
    """sup over all frequencies [0, inf] of mu(M(j omega)) for a structure of one repeated
    real scalar, exactly (:func:`flexsat.robust.crossings.real_scalar_crossings`); None for
    other structures or where it is in doubt. Used only when confirmed: a destabilising
    perturbation was verified at delta = 1 / peak (to 1e-6), else None (the certificates then
    cover the range instead)."""
    structure = loop.structure
    if len(structure.blocks) != 1 or structure.blocks[0].kind != "real" or best is None:
        return None
    peak = real_scalar_crossings(loop.A, loop.Bp, loop.Cp, loop.Dp).peak
    if peak is None or peak == 0 or abs(best.size * peak - 1) > 1e-6:
        return None
    return peak


def _verify(loop: _Loop, delta: np.ndarray, omega: float) -> tuple[complex, float]:
    """The closed-loop pole nearest j omega and its distance (at infinity: sigma_min of
    I - D Delta)."""
    inner = np.eye(delta.shape[0]) - loop.Dp @ delta
    if not np.isfinite(omega):
        return complex(np.inf), float(np.linalg.svd(inner, compute_uv=False)[-1])
    if np.linalg.cond(inner) > 1e12:
        return complex(np.inf), np.inf
    structure = loop.structure
    unpadded = delta[np.ix_(structure.col_slots(), structure.row_slots())]
    ev = np.linalg.eigvals(closed_loop_matrix(loop.system, unpadded))
    pole = complex(ev[np.argmin(np.abs(ev - 1j * omega))])
    return pole, abs(pole - 1j * omega)
