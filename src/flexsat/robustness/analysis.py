"""The robustness study: RS, NP and RP of the spacecraft's closed loop over frequency.

mu is swept over frequency (:func:`flexsat.robust.mu_response`) on the uncertain loop of
:mod:`flexsat.robustness.plant`: robust stability (parameters and unmodelled dynamics),
nominal performance (max singular value of the weighted disturbance-to-error map) and robust
performance (all blocks plus a full performance block). The robust stability margin is not read
off that grid: :func:`flexsat.robust.robust_stability_margin` bounds it over every frequency
(certified lower bound; the upper bound is a destabilising perturbation, verified by closing
the loop with it: a pole lands on the imaginary axis at the critical frequency), and its real
values are mapped back to the physical parameters (name, value, relative change).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.design.loop import STATE_FEEDBACK
from flexsat.errors import InputError
from flexsat.progress import ProgressMode
from flexsat.progress import progress as progress_display
from flexsat.robust import MuResponse, StabilityMargin, mu_response, robust_stability_margin
from flexsat.robustness.options import SECTION, RobustnessOptions, UncertainParameter
from flexsat.robustness.plant import parameter_lft, uncertain_loop
from flexsat.spacecraft import SpacecraftParams, perturb
from flexsat.stability import asymptotically_stable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from flexsat.design.loop import LoopController
    from flexsat.processes import WorkerPool
    from flexsat.study import Study

__all__ = [
    "MARGIN_BAND",
    "PARALLEL_WORK",
    "STOP_FRACTION",
    "RobustnessStudy",
    "analyse",
    "margin_grid",
    "study",
    "study_config",
]

MARGIN_BAND = 0.5
"""Fraction of the RS peak above which the sweep's frequencies start the certified margin's
search (:func:`margin_grid`)."""


STOP_FRACTION = 0.1
"""The RS and RP sweeps' ``stop_fraction`` (:func:`flexsat.robust.mu_response`): a frequency
whose certified upper bound is at most a tenth of the best lower bound on the peak is not
refined to the sweep's tolerance (it is shown in Figure 7 by that certified ceiling and a valid,
looser lower bound; ``MuResponse.stopped`` marks it). The peaks, the certified margin (which
starts from the frequencies above half the RS peak) and every frequency above the tenth are
computed as without it. On eosat.toml it stops 203 of 297 RP frequencies and 189 of 294 RS ones
(RP sweep 8.1 -> 3.0 s CPU, RS 3.5 -> 1.9 s; BENCHMARKS.md)."""


PARALLEL_WORK = 5000
"""Frequencies x real-scalar channels x closed-loop states above which :func:`study` sends the
robust performance sweep to its ``pool`` (real scalars are what makes mu costly): below it
(minisat's complex unmodelled block alone, 40 frequencies of its 17-state loop with two real
parameters) the sweep takes less than a worker process takes to start (~2 s importing numpy and
scipy); paper.toml is 10,200, eosat.toml 70,200."""


@dataclass(frozen=True)
class RobustnessStudy:
    """RS, NP and RP of a closed loop over frequency, and the certified robust stability margin.

    Attributes
    ----------
    name : str
        Spacecraft name.
    parameters : tuple of UncertainParameter
        The uncertain parameters, in the order of the real blocks.
    robust_stability, nominal_performance, robust_performance : MuResponse
        The three sweeps (NP has a single full block: its bounds are the max singular value).
        Their peaks are on a grid (refined at peaks), not guaranteed between its points.
    stability_margin : StabilityMargin
        The robust stability margin of the RS channels with certified bounds
        (:func:`flexsat.robust.robust_stability_margin`): ``margin_bounds`` [lower, upper],
        the critical frequency and the destabilising perturbation (``real_parameters`` in the
        order of ``parameters``, the unmodelled dynamics' block in ``complex_blocks``).
    note : str or None
        The model's note (effective terms).
    unphysical : str or None
        Why the destabilising parameter values are outside the physical model's validity (e.g.
        hub inertias that break the triangle inequality; the LFT extends the model beyond it),
        None when they are a valid spacecraft or there are none.
    loop : str
        The loop analysed, in words (:attr:`flexsat.design.loop.LoopController.loop`).
    """

    name: str
    parameters: tuple[UncertainParameter, ...]
    robust_stability: MuResponse
    nominal_performance: MuResponse
    robust_performance: MuResponse
    stability_margin: StabilityMargin
    note: str | None
    unphysical: str | None = None
    loop: str = STATE_FEEDBACK

    @property
    def margin_bounds(self) -> tuple[float, float]:
        """[lower, upper] on the robust stability margin (1: the stated uncertainty)."""
        return self.stability_margin.margin_bounds

    @property
    def robust_stable(self) -> bool | None:
        """True when the certified lower bound is >= 1 (stable for the whole uncertainty set),
        False when a destabilising perturbation inside the set was found (upper bound < 1), None
        when the bounds straddle 1."""
        lower, upper = self.margin_bounds
        if lower >= 1:
            return True
        if upper < 1:
            return False
        return None

    @property
    def robust_stability_peak(self) -> float:
        """Upper bound on the robust stability mu peak over all frequencies: the smaller of the
        grid's peak upper bound and the margin's certified one (``1 / margin_bounds[0]``, which
        holds at every frequency, between grid points too).

        The two are computed apart (the margin refines the bound where the grid's solve stopped
        above the optimum: a loop with a drive angle, a repeated real scalar of 8, had a grid
        peak of 1.68 and a certified 0.974), so the report's peak agrees with its margin's
        verdict.
        """
        grid = float(self.robust_stability.peak_upper)
        certified = float(self.stability_margin.mu_peak_bound)
        return min(grid, certified) if np.isfinite(certified) else grid

    def peak_upper(self, sweep: str) -> float:
        """Upper bound on the peak of one sweep.

        Parameters
        ----------
        sweep : {"robust_stability", "nominal_performance", "robust_performance"}
            Robust stability: :attr:`robust_stability_peak`; the others: their grid's.

        Returns
        -------
        float
        """
        if sweep == "robust_stability":
            return self.robust_stability_peak
        return getattr(self, sweep).peak_upper

    @property
    def worst_delta(self) -> dict[str, float]:
        """Normalised values (1: the edge of the range) of the destabilising perturbation."""
        values = self.stability_margin.real_parameters
        if not self.stability_margin.destabilised:
            return {}
        return {p.name: float(v) for p, v in zip(self.parameters, values, strict=True)}

    @property
    def worst_values(self) -> dict[str, float]:
        """The destabilising parameter values in physical units."""
        by_name = {p.name: p for p in self.parameters}
        return {n: by_name[n].value(d) for n, d in self.worst_delta.items()}

    @property
    def worst_parameters(self) -> dict[str, float | None]:
        """Relative change (value / nominal - 1) of each parameter in the destabilising
        perturbation, e.g. ``{"hub.inertia.x": -0.1016}``; None for a zero nominal or an angle
        (its turn is ``worst_values`` minus the nominal, deg)."""
        by_name = {p.name: p for p in self.parameters}
        out: dict[str, float | None] = {}
        for n, value in self.worst_values.items():
            p = by_name[n]
            out[n] = (value - p.nominal) / p.nominal if p.nominal != 0 and not p.angle else None
        return out

    @property
    def unmodelled_size(self) -> float | None:
        """Largest singular value of the destabilising unmodelled-dynamics block (None if none)."""
        blocks = self.stability_margin.complex_blocks
        if not blocks or not self.stability_margin.destabilised:
            return None
        return float(max(np.linalg.norm(b, 2) for b in blocks))

    @property
    def critical_eigenvalue(self) -> complex:
        """Pole of the loop closed with the destabilising perturbation nearest j omega_c."""
        return self.stability_margin.pole

    @property
    def distance_to_j_omega(self) -> float:
        """|critical eigenvalue - j omega_critical|, rad/s: ~0 when the worst case is verified."""
        return self.stability_margin.pole_distance

    def plot(self, ax: Axes | None = None) -> Figure:
        """Draw the paper's Figure 7: mu bounds of RS and RP, and NP, over frequency, with the
        certified robust stability margin.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; a new figure (no GUI) when omitted.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from flexsat.robustness.figure import mu_plot

        return mu_plot(self, ax)

    def as_dict(self) -> dict[str, Any]:
        """The certified margin, the peaks on the grid, for JSON."""
        rs = self.robust_stability
        margin = self.stability_margin
        relative = self.worst_parameters
        return {
            "spacecraft": self.name,
            "note": self.note,
            "loop": self.loop,
            "robust_stability": {
                "margin_bounds": list(margin.margin_bounds),
                "margin_gap": margin.gap,
                "robust_stable": self.robust_stable,
                "critical_frequency": margin.critical_frequency,
                "worst_parameters": relative,
                "worst_perturbation": {
                    name: {
                        "delta": delta,
                        "value": self.worst_values[name],
                        "relative_change": relative[name],
                    }
                    for name, delta in self.worst_delta.items()
                },
                "unmodelled_size": self.unmodelled_size,
                "worst_physical": self.unphysical is None,
                "worst_unphysical_reason": self.unphysical,
                # the destabilising unmodelled-dynamics block (w = Delta z, complex entries as
                # [re, im]), None without one
                "unmodelled_block": margin.complex_blocks[0]
                if margin.complex_blocks and margin.destabilised
                else None,
                "certified_peak_upper": margin.mu_peak_bound,
                "verification": {
                    "eigenvalue": margin.pole,
                    "distance_to_j_omega": margin.pole_distance,
                },
                "grid": _peaks(rs),
            },
            "nominal_performance": _peaks(self.nominal_performance),
            "robust_performance": _peaks(self.robust_performance),
        }


def _peaks(response: MuResponse) -> dict[str, float]:
    return {
        "peak_upper": response.peak_upper,
        "peak_lower": response.peak_lower,
        "frequency": response.peak_frequency,
    }


def study(
    params: SpacecraftParams,
    kinds: Sequence[str],
    gain: np.ndarray | LoopController,
    options: RobustnessOptions,
    *,
    name: str = "",
    note: str | None = None,
    progress: Callable[[str], None] | None = None,
    progress_mode: ProgressMode = "silent",
    pool: WorkerPool | None = None,
) -> RobustnessStudy:
    """RS, NP and RP of the spacecraft closed by its controller, and its certified RS margin.

    Parameters
    ----------
    params : SpacecraftParams
        The model (its values are replaced by the parameters' nominal values).
    kinds : sequence of str
        Coordinate kinds (``Spacecraft.coordinate_kinds``), for the performance weights.
    gain : ndarray, shape (3, 2 nq), or LoopController
        State feedback u = K x, N m per state unit; or the continuous controller that flies
        (:func:`flexsat.design.loop.loop_controller`: output feedback, observer-based, with
        integrators), whose states then join the uncertain loop.
    options : RobustnessOptions
        The ``[robustness]`` section.
    name, note : str, optional
        For the result.
    progress : callable, optional
        Called with a short message before each sweep (e.g. a stderr printer).
    progress_mode : {"silent", "auto", "bar", "lines"}, optional
        The progress display (:func:`flexsat.progress.progress`) inside each mu sweep, counting
        frequencies; silent by default.
    pool : flexsat.processes.WorkerPool, optional
        Another process for the robust performance sweep (the costliest: the largest
        structure), which then runs beside the robust stability sweep and its margin here
        (without a progress display of its own) when the grid's frequencies times the real
        scalars' channels times the loop's states reach :data:`PARALLEL_WORK`; the same
        results as without it.

    Returns
    -------
    RobustnessStudy

    Raises
    ------
    InputError
        When the nominal closed loop is not asymptotically stable (mu-analysis needs an
        asymptotically stable loop) or a parameter has no exact LFT.

    Examples
    --------
    The minisat example's unmodelled dynamics and performance weights, on a coarse grid:

    >>> import dataclasses
    >>> import numpy as np
    >>> from flexsat import study
    >>> from flexsat.design import design
    >>> from flexsat.robustness import study as robustness_study
    >>> minisat = study.load(study.bundled_example("minisat.toml"))
    >>> gain = design(minisat.spacecraft, minisat.design).gain
    >>> options = dataclasses.replace(minisat.robustness, omega=np.logspace(-2, 3, 30))
    >>> result = robustness_study(
    ...     minisat.config.params, minisat.spacecraft.coordinate_kinds, gain, options
    ... )
    >>> rs = result.robust_stability
    >>> bool(0 < rs.peak_lower <= rs.peak_upper < 1)
    True
    >>> round(result.nominal_performance.peak_upper, 2)
    0.71
    """
    lft, _ = parameter_lft(params, options.parameters)
    loop = uncertain_loop(lft, kinds, gain, options)
    poles = np.linalg.eigvals(np.asarray(loop.system.A))
    if not asymptotically_stable(poles):
        # The least damped pole, the one that fails the test.
        worst = poles[np.argmax(poles.real / np.maximum(np.abs(poles), np.finfo(float).tiny))]
        raise InputError(
            f"the nominal closed loop is not asymptotically stable (pole {worst:.4g}, damping "
            f"ratio {-worst.real / max(abs(worst), np.finfo(float).tiny):.2g}); robust "
            "stability needs a stable loop: give the panels some damping "
            f'({SECTION}.parameters."panels.damping_ratio" nominal) or check the design'
        )
    uncertainty = ("w_real", "w_unmodelled")
    rs_blocks = loop.real_blocks + ([[3, 3]] if loop.size("w_unmodelled") else [])
    rs_sys = loop.channels(outputs=("z_real", "z_unmodelled"), inputs=uncertainty)
    if not rs_blocks:
        raise InputError(f"{SECTION}: no uncertainty given (parameters or unmodelled)")
    performance = [3, loop.size("errors")]
    rp_blocks = [*rs_blocks, performance]
    omega = options.omega
    say = progress or (lambda message: None)
    rp_job = None
    real_channels = sum(abs(rows) for rows, _ in loop.real_blocks)
    work = omega.size * real_channels * loop.system.nstates
    if pool is not None and work >= PARALLEL_WORK:
        # a control.StateSpace does not pickle: the worker gets its matrices
        matrices = tuple(np.asarray(m) for m in (loop.system.A, loop.system.B, loop.system.C))
        rp_job = pool.submit(
            _sweep_matrices,
            (*matrices, np.asarray(loop.system.D)),
            rp_blocks,
            omega,
            options.scalings,
        )
        say("robust performance: in another process")
    say(f"robust stability: {len(rs_blocks)} blocks, {omega.size} frequencies")
    with _sweep_progress("robust stability", omega.size, progress_mode) as report:
        rs = mu_response(
            rs_sys,
            rs_blocks,
            omega,
            scalings=options.scalings,
            stop_fraction=STOP_FRACTION,
            progress=report,
        )
    say("robust stability margin (certified over all frequencies)")
    margin = robust_stability_margin(
        rs_sys, rs_blocks, omega=margin_grid(rs), scalings=options.scalings
    )
    np_sys = loop.channels(outputs=("errors",), inputs=("disturbance",))
    say("nominal performance")
    with _sweep_progress("nominal performance", omega.size, progress_mode) as report:
        nominal = mu_response(np_sys, [performance], omega, progress=report)
    if rp_job is not None:
        say("robust performance: waiting for the other process")
        rp = rp_job.result()
    else:
        say("robust performance")
        with _sweep_progress("robust performance", omega.size, progress_mode) as report:
            rp = mu_response(
                loop.system,
                rp_blocks,
                omega,
                scalings=options.scalings,
                stop_fraction=STOP_FRACTION,
                progress=report,
            )
    uncertain = tuple(p for p in options.parameters if p.spread > 0)
    result = RobustnessStudy(
        loop=getattr(gain, "loop", STATE_FEEDBACK),
        name=name,
        parameters=uncertain,
        robust_stability=rs,
        nominal_performance=nominal,
        robust_performance=rp,
        stability_margin=margin,
        note=note,
    )
    unphysical = None
    if result.worst_values:
        try:
            perturb(params, {p.name: p.nominal for p in options.parameters} | result.worst_values)
        except InputError as exc:
            unphysical = str(exc)
    return dataclasses.replace(result, unphysical=unphysical)


def _sweep_matrices(
    matrices: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    blocks: Sequence[Sequence[int]],
    omega: np.ndarray,
    scalings: str,
) -> MuResponse:
    """:func:`flexsat.robust.mu_response` of the system with state-space matrices
    ``(A, B, C, D)``: what a worker process is sent (a ``control.StateSpace`` does not pickle).

    Parameters
    ----------
    matrices : tuple of ndarray
        A (n, n), B (n, m), C (p, n), D (p, m) of the continuous-time M(s).
    blocks : sequence of (int, int)
        Block structure (:func:`flexsat.robust.mu`'s convention).
    omega : ndarray
        Frequency grid, rad/s (refined at the peaks).
    scalings : {"full", "diagonal"}
        Scalings of repeated scalars.

    Returns
    -------
    MuResponse
    """
    import control

    return mu_response(
        control.ss(*matrices), blocks, omega, scalings=scalings, stop_fraction=STOP_FRACTION
    )


def margin_grid(rs: MuResponse, band: float = MARGIN_BAND) -> np.ndarray:
    """Where :func:`flexsat.robust.robust_stability_margin` starts: the RS sweep's
    frequencies whose upper bound is within ``band`` of its peak, and their neighbours.

    The margin's lower bound does not rest on its start grid: its D-G certificates prove
    mu <= beta on whole frequency intervals, and it adds frequencies wherever they leave gaps
    until [0, inf] is covered. Started from the whole sweep it computes mu and a certificate
    at every point again (on eosat 305 of them, 4x the cost of the sweep itself), although one
    certificate far below the peak covers decades. Started from the peak's neighbourhood the
    certified level is set by the same peak, and the destabilising perturbation is refined
    between the same neighbours of the lower bound's largest maxima (every point whose lower
    bound is above ``band`` of the peak is kept, with both neighbours).

    Parameters
    ----------
    rs : MuResponse
        The robust-stability sweep.
    band : float, optional
        Fraction of the peak upper bound above which a frequency is kept, 0 < band <= 1.

    Returns
    -------
    ndarray, shape (k,)
        Frequencies, rad/s, sorted (all of them when mu is 0 everywhere).
    """
    near = rs.upper >= band * rs.peak_upper
    keep = near.copy()
    keep[:-1] |= near[1:]
    keep[1:] |= near[:-1]
    return rs.omega[keep]


@contextmanager
def _sweep_progress(
    description: str, total: int, mode: ProgressMode
) -> Iterator[Callable[[int, int], None]]:
    """A ``progress(done, total)`` callback for :func:`mu_response` drawing the progress display
    (the sweep's total grows as it refines its peaks)."""
    with progress_display(total, description, "frequencies", mode=mode) as bar:

        def report(done: int, known: int) -> None:
            if known != bar.total:
                bar.set_total(known)
            if done > bar.completed:
                bar.advance(done - bar.completed)

        yield report


def analyse(
    path: str | Path,
    progress: Callable[[str], None] | None = None,
    progress_mode: ProgressMode = "silent",
) -> RobustnessStudy:
    """Read a config, design its controller, and run the robustness study.

    Parameters
    ----------
    path : str or Path
        Config with ``[design]`` and ``[robustness]`` sections.
    progress : callable, optional
        Called with a short message at each step.
    progress_mode : {"silent", "auto", "bar", "lines"}, optional
        The progress display inside the mu sweeps.

    Returns
    -------
    RobustnessStudy
        On the continuous loop that flies (:func:`flexsat.design.loop.study_controller`: with
        ``[sensors]`` the observer-based controller, with integral action its integrators).
    """
    from flexsat.design import design
    from flexsat.design.loop import study_controller
    from flexsat.study import load

    loaded = load(path).require("design", SECTION)
    sc = loaded.spacecraft
    if progress:
        progress("designing the controller ([design])")
    controller = study_controller(loaded, design(sc, loaded.design))
    if progress:
        progress(f"loop: {controller.loop}")
    return study_config(loaded, controller, progress=progress, progress_mode=progress_mode)


def study_config(
    loaded: Study,
    gain: np.ndarray | LoopController,
    options: RobustnessOptions | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    progress_mode: ProgressMode = "silent",
    pool: WorkerPool | None = None,
) -> RobustnessStudy:
    """:func:`study` of a loaded config's spacecraft (its model, coordinate kinds, name and
    note) closed by ``gain``.

    Parameters
    ----------
    loaded : flexsat.study.Study
        The config (:func:`flexsat.study.load`), with ``[robustness]`` unless ``options``.
    gain : ndarray, shape (3, 2 nq), or LoopController
        As :func:`study` takes it.
    options : RobustnessOptions, optional
        Instead of the config's ``[robustness]`` (e.g. on a coarser grid).
    progress, progress_mode, pool : optional
        As :func:`study` takes them.

    Returns
    -------
    RobustnessStudy
    """
    sc = loaded.spacecraft
    return study(
        loaded.config.params,
        sc.coordinate_kinds,
        gain,
        loaded.robustness if options is None else options,
        name=sc.name,
        note=sc.note,
        progress=progress,
        progress_mode=progress_mode,
        pool=pool,
    )
