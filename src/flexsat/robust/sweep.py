"""mu over frequency, with the peaks of lightly damped modes refined until they are bracketed.

``mu_response(system, blocks, omega)`` evaluates the frequency response M(j omega) of a stable
system (all frequencies at once) and its mu bounds (all frequencies at once), then inserts
frequencies around each local maximum of the upper bound until the peak is bracketed: its two
neighbours lie within ``peak_rtol`` of it, relatively, in frequency or in value. The robust
stability margin is 1 / peak of the upper bound (guaranteed); the perturbation of the lower bound
at its peak is a destabilising one of size 1 / peak of the lower bound, and closing the loop with
it puts an eigenvalue at j omega_critical (:func:`critical_eigenvalue`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np

from flexsat.robust.blocks import BlockStructure, block_structure
from flexsat.robust.crossings import real_scalar_crossings
from flexsat.robust.lft import closed_loop_matrix
from flexsat.robust.mu import MuBounds, _certify, mu, power_lower_bound

__all__ = [
    "MuResponse",
    "critical_eigenvalue",
    "frequency_response",
    "mu_response",
    "neighbour_polish",
]

# frequencies per call of mu (a progress report after each); the stack's warm start
# interpolates along each batch
_CHUNK = 100
_FIELDS = ("upper", "lower", "D", "G", "perturbation")
# passes of the neighbour polish (each one lets a scaling travel one frequency further)
_POLISH_PASSES = 8


def frequency_response(system: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    """C (j omega I - A)^-1 B + D at every frequency at once.

    Parameters
    ----------
    system : control.StateSpace
        Continuous-time system.
    omega : ndarray, shape (n_omega,)
        Frequencies, rad/s.

    Returns
    -------
    ndarray, complex, shape (n_omega, noutputs, ninputs)
    """
    A, B, C, D = (np.asarray(m) for m in (system.A, system.B, system.C, system.D))
    omega = np.asarray(omega, dtype=float)
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (omega.size, *D.shape)).copy()
    # one Hessenberg-free route: diagonalise A once when it is well conditioned
    w, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        CV = C @ V
        VB = np.linalg.solve(V, B)
        resolvent = 1.0 / (1j * omega[:, None] - w[None, :])
        return np.einsum("ik,fk,kj->fij", CV, resolvent, VB) + D
    pencil = 1j * omega[:, None, None] * np.eye(n) - A
    return C @ np.linalg.solve(pencil, np.broadcast_to(B, (omega.size, *B.shape))) + D


@dataclass(frozen=True)
class MuResponse:
    """mu bounds over frequency.

    Attributes
    ----------
    omega : ndarray, shape (n,)
        Frequencies, rad/s, sorted (the grid given plus the refinement points).
    upper, lower : ndarray, shape (n,)
        Bounds on mu at each frequency.
    perturbations : ndarray, shape (n, n_in, n_out)
        Perturbations attaining the lower bounds.
    structure : BlockStructure
        The block structure.
    stopped : ndarray of bool, shape (n,)
        Frequencies not refined to ``tol`` (``mu_response``'s ``stop_fraction``): their upper
        bound is certified and at most ``stop_fraction`` times ``peak_lower``, their lower bound
        is valid but not refined. All False without ``stop_fraction``.
    """

    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    perturbations: np.ndarray
    structure: BlockStructure
    stopped: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.stopped is None:
            object.__setattr__(self, "stopped", np.zeros(np.shape(self.upper), dtype=bool))

    @property
    def peak_upper(self) -> float:
        """Largest upper bound over frequency."""
        return float(np.max(self.upper))

    @property
    def peak_lower(self) -> float:
        """Largest lower bound over frequency."""
        return float(np.max(self.lower))

    @property
    def peak_frequency(self) -> float:
        """Frequency of the largest upper bound, rad/s."""
        return float(self.omega[np.argmax(self.upper)])

    @property
    def critical_frequency(self) -> float:
        """Frequency of the largest lower bound (where the worst perturbation acts), rad/s."""
        return float(self.omega[np.argmax(self.lower)])

    @property
    def margin(self) -> float:
        """Robust stability margin 1 / peak upper bound (guaranteed; inf when mu = 0)."""
        peak = self.peak_upper
        return float("inf") if peak == 0 else 1.0 / peak

    @property
    def margin_lower_bound_reached(self) -> float:
        """1 / peak lower bound: the size of the smallest destabilising perturbation found."""
        peak = self.peak_lower
        return float("inf") if peak == 0 else 1.0 / peak

    @property
    def worst_perturbation(self) -> np.ndarray:
        """The perturbation attaining the peak lower bound, shape (n_in, n_out)."""
        return self.perturbations[np.argmax(self.lower)]


def mu_response(
    system: control.StateSpace,
    blocks: Sequence[Sequence[int]] | np.ndarray,
    omega: np.ndarray | Sequence[float],
    *,
    refine: bool = True,
    peak_rtol: float = 1e-3,
    max_rounds: int = 40,
    n_peaks: int = 5,
    tol: float = 1e-4,
    scalings: str = "full",
    stop_fraction: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> MuResponse:
    """mu bounds of a system's frequency response, with the peaks refined.

    After the sweep and each refinement round, every frequency's upper bound is also tried
    with its neighbours' scalings (:func:`neighbour_polish`): the smaller certified bound is
    kept, so a solve that stopped above the optimum is not left as a spurious peak.

    Parameters
    ----------
    system : control.StateSpace
        M(s): its outputs feed the perturbation's inputs and its inputs are driven by the
        perturbation's outputs (the M-Delta loop).
    blocks : array_like of int, shape (m, 2)
        Block structure, ``mussv`` convention (see :func:`flexsat.robust.mu`).
    omega : array_like, shape (n,)
        Frequency grid, rad/s, positive.
    refine : bool, optional
        Add frequencies around the lightly damped poles of ``system``, then insert frequencies
        around the largest local maxima of the upper bound until they are bracketed.
    peak_rtol : float, optional
        A peak is bracketed when both neighbours are within this relative distance of it, in
        frequency or in upper-bound value.
    max_rounds : int, optional
        Limit on refinement rounds.
    n_peaks : int, optional
        How many of the largest local maxima are refined.
    tol : float, optional
        Accuracy of the upper bound at each frequency.
    scalings : {"full", "diagonal"}, optional
        Scalings of repeated scalar blocks (see :func:`flexsat.robust.mu`).
    stop_fraction : float, optional
        0 <= stop_fraction < 1, for a sweep after the peak and the curve near it: a frequency
        whose certified upper bound reaches ``stop_fraction`` times the best lower bound on
        the peak known when it is solved is not refined to ``tol`` (:func:`flexsat.robust.mu`'s
        ``stop_below``) and is marked in ``MuResponse.stopped``: its upper bound is certified
        and at most ``stop_fraction`` times ``peak_lower``, its lower bound valid but looser.
        That best lower bound comes first from the power iteration alone on the grid, its
        peaks refined (:func:`flexsat.robust.mu.power_lower_bound`), then from the sweep's own
        bounds. Refinement skips local maxima so marked. Every other frequency is solved as
        without it (the peak included). Default: every frequency to ``tol``.
    progress : callable, optional
        Called as ``progress(done, total)`` with the number of frequencies analysed so far and
        the number known so far (refinement adds to both), after each batch of ``chunk``.

    Returns
    -------
    MuResponse

    Examples
    --------
    M(s) = 1 / (s + 1) with one complex scalar block: mu(j omega) = |M(j omega)| =
    1 / sqrt(1 + omega^2), so the peak is 1 at omega = 0 (on the grid) and mu(j 1) =
    1 / sqrt(2) = 0.7071; the robust stability margin is 1:

    >>> import control
    >>> import numpy as np
    >>> from flexsat.robust import mu_response
    >>> M = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> response = mu_response(M, [[1, 1]], np.linspace(0.0, 10.0, 11))
    >>> f"{response.peak_upper:.4f} {response.peak_lower:.4f} at {response.peak_frequency:.4f}"
    '1.0000 1.0000 at 0.0000'
    >>> f"{float(response.upper[response.omega == 1.0][0]):.4f} {response.margin:.4f}"
    '0.7071 1.0000'

    A lightly damped mode, M(s) = 1 / (s^2 + 2 zeta s + 1) with zeta = 0.05: |M(j omega)|
    peaks at omega = sqrt(1 - 2 zeta^2) = 0.9975 rad/s with 1 / (2 zeta sqrt(1 - zeta^2)) =
    10.0125. Refinement finds the peak between the points of a coarse grid:

    >>> M = control.ss(control.tf(1.0, [1.0, 0.1, 1.0]))
    >>> response = mu_response(M, [[1, 1]], np.logspace(-1, 1, 50), peak_rtol=1e-6)
    >>> f"{response.peak_upper:.4f} at {response.peak_frequency:.3f} rad/s"
    '10.0125 at 0.997 rad/s'
    """
    omega = np.unique(np.asarray(omega, dtype=float))
    if omega.size == 0 or not np.all(np.isfinite(omega)) or omega[0] < 0:
        raise ValueError(f"omega must be finite non-negative frequencies, got {omega!r}")
    if refine:
        omega = np.union1d(omega, _resonance_points(system, omega[0], omega[-1]))
    omega = np.union1d(omega, _real_scalar_points(system, blocks, omega[0], omega[-1]))
    if stop_fraction is not None and not 0 <= stop_fraction < 1:
        raise ValueError(f"stop_fraction = {stop_fraction!r}: must satisfy 0 <= stop_fraction < 1")
    report = progress or (lambda done, total: None)
    # the best lower bound on the peak known so far (stop_fraction: the thresholds' base)
    known = [0.0]

    def bounds_at(M: np.ndarray, done: int, total: int) -> MuBounds:
        """mu of the response M at some frequencies, in batches of _CHUNK so that progress can
        be reported."""
        parts = []
        for start in range(0, len(M), _CHUNK):
            stop = stop_fraction * known[0] if stop_fraction else None
            part = mu(
                M[start : start + _CHUNK], blocks, tol=tol, scalings=scalings, stop_below=stop
            )
            known[0] = max(known[0], float(np.max(part.lower)))
            parts.append(part)
            report(done + min(start + _CHUNK, len(M)), total)
        return MuBounds(
            *(np.concatenate([getattr(p, n) for p in parts]) for n in _FIELDS),
            structure=parts[0].structure,
            exact=np.concatenate([p.exact for p in parts]),
            stopped=np.concatenate([p.stopped for p in parts]),
        )

    if stop_fraction:
        known[0] = _pilot_peak(system, blocks, omega, peak_rtol, n_peaks)
    response = frequency_response(system, omega)
    bounds = bounds_at(response, 0, omega.size)
    upper, lower, pert = bounds.upper, bounds.lower, bounds.perturbation
    D, G, stopped = bounds.D, bounds.G, bounds.stopped
    padded = bounds.structure.pad(response.astype(complex))
    upper, D, G = neighbour_polish(padded, upper, D, G)
    for _ in range(max_rounds if refine else 0):
        new = _refinement_points(omega, upper, peak_rtol, n_peaks, stopped)
        if new.size == 0:
            break
        response = frequency_response(system, new)
        more = bounds_at(response, omega.size, omega.size + new.size)
        omega = np.concatenate([omega, new])
        order = np.argsort(omega)
        omega = omega[order]
        upper = np.concatenate([upper, more.upper])[order]
        lower = np.concatenate([lower, more.lower])[order]
        pert = np.concatenate([pert, more.perturbation])[order]
        stopped = np.concatenate([stopped, more.stopped])[order]
        D = np.concatenate([D, more.D])[order]
        G = np.concatenate([G, more.G])[order]
        padded = np.concatenate([padded, bounds.structure.pad(response.astype(complex))])[order]
        upper, D, G = neighbour_polish(padded, upper, D, G)
    return MuResponse(omega, upper, np.minimum(lower, upper), pert, bounds.structure, stopped)


def neighbour_polish(
    M: np.ndarray,
    upper: np.ndarray,
    D: np.ndarray,
    G: np.ndarray,
    passes: int = _POLISH_PASSES,
    *,
    prove: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
    fixed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper bounds along a frequency stack lowered where a neighbour's scalings prove less.

    The D-G bound's optimum varies smoothly with frequency, but a solve can stop above it
    (large repeated real scalars with full Hermitian scalings: bounds jumping between 0.39 and
    0.77 from one frequency to the next, on a loop whose drive angle is a repeated real scalar
    of 8). Each pass certifies, at every frequency, the scalings of the two next to it
    (:func:`flexsat.robust.mu`'s certificate, with its rounding allowance) and keeps any that
    proves a smaller bound; a good scaling travels one frequency per pass.

    Parameters
    ----------
    M : ndarray, shape (S, N, N)
        The padded matrices (``BlockStructure.pad``) in frequency order.
    upper : ndarray, shape (S,)
        Their certified upper bounds on mu.
    D, G : ndarray, shape (S, N, N)
        The scalings that certify them (``MuBounds.D``, ``MuBounds.G``).
    passes : int, optional
        At most this many passes (fewer when one changes nothing).
    prove : callable, optional
        ``prove(M, D, G, claim)``: the upper bound on mu that scalings D, G prove for the
        matrices M (stacks of the rows tried), ``claim`` the neighbour's bound (a value to try
        first); inf or nan where they prove nothing. Default: :func:`flexsat.robust.mu`'s
        certificate, with its rounding allowance.
    fixed : ndarray of bool, shape (S,), optional
        Rows whose certificate must stay (their bound is still offered to the others).

    Returns
    -------
    upper, D, G : ndarray
        Never above the given bounds; each one certified by the D, G returned with it.
    """
    upper, D, G = upper.copy(), D.copy(), G.copy()
    S = M.shape[0]
    prove = prove or _certified_bound
    free = np.ones(S, dtype=bool) if fixed is None else ~np.asarray(fixed, dtype=bool)
    for _ in range(passes if S > 1 and free.any() else 0):
        changed = False
        for shift in (1, -1):
            rows = np.arange(S)[max(shift, 0) : S + min(shift, 0)]
            rows = rows[free[rows]]
            source = rows - shift
            if rows.size == 0:
                continue
            with np.errstate(all="ignore"):
                value = prove(M[rows], D[source], G[source], upper[source])
            better = np.isfinite(value) & (value < upper[rows] * (1 - 1e-9))
            take, given = rows[better], source[better]
            upper[take], D[take], G[take] = value[better], D[given], G[given]
            changed |= bool(take.size)
        if not changed:
            break
    return upper, D, G


def _certified_bound(M: np.ndarray, D: np.ndarray, G: np.ndarray, claim: np.ndarray) -> np.ndarray:
    """The bound on mu that D, G prove for M by :func:`flexsat.robust.mu`'s certificate, the
    claim (on mu) tried first; failing it, the scalings' own bound at M."""
    return np.sqrt(np.maximum(_certify(M, D, G, claim**2), 0.0))


def _pilot_peak(
    system: control.StateSpace,
    blocks: Sequence[Sequence[int]] | np.ndarray,
    omega: np.ndarray,
    peak_rtol: float,
    n_peaks: int,
    rounds: int = 12,
) -> float:
    """A lower bound on the peak of mu over frequency, cheaply: the power-iteration lower
    bound (:func:`flexsat.robust.mu.power_lower_bound`) on the grid, its largest local maxima
    refined as the sweep refines the upper bound's (a few rounds). The value is mu's lower
    bound at some frequency, so the peak of mu is at least it (0 where no loop closes)."""
    lower = power_lower_bound(frequency_response(system, omega), blocks)
    for _ in range(rounds):
        new = _refinement_points(omega, lower, peak_rtol, n_peaks)
        if new.size == 0:
            break
        omega = np.concatenate([omega, new])
        lower = np.concatenate([lower, power_lower_bound(frequency_response(system, new), blocks)])
        order = np.argsort(omega)
        omega, lower = omega[order], lower[order]
    return float(np.max(lower, initial=0.0))


def _real_scalar_points(
    system: control.StateSpace,
    blocks: Sequence[Sequence[int]] | np.ndarray,
    low: float,
    high: float,
) -> np.ndarray:
    """For a structure of one repeated real scalar, the frequencies in [low, high] where mu can
    be nonzero (:func:`flexsat.robust.crossings.real_scalar_crossings`; mu is zero at every
    other frequency, so a grid alone misses its peaks); none for other structures."""
    structure = block_structure(blocks, (system.noutputs, system.ninputs))
    if len(structure.blocks) != 1 or structure.blocks[0].kind != "real" or system.nstates == 0:
        return np.zeros(0)
    A, B, C, D = (np.asarray(X, dtype=float) for X in (system.A, system.B, system.C, system.D))
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return np.zeros(0)  # the sweep's own checks speak for an unstable system
    w = real_scalar_crossings(A, B, C, D).frequencies
    return w[np.isfinite(w) & (w >= low) & (w <= high)]


def _resonance_points(system: control.StateSpace, low: float, high: float) -> np.ndarray:
    """Frequencies around the lightly damped poles (damping below 0.2) inside [low, high].

    A peak of width ~ zeta omega falls between the points of any reasonable grid; seeding the
    grid at omega_d (1 + k zeta) puts a point on every resonance, then refinement brackets it.
    """
    poles = np.linalg.eigvals(np.asarray(system.A)) if system.nstates else np.array([])
    poles = poles[poles.imag > 0]
    wn = np.abs(poles)
    zeta = -poles.real / np.maximum(wn, 1e-300)
    light = (zeta < 0.2) & (poles.imag >= low) & (poles.imag <= high)
    offsets = np.array([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
    points = poles.imag[light, None] * (1 + np.maximum(zeta[light, None], 1e-6) * offsets)
    return points[(points >= low) & (points <= high)].ravel()


def _refinement_points(
    omega: np.ndarray,
    upper: np.ndarray,
    rtol: float,
    n_peaks: int,
    stopped: np.ndarray | None = None,
) -> np.ndarray:
    """Midpoints either side of the largest local maxima not yet bracketed (a maximum whose
    frequency was ``stopped`` below the threshold is none: its bound is only a ceiling)."""
    n = omega.size
    if n < 3:
        return np.array([])
    interior = np.flatnonzero((upper[1:-1] >= upper[:-2]) & (upper[1:-1] >= upper[2:])) + 1
    ends = [k for k in (0, n - 1) if upper[k] >= upper[1 if k == 0 else n - 2]]
    candidates = np.concatenate([interior, np.array(ends, dtype=int)])
    if stopped is not None:
        candidates = candidates[~stopped[candidates]]
    candidates = candidates[np.argsort(upper[candidates])[::-1][:n_peaks]]
    points = []
    for k in candidates:
        for j in (k - 1, k + 1):
            if j < 0 or j >= n:
                continue
            close_f = abs(omega[j] - omega[k]) <= rtol * max(omega[k], 1e-300)
            close_v = abs(upper[j] - upper[k]) <= rtol * max(upper[k], 1e-300)
            if not (close_f or close_v):
                lo, hi = sorted((omega[j], omega[k]))
                points.append(np.sqrt(lo * hi) if lo > 0 else 0.5 * hi)
    return np.unique(np.array(points))


def critical_eigenvalue(
    system: control.StateSpace, perturbation: np.ndarray, omega: float
) -> complex:
    """The eigenvalue nearest to j omega of the loop closed with the perturbation.

    Parameters
    ----------
    system : control.StateSpace
        M(s) of the M-Delta loop.
    perturbation : ndarray, shape (ninputs, noutputs)
        Constant Delta closing w = Delta z.
    omega : float
        Frequency, rad/s.

    Returns
    -------
    complex
        For the perturbation of a mu lower bound at omega this is j omega (to rounding): the
        perturbation puts a closed-loop pole on the imaginary axis.
    """
    ev = np.linalg.eigvals(closed_loop_matrix(system, perturbation))
    return complex(ev[np.argmin(np.abs(ev - 1j * omega))])
