"""The search of ``flexsat tune``: the paper's trial-and-error loop, automated (issue 15 item 3).

The free choices of the design (:class:`Choice`) are drawn at random, deterministically for a
seed, inside the region the requirements allow: each axis's eigenvalue from its settling time
and overshoot (damping ratio at least that of the overshoot, natural frequency from the slowest
that meets the settling time up to ``max_speed`` times it), the panel modes kept or damped to a
ratio, each axis's decoupling set, the EA method. Candidate 0 is the config's own ``[design]``
(the one-pass design). Each candidate goes through the checks in order of cost and stops at the
first that fails:

1. ``design``: the eigenstructure assignment (without YT's comparison), the closed loop's
   stability and the panel damping (``min_damping``);
2. ``manoeuvre``: the configured manoeuvre on each axis, as ``flexsat run`` flies it (nonlinear
   and saturated when ``[simulation]`` says so), all candidates of a batch at once by
   :func:`flexsat.sim.simulate_batch` for steps (one :func:`flexsat.sim.simulate` each for
   slews): settling, overshoot, steady-state error, coupling, panel tips, wheels;
3. ``finalist``: for the best candidates only, the loop margins (continuous and, with
   ``[implementation]``, sampled) and the certified robust stability margin
   (:func:`flexsat.robust.robust_stability_margin` alone: no RS / NP / RP sweep, unless
   ``max_mu_rp`` is required, which needs the whole study).

A candidate is feasible when every requirement checked passes; the campaign's
``max_failure_probability`` is never checked here (listed as not checked).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.design.options import SETTLING_FACTOR, DesignOptions, Requirement
from flexsat.errors import InputError
from flexsat.names import AXES, COORDINATE_KINDS
from flexsat.progress import ProgressMode, progress
from flexsat.requirements import ManoeuvreResult, Verdict, check_requirements
from flexsat.sim.integrators import TOO_MANY_STEPS
from flexsat.tune.options import OBJECTIVES, TuneOptions
from flexsat.tune.result import Candidate, Choice, TuneResult

if TYPE_CHECKING:
    from flexsat.design.result import Design
    from flexsat.study import Study

__all__ = [
    "BATCH",
    "CHEAP_FRACTION",
    "LINEAR_TORQUE_FACTOR",
    "MANOEUVRE_STEPS",
    "robust_stability",
    "tune",
]

BATCH = 8
"""Candidates drawn and designed together; their linear screen is one
:func:`flexsat.sim.simulate_batch`, their nonlinear steps one batch per candidate (the clock is
read between candidates)."""

MANOEUVRE_STEPS = 2000
"""Integrator steps allowed per candidate manoeuvre (``simulate_batch(max_steps=)``): four times
what eosat's designs within the wheel limits need for its 200 s (500 steps suffice); a stiffer
loop, a high gain chattering at the wheel limits, stops there and is rejected with its reason
instead of holding up its batch for minutes (on eosat one candidate with ||K|| = 4.5e6 took
280 s of a 120 s budget)."""

LINEAR_TORQUE_FACTOR = 10.0
"""A candidate whose linear, unsaturated step asks more than this times a wheel's torque limit
(or leaves the model's bounds) is not flown: its saturated manoeuvre is a high gain chattering
at the limits, which the integrator resolves in minutes (on eosat such candidates had gains of
1e5 to 5e6 and asked 100 to 1,300 times the limit; every other candidate at most 3.6 times)."""

CHEAP_FRACTION = 0.6
"""Share of the budget spent drawing candidates and giving them the cheap checks until the
first finalist's checks have been timed (it is checked as soon as one passes the cheap ones);
then drawing goes on while the finalists still to check fit in what is left."""

_DAMPING_RANGE = (0.02, 0.5)
"""Panel damping ratios tried when the panel modes are moved (log-uniform)."""

_MAX_DAMPING = 0.95
"""Largest attitude damping ratio tried."""


def robust_stability(study: Study, gain: Any) -> Any:
    """The certified robust stability margin of the loop closed by ``gain``, and nothing else.

    The cheapest certified check of ``max_mu_rs`` / ``min_stability_margin``: the margin's own
    frequency search (:func:`flexsat.robust.robust_stability_margin`, its default grid around
    the loop's poles, refined where the certificates leave gaps) without the RS / NP / RP sweeps
    of :func:`flexsat.robustness.study` (on eosat 9 s instead of about 80 s).

    Parameters
    ----------
    study : Study
        With ``[robustness]`` (the uncertainty).
    gain : ndarray, shape (3, 2 nq), or LoopController
        State feedback u = K x, N m per state unit, or the controller that flies
        (:func:`flexsat.design.loop.study_controller`: with ``[sensors]`` the observer-based
        one), as :func:`flexsat.robustness.uncertain_loop` takes it.

    Returns
    -------
    flexsat.robust.StabilityMargin

    Raises
    ------
    InputError
        When the nominal loop is not asymptotically stable (no margin to certify).
    """
    from flexsat.robust import robust_stability_margin
    from flexsat.robustness import parameter_lft, uncertain_loop
    from flexsat.stability import asymptotically_stable

    options = study.robustness
    lft, _ = parameter_lft(study.config.params, options.parameters)
    loop = uncertain_loop(lft, study.spacecraft.coordinate_kinds, gain, options)
    if not asymptotically_stable(np.linalg.eigvals(np.asarray(loop.system.A))):
        raise InputError("the nominal closed loop is not asymptotically stable")
    blocks = loop.real_blocks + ([[3, 3]] if loop.size("w_unmodelled") else [])
    if not blocks:
        raise InputError("robustness: no uncertainty given (parameters or unmodelled)")
    system = loop.channels(outputs=("z_real", "z_unmodelled"), inputs=("w_real", "w_unmodelled"))
    return robust_stability_margin(system, blocks, scalings=options.scalings)


def _decoupling_sets(base: DesignOptions, search: bool) -> dict[str, list[tuple[str, ...]]]:
    """Per axis the decoupling sets tried: the configured one first, then (``search``)
    variants of it."""
    sets = {}
    for axis in AXES:
        own = tuple(base.decoupling.get(axis, ()))
        if not search:
            sets[axis] = [own]
            continue
        panels = tuple(k for k in ("bending", "torsion") if k != axis)
        attitude = tuple(k for k in own if k in AXES)
        variants = [
            own,
            tuple(k for k in COORDINATE_KINDS if k in own or k in panels),
            panels,
            tuple(k for k in own if k not in AXES),
            (*attitude, *(k for k in panels if k not in attitude)),
            (),
        ]
        sets[axis] = list(dict.fromkeys(variants))
    return sets


def _eigenvalue(
    rng: np.random.Generator, study: Study, axis: str, base: complex, options: TuneOptions
) -> complex:
    """An axis eigenvalue inside the region its requirements allow (see the module)."""
    wanted = study.requirements.axes.get(axis) if study.requirements is not None else None
    settling = None if wanted is None else wanted.settling_time
    overshoot = None if wanted is None else wanted.overshoot
    if settling is None and overshoot is None:
        radius = options.eigenvalue_tolerance * math.sqrt(rng.random())
        z = base * (1.0 + radius * complex(math.cos(a := 2 * math.pi * rng.random()), math.sin(a)))
        return complex(min(z.real, -1e-12), max(z.imag, 1e-12))
    low = Requirement(1.0, overshoot).damping if overshoot else 0.5
    zeta = low + (max(_MAX_DAMPING, low) - low) * rng.random()
    slowest = SETTLING_FACTOR / (zeta * settling) if settling else abs(base)
    omega = slowest * options.max_speed ** rng.random()
    return omega * complex(-zeta, math.sqrt(max(1.0 - zeta**2, 0.0)))


def _draw(
    rng: np.random.Generator,
    study: Study,
    base: DesignOptions,
    options: TuneOptions,
    sets: Mapping[str, Sequence[tuple[str, ...]]],
) -> Choice:
    eigenvalues = {
        axis: _eigenvalue(rng, study, axis, complex(base.eigenvalues[axis]), options)
        for axis in AXES
    }
    keep = bool(rng.random() < 0.3)
    low, high = np.log10(_DAMPING_RANGE)
    damping = float(10 ** (low + (high - low) * rng.random()))
    decoupling = {axis: sets[axis][int(rng.integers(len(sets[axis])))] for axis in AXES}
    method = options.methods[int(rng.integers(len(options.methods)))]
    return Choice(
        eigenvalues=eigenvalues,
        keep_bending=keep,
        bending_damping=base.bending_damping if keep else round(damping, 4),
        decoupling=decoupling,
        method=method,
    )


def _normalised(verdict: Verdict) -> float:
    """The tightest requirement: the smallest margin / |target| (negative: it fails; -1 for a
    requirement that could not be measured, e.g. an axis that never settled)."""
    worst = math.inf
    for r in verdict.requirements:
        if r.passed is None:
            continue
        if r.margin is None:
            value = -1.0
        elif isinstance(r.target, str) or r.target == 0:
            value = r.margin
        else:
            value = r.margin / abs(r.target)
        worst = min(worst, value)
    return worst


@dataclass
class _Work:
    """One candidate on its way through the checks."""

    index: int
    choice: Choice
    design: Design | None = None
    manoeuvres: list[ManoeuvreResult] = dataclasses.field(default_factory=list)
    verdict: Verdict | None = None
    stage: str = "design"
    error: str | None = None
    gain_norm: float = math.nan
    wheel_torque: float = math.nan
    stability_margin: float = math.nan
    seconds: float = math.nan

    def objective(self, name: str) -> float:
        return {
            "gain_norm": self.gain_norm,
            "wheel_torque": self.wheel_torque,
            "stability_margin": self.stability_margin,
        }[name]

    def record(self, name: str, feasible: bool) -> Candidate:
        verdict = self.verdict
        return Candidate(
            index=self.index,
            choice=self.choice,
            stage=self.stage,
            verdict=verdict,
            feasible=feasible,
            objective=self.objective(name),
            gain_norm=self.gain_norm,
            tightest=_normalised(verdict) if verdict is not None else -math.inf,
            seconds=self.seconds,
            error=self.error,
        )


class _Search:
    """The state of one search: the study, the clock and the candidates so far."""

    def __init__(self, study: Study, options: TuneOptions, seed: int, budget: float) -> None:
        self.study = study
        self.options = options
        self.base = study.design
        self.rng = np.random.default_rng(seed)
        self.sets = _decoupling_sets(self.base, options.decoupling == "search")
        self.budget = budget
        self.start = time.perf_counter()
        self.done: list[_Work] = []
        self.first_feasible: float | None = None
        # the one-pass design's largest Table 3 coupling, which "keep" may not exceed
        self.decoupling_limit = math.inf
        # the largest multiple of a wheel's torque limit the one-pass design's linear step asks
        self.linear_torque = 1.0

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def draw(self, index: int) -> Choice:
        if index == 0:
            b = self.base
            return Choice(
                eigenvalues={a: complex(b.eigenvalues[a]) for a in AXES},
                keep_bending=b.keep_bending,
                bending_damping=b.bending_damping,
                decoupling={a: tuple(b.decoupling.get(a, ())) for a in AXES},
                method=b.method,
            )
        return _draw(self.rng, self.study, self.base, self.options, self.sets)

    def check(self, work: _Work, **results: Any) -> bool:
        """Check the requirements on what ``work`` has; False (and stop it) when one fails."""
        work.verdict = check_requirements(
            self.study.requirements,
            design=work.design,
            manoeuvres=work.manoeuvres or None,
            **results,
        )
        work.seconds = self.elapsed()
        return work.verdict.passed is not False

    def design_stage(self, work: _Work) -> bool:
        from flexsat.design import design
        from flexsat.ea import EigenstructureError

        try:
            work.design = design(
                self.study.spacecraft, work.choice.options(self.base), pole_placement=False
            )
        except (InputError, EigenstructureError) as exc:
            work.error = f"design: {exc}"
            work.seconds = self.elapsed()
            return False
        work.gain_norm = float(work.design.gain_norm)
        worst = max((c.ea for c in work.design.decoupling), default=0.0)
        if work.index == 0:
            self.decoupling_limit = worst
        elif self.options.decoupling == "keep" and worst > self.decoupling_limit * (1 + 1e-9):
            work.error = (
                f"design: its decoupling (largest coupling {worst:.3g}) is worse than the "
                f"one-pass design's ({self.decoupling_limit:.3g})"
            )
            work.seconds = self.elapsed()
            return False
        if not work.design.stable:
            work.error = "design: the closed loop is unstable"
            work.seconds = self.elapsed()
            return False
        unstable = self._sampled_loop_unstable(work.design)
        if unstable:
            # the flight software's loop diverges: no manoeuvre to fly (and a gain too fast
            # for the sample rate makes the saturated simulation stiff: minutes of wasted budget)
            work.error = f"design: {unstable}"
            work.seconds = self.elapsed()
            return False
        return self.check(work)

    def _sampled_loop_unstable(self, design: Any) -> str:
        """With ``[implementation]``: why the sampled loop that flies (the digital controller,
        through the observer with ``[sensors]``) is unstable, or "" when it is stable (or the
        study has no implementation)."""
        from flexsat.design.loop import study_controller

        study = self.study
        if study.implementation is None:
            return ""
        controller = study_controller(study, design, digital=True)
        a, b = study.spacecraft.state_matrices()
        radius = float(np.max(np.abs(controller.eigenvalues(a, b))))
        if radius < 1.0:
            return ""
        return (
            f"the sampled loop ({controller.loop}, T = {controller.sample_time:g} s) is unstable "
            f"(largest |z| = {radius:.4g})"
        )

    def manoeuvre_stage(self, batch: Sequence[_Work]) -> None:
        """Fly the configured manoeuvre on every axis for each candidate of ``batch``."""
        if not batch:
            return
        options = self.study.simulation
        fly = self._steps if options.profile == "step" else self._slews
        if options.profile == "step":
            self._linear_screen(batch)
        for work in batch:
            if work.error is not None:
                continue
            # one candidate at a time (its three axes together), the clock read between them:
            # a stiff candidate's seconds cannot be known beforehand
            if self.elapsed() >= self.budget:
                work.error = "manoeuvre: not flown, the search budget was spent"
                work.seconds = self.elapsed()
                continue
            fly([work])
        for work in batch:
            if work.error is not None:
                continue
            work.stage = "manoeuvre"
            used = [
                float(np.max(np.asarray(m.metrics.peak_torque) / np.asarray(m.max_torque)))
                for m in work.manoeuvres
            ]
            work.wheel_torque = max(used) if used else math.nan
            self.check(work)

    def _fly(self, metrics: Any, axis: str) -> ManoeuvreResult:
        options = self.study.simulation
        return ManoeuvreResult.from_metrics(
            metrics,
            axis,
            options.profile,
            wheels=self.study.spacecraft.wheels,
            nonlinear=options.nonlinear,
            saturation=options.saturation,
        )

    def _linear_screen(self, batch: Sequence[_Work]) -> None:
        """Each candidate's step on every axis on the linear model without saturation (exact,
        milliseconds): out with those that leave the model's bounds or ask more than
        ``LINEAR_TORQUE_FACTOR`` times a wheel's limit and that many times what the one-pass
        design asks (the paper's own design asks 288 times its 0.1 N m wheels: a design that
        saturates by choice is not screened out, only one far beyond it). The one-pass design
        (candidate 0) is always flown."""
        sc, options = self.study.spacecraft, self.study.simulation
        if sc.wheels is None or not batch:
            return
        limit = np.asarray(sc.wheels.max_torque, dtype=float)
        runs, result = self._fly_steps(
            batch, nonlinear=False, **{**options.integration, "saturation": False}
        )
        peak = np.asarray(result.metrics.peak_torque, dtype=float).reshape(len(runs), -1)
        # per candidate: the largest multiple of a wheel's limit over its axes (inf where a run
        # leaves the model's bounds), and on which axis
        asks: dict[int, tuple[float, str, str]] = {}
        for i, (work, axis) in enumerate(runs):
            ratio = float(np.max(peak[i] / limit)) if result.status[i] == 0 else math.inf
            ratio = ratio if ratio == ratio else math.inf
            if result.status[i]:
                why = result.messages[i]
            else:
                why = f"{ratio:.3g}" if math.isfinite(ratio) else "became non-finite"
            if ratio > asks.get(id(work), (-math.inf,))[0]:
                asks[id(work)] = (ratio, axis, why)
        for work in batch:
            ratio, axis, why = asks[id(work)]
            if work.index == 0:
                self.linear_torque = ratio if math.isfinite(ratio) else 1.0
                continue
            allowed = LINEAR_TORQUE_FACTOR * max(1.0, self.linear_torque)
            if work.error is not None or ratio <= allowed:
                continue
            asked = (
                why
                if not math.isfinite(ratio)
                else (
                    f"asks {why} times a wheel's torque limit (at most {allowed:.3g} times: "
                    f"{LINEAR_TORQUE_FACTOR:g} times the limit and the one-pass design's "
                    f"{self.linear_torque:.3g})"
                )
            )
            work.error = f"{axis} manoeuvre: not flown, its linear unsaturated step {asked}"
            work.seconds = self.elapsed()

    def _fly_steps(self, batch: Sequence[_Work], **settings: Any) -> tuple[list, Any]:
        """Every candidate's step on each axis in one :func:`flexsat.sim.simulate_batch` (with
        ``settings``): the runs (candidate, axis) and their result."""
        from flexsat import sim
        from flexsat.spacecraft import stack_arrays

        sc, step = self.study.spacecraft, self.study.simulation.step
        runs = [(work, axis) for work in batch for axis in AXES]
        references = np.zeros((len(runs), 3))
        for i, (_, axis) in enumerate(runs):
            references[i, AXES.index(axis)] = step
        integral = [w.design.integral_gain for w, _ in runs]
        # a candidate whose run blows up overflows on its way out: flagged by its status
        with np.errstate(over="ignore", invalid="ignore"):
            result = sim.simulate_batch(
                stack_arrays([sc.arrays] * len(runs)),
                np.stack([w.design.gain for w, _ in runs]),
                references,
                nominal=sc,
                integral=None if integral[0] is None else np.stack(integral),
                max_steps=MANOEUVRE_STEPS,
                **settings,
            )
        return runs, result

    def _steps(self, batch: Sequence[_Work]) -> None:
        from flexsat import sim

        options = self.study.simulation
        runs, result = self._fly_steps(batch, nonlinear=options.nonlinear, **options.integration)
        for i, (work, axis) in enumerate(runs):
            if result.status[i] != 0:
                why = result.messages[i]
                if result.status[i] == TOO_MANY_STEPS:
                    why += f" ({MANOEUVRE_STEPS} steps: too stiff a loop to fly)"
                work.error = f"{axis} manoeuvre: {why}"
                work.seconds = self.elapsed()
                continue
            metrics = sim.StepMetrics(
                **{
                    f.name: np.asarray(getattr(result.metrics, f.name))[i]
                    for f in dataclasses.fields(result.metrics)
                    if f.name != "wheels"
                },
                wheels=result.metrics.wheels,
            )
            work.manoeuvres.append(self._fly(metrics, axis))

    def _slews(self, batch: Sequence[_Work]) -> None:
        from flexsat import sim

        sc, options = self.study.spacecraft, self.study.simulation
        for work in batch:
            for axis in AXES:
                angles = np.zeros(3)
                angles[AXES.index(axis)] = options.step
                try:
                    response = sim.simulate(
                        sc,
                        work.design,
                        reference=options.manoeuvre(sc, angles),
                        nonlinear=options.nonlinear,
                        **options.integration,
                    )
                except InputError as exc:
                    work.error = f"{axis} manoeuvre: {exc}"
                    work.seconds = self.elapsed()
                    break
                work.manoeuvres.append(self._fly(sim.step_metrics(response), axis))

    def finalist_stage(self, work: _Work) -> bool:
        """The expensive checks: margins and robust stability; True when feasible."""
        from flexsat.design.loop import study_controller
        from flexsat.robustness import loop_margins

        study = self.study
        wanted = study.requirements
        work.stage = "finalist"
        results: dict[str, Any] = {}
        margins_wanted = any(
            getattr(wanted, k) is not None
            for k in ("min_disk_margin", "min_gain_margin_db", "min_phase_margin_deg")
        )
        if margins_wanted:
            location = wanted.disk_margin_location
            where = ("input", "output") if location == "any" else (location,)
            loops = []
            kinds = [None] if study.implementation is None else [None, study.implementation]
            for implementation in kinds:
                # the continuous loop first: the sampled one (dearer) only if it passes
                # the loop that flies (with [sensors] the observer-based controller), as
                # flexsat margins and flexsat run analyse it
                controller = study_controller(
                    study, work.design, digital=implementation is not None
                )
                loops.append(
                    loop_margins(
                        study.config.params,
                        controller,
                        study.robustness,
                        name=study.spacecraft.name,
                        implementation=implementation,
                        locations=where,
                    )
                )
                results["margins"] = list(loops)
                if not self.check(work, **results):
                    return False
        robust_wanted = any(
            getattr(wanted, k) is not None
            for k in ("max_mu_rs", "min_stability_margin", "max_mu_rp")
        )
        if (robust_wanted or self.options.objective == "stability_margin") and (
            study.robustness is not None
        ):
            try:
                if wanted.max_mu_rp is not None:
                    from flexsat.robustness import study as robustness_study

                    found = robustness_study(
                        study.config.params,
                        study.spacecraft.coordinate_kinds,
                        study_controller(study, work.design),
                        study.robustness,
                    )
                    results["robustness"] = found
                    margin = found.stability_margin
                else:
                    margin = robust_stability(study, study_controller(study, work.design))
                    results["stability_margin"] = margin
            except InputError as exc:
                work.error = f"robust stability: {exc}"
                work.seconds = self.elapsed()
                return False
            work.stability_margin = float(margin.margin_bounds[0])
        return self.check(work, **results) and work.verdict.passed is True


def _ranked(works: Sequence[_Work], objective: str) -> list[_Work]:
    """Best first: by the objective (the cheap-stage tightest margin for one known only to the
    finalists), the candidate's index breaking ties."""
    if objective == "stability_margin":
        return sorted(works, key=lambda w: (-_normalised(w.verdict), w.index))
    sign = 1.0 if OBJECTIVES[objective] == "min" else -1.0
    return sorted(works, key=lambda w: (sign * w.objective(objective), w.index))


def tune(
    study: Study,
    options: TuneOptions | None = None,
    *,
    budget: float = 120.0,
    seed: int | None = None,
    max_candidates: int | None = None,
    progress_mode: ProgressMode = "auto",
) -> TuneResult:
    """Search the design's free choices for one that meets every requirement, then improve it.

    Parameters
    ----------
    study : Study
        From :func:`flexsat.study.load`, with ``[design]`` (the starting point and the fixed
        choices: feedback, integral action, fit tolerance) and ``[requirements]``.
    options : TuneOptions, optional
        ``[tune]``; the config's (or the defaults) when omitted.
    budget : float, optional
        Seconds for the whole search, finalists' checks included (default 120 s).
    seed : int, optional
        Overrides ``options.seed``: the same seed (and the same number of candidates) gives the
        same search.
    max_candidates : int, optional
        Stop drawing after this many candidates (the one-pass design counted), also within the
        budget: with it the search no longer depends on the machine's speed.
    progress_mode : {"auto", "bar", "lines", "silent"}, optional
        Progress display on stderr (:func:`flexsat.progress.progress`), in seconds of budget.

    Returns
    -------
    TuneResult
        The winner (the feasible candidate with the best objective) or, when none is feasible,
        the best compromise (the tightest requirement least violated) and the requirements
        that block it; every candidate's choices, requirements and objective.

    Raises
    ------
    ConfigError
        When the config has no ``[design]`` or no ``[requirements]``.
    InputError
        For a budget that is not a positive number of seconds.
    """
    study.require("design", "requirements")
    if not (math.isfinite(budget) and budget > 0):
        raise InputError(f"budget = {budget!r}: must be a positive number of seconds")
    if options is None:
        options = study.tune if study.tune is not None else TuneOptions()
    seed = options.seed if seed is None else seed
    search = _Search(study, options, seed, budget)
    passed: list[_Work] = []
    checked: set[int] = set()
    feasible: list[_Work] = []
    index = 0
    total = max(1, math.ceil(budget))
    with progress(total, "flexsat tune", "s of budget", mode=progress_mode) as bar:
        shown = 0

        def tick() -> None:
            nonlocal shown
            now = min(total, int(search.elapsed()))
            if now > shown:
                bar.advance(now - shown)
                shown = now

        cost = 0.0  # the dearest finalist's checks so far, s: none is started that cannot end

        def affordable() -> bool:
            return search.elapsed() + cost < budget

        def finalise(work: _Work) -> None:
            nonlocal cost
            checked.add(work.index)
            begun = search.elapsed()
            ok = search.finalist_stage(work)
            cost = max(cost, search.elapsed() - begun)
            if ok:
                feasible.append(work)
                if search.first_feasible is None:
                    search.first_feasible = work.seconds
            tick()

        batch_cost = 0.0  # the dearest batch so far, s: none is started that cannot end

        def drawing() -> bool:
            """Time for another batch: within the cheap share of the budget until a
            finalist's cost is known, then up to what the finalists still to check need."""
            if cost == 0.0:
                limit = CHEAP_FRACTION * budget
            else:
                limit = budget - cost * max(0, options.finalists - len(checked))
            return search.elapsed() + batch_cost < limit

        while drawing() and (max_candidates is None or index < max_candidates):
            begun = search.elapsed()
            size = BATCH if max_candidates is None else min(BATCH, max_candidates - index)
            batch = [_Work(i, search.draw(i)) for i in range(index, index + size)]
            index += size
            flying = [w for w in batch if search.design_stage(w)]
            search.manoeuvre_stage(flying)
            search.done += batch
            batch_cost = max(batch_cost, search.elapsed() - begun)
            passed += [w for w in flying if w.error is None and w.verdict.passed is not False]
            tick()
            waiting = [w for w in passed if w.index not in checked]
            if not feasible and waiting and affordable():
                # the first feasible design as early as possible: the best cheap passer now
                finalise(_ranked(waiting, options.objective)[0])
        for work in _ranked(passed, options.objective):
            if len(checked) >= options.finalists or not affordable():
                break
            if work.index not in checked:
                finalise(work)
        tick()
    seconds = search.elapsed()
    won = {w.index for w in feasible}
    records = [w.record(options.objective, w.index in won) for w in search.done]
    return TuneResult.from_candidates(
        study,
        records,
        objective=options.objective,
        seed=seed,
        budget=budget,
        seconds=seconds,
        seconds_to_feasible=search.first_feasible,
        finalists_checked=len(checked),
        designs={w.index: w.design for w in search.done if w.design is not None},
    )
