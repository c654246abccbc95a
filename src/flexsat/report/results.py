"""The results of a whole study, typed: what the report's sections read and results.json holds.

Each step of :func:`flexsat.report.study.run_study` leaves its result object here (the modal
analysis, the design, the comparison, the manoeuvres, the mu-analysis); :meth:`StudyResults.as_dict`
turns them into the document of ``results.json`` through each object's own ``as_dict``, and
:meth:`StudyResults.summary` gives the headline figures ``flexsat run --json`` prints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from flexsat.stability import unstable

if TYPE_CHECKING:
    from flexsat.campaign.settings import CampaignSettings
    from flexsat.campaign.summary import CampaignSummary
    from flexsat.design import Design
    from flexsat.design.compare import DesignComparison
    from flexsat.design.digital import DigitalLoop, ImplementationOptions
    from flexsat.design.observer import ObserverController, SensorOptions
    from flexsat.modal import ModalAnalysis
    from flexsat.report.verdict import StudyVerdict
    from flexsat.robustness import LoopMargins, RobustnessStudy
    from flexsat.sim import ManoeuvreResponse, SimulationOptions, StepManoeuvres, StepMetrics
    from flexsat.study import Study

__all__ = [
    "CampaignResults",
    "ImplementationResults",
    "NotComputed",
    "RunInfo",
    "SimulationResults",
    "StudyResults",
]


@dataclass(frozen=True)
class NotComputed:
    """A part of the study without a result, and why.

    Attributes
    ----------
    reason : {"skipped", "failed", "error"}
        ``"skipped"``: not asked for (no config section); ``"failed"``: the EA design's part
        could not be computed (the run's exit code says so); ``"error"``: a comparison design's
        part could not be computed (a result to show, e.g. an unstable loop).
    message : str
        Why, in a sentence.
    """

    reason: Literal["skipped", "failed", "error"]
    message: str

    def as_dict(self) -> dict[str, str]:
        """``{reason: message}``, as results.json has it."""
        return {self.reason: self.message}


@dataclass(frozen=True)
class RunInfo:
    """How the study was run.

    Attributes
    ----------
    config : str
        The config file.
    spacecraft : str
        Its name.
    effective_model : bool
        True when the model has calibrated (effective) orbital terms.
    flexsat_version, python : str
        Versions.
    date : str
        UTC, ISO 8601 to the second.
    elapsed_s : float
        Wall-clock time of the whole study, s.
    step_s : mapping of str to float
        Wall-clock time of each step, s.
    """

    config: str
    spacecraft: str
    effective_model: bool
    flexsat_version: str
    python: str
    date: str
    elapsed_s: float
    step_s: Mapping[str, float]

    def as_dict(self) -> dict[str, Any]:
        """Every field, for results.json."""
        return {
            "config": self.config,
            "spacecraft": self.spacecraft,
            "effective_model": self.effective_model,
            "flexsat_version": self.flexsat_version,
            "python": self.python,
            "date": self.date,
            "elapsed_s": self.elapsed_s,
            "step_s": dict(self.step_s),
        }


@dataclass(frozen=True)
class SimulationResults:
    """The step manoeuvres of the study.

    Attributes
    ----------
    options : SimulationOptions
        ``[simulation]`` (the step size, duration, limits, disturbance).
    ea : StepManoeuvres
        Each axis stepped in turn under the EA gain, linear and nonlinear.
    comparison : mapping
        Design key -> axis -> the nonlinear step's metrics under that design's gain, or
        :class:`NotComputed` when the run blew up.
    """

    options: SimulationOptions
    ea: StepManoeuvres
    comparison: Mapping[str, Mapping[str, StepMetrics | NotComputed]]

    def metrics(self, key: str, axis: str, model: str = "nonlinear") -> StepMetrics | NotComputed:
        """The metrics of one manoeuvre.

        Parameters
        ----------
        key : str
            Design key (``"ea"``, ``"pole_placement"``, ``"lqr"``).
        axis : str
            The stepped axis.
        model : {"nonlinear", "linear"}
            The linear model is simulated for EA only.

        Returns
        -------
        StepMetrics or NotComputed
        """
        if key == "ea":
            return self.ea.metrics[axis][model]
        return self.comparison[key][axis]

    def as_dict(self) -> dict[str, Any]:
        """Options, then design key -> axis -> model -> metrics, for results.json."""
        options = self.options
        return {
            "options": {
                "t_final": options.t_final,
                "step": options.step,
                "dt": options.dt,
                "saturation": options.saturation,
                "disturbance": None if options.disturbance is None else vars(options.disturbance),
            },
            "ea": {
                axis: {model: m.as_dict() for model, m in models.items()}
                for axis, models in self.ea.metrics.items()
            },
            **{
                key: {axis: {"nonlinear": m.as_dict()} for axis, m in axes.items()}
                for key, axes in self.comparison.items()
            },
        }


@dataclass(frozen=True)
class ImplementationResults:
    """The controller as flown: ``[implementation]`` (sampled, delayed) and ``[sensors]``.

    Attributes
    ----------
    implementation : ImplementationOptions or None
        Sample time, delay, torque quantum, noise; None without ``[implementation]``.
    sensors : SensorOptions or None
        Star tracker and gyros; None without ``[sensors]``.
    loop : DigitalLoop or None
        The sampled state-feedback loop in z (with ``[implementation]``).
    observer : ObserverController or NotComputed or None
        The observer-based digital controller (with both sections; NotComputed when the
        sensors give no stabilising filter); None otherwise.
    margins : LoopMargins or None
        The sampled loop's margins (with ``[implementation]``).
    manoeuvre : ManoeuvreResponse or NotComputed or None
        The ``[simulation]`` manoeuvre flown by the digital controller (through the observer
        when there is one), with the wheels' limits as ``[simulation] saturation`` says.
    metrics : StepMetrics or None
        Its metrics.
    """

    implementation: ImplementationOptions | None
    sensors: SensorOptions | None
    loop: DigitalLoop | None = None
    observer: ObserverController | NotComputed | None = None
    margins: LoopMargins | None = None
    manoeuvre: ManoeuvreResponse | NotComputed | None = None
    metrics: StepMetrics | None = None

    @property
    def flown_by(self) -> str:
        """Which law flies the manoeuvre, in words."""
        if self.observer is not None and not isinstance(self.observer, NotComputed):
            return "the observer-based controller (Kalman filter on the star tracker and gyros)"
        return "sampled state feedback (the state measured)"

    def as_dict(self) -> dict[str, Any]:
        """For results.json (key ``"implementation"``)."""
        imp, sensors = self.implementation, self.sensors
        out: dict[str, Any] = {
            "options": None
            if imp is None
            else {
                "sample_time": imp.sample_time,
                "delay": imp.delay,
                "torque_quantum": imp.torque_quantum,
                "attitude_noise_rad": imp.attitude_noise,
                "rate_noise": imp.rate_noise,
                "seed": imp.seed,
            },
            "sensors": None
            if sensors is None
            else {
                "star_tracker_noise_rad": sensors.star_tracker_noise,
                "star_tracker_rate": sensors.star_tracker_rate,
                "angle_random_walk": sensors.angle_random_walk,
                "bias_instability": sensors.bias_instability,
                "process_noise": sensors.process_noise,
            },
            "digital_loop": None if self.loop is None else self.loop.as_dict(),
            "observer": None if self.observer is None else self.observer.as_dict(),
        }
        if isinstance(self.manoeuvre, NotComputed):
            out["manoeuvre"] = self.manoeuvre.as_dict()
        elif self.metrics is not None:
            out["manoeuvre"] = {"flown_by": self.flown_by, **self.metrics.as_dict()}
        else:
            out["manoeuvre"] = None
        return out


@dataclass(frozen=True)
class CampaignResults:
    """The ``[campaign]`` as run by the study: its first samples, summarised.

    Attributes
    ----------
    settings : CampaignSettings
        The config's ``[campaign]`` (``samples``: the whole campaign's count).
    summary : CampaignSummary
        Of the samples run (:attr:`CampaignSettings.study_samples` of them): failure
        probability with its interval, worst samples by requirement, histograms.
    """

    settings: CampaignSettings
    summary: CampaignSummary

    @property
    def capped(self) -> bool:
        """True when the study ran fewer samples than the campaign has."""
        return self.summary.samples < self.settings.samples

    def as_dict(self) -> dict[str, Any]:
        """``summary.json``'s document without its run (folder, times), and the campaign's own
        sample count as ``configured_samples``."""
        document = {key: value for key, value in self.summary.as_dict().items() if key != "run"}
        return {**document, "configured_samples": self.settings.samples}


@dataclass(frozen=True)
class StudyResults:
    """Every result of a study, as objects.

    Attributes
    ----------
    study : Study
        The validated config it was run on.
    modal : ModalAnalysis
        Open-loop modes.
    design : Design
        The EA design.
    comparison : DesignComparison
        EA, YT pole placement and LQR closed on the spacecraft.
    simulation : SimulationResults
        Step manoeuvres.
    robustness : RobustnessStudy or NotComputed
        RS / NP / RP of the EA design.
    robustness_comparison : mapping of str to (RobustnessStudy or NotComputed)
        The same for the other designs (on a coarser start grid).
    margins : LoopMargins
        Gain, phase, delay and disk margins of the EA design's loop.
    run : RunInfo
        Versions, date, timings.
    implementation : ImplementationResults or None
        The digital controller (``[implementation]``, ``[sensors]``); None when the config has
        neither section.
    campaign : CampaignResults or NotComputed or None
        The ``[campaign]`` (its first samples); NotComputed when it failed; None without the
        section.
    verdict : StudyVerdict or None
        The ``[requirements]`` checked on these results (:func:`flexsat.report.verdict.
        study_verdict`); None without the section.
    """

    study: Study
    modal: ModalAnalysis
    design: Design
    comparison: DesignComparison
    simulation: SimulationResults
    robustness: RobustnessStudy | NotComputed
    robustness_comparison: Mapping[str, RobustnessStudy | NotComputed]
    margins: LoopMargins
    run: RunInfo
    implementation: ImplementationResults | None = None
    campaign: CampaignResults | NotComputed | None = None
    verdict: StudyVerdict | None = None

    @property
    def digital_margins(self) -> LoopMargins | None:
        """The sampled loop's margins (with ``[implementation]``), else None."""
        return None if self.implementation is None else self.implementation.margins

    @property
    def failed(self) -> dict[str, str]:
        """The parts that failed (part -> message); empty when the study is complete."""
        return {
            part: result.message
            for part, result in (("robustness", self.robustness), ("campaign", self.campaign))
            if isinstance(result, NotComputed) and result.reason == "failed"
        }

    def _design(self) -> dict[str, Any]:
        """The design as ``flexsat design --json`` gives it: with its loop's stability."""
        from flexsat.design import unstable_modes

        unstable = unstable_modes(self.study.spacecraft, self.design)
        return {**self.design.as_dict(), "stable": not unstable, "unstable_modes": unstable}

    def as_dict(self) -> dict[str, Any]:
        """The document of results.json (without the report's tables)."""
        out = {
            "modal": self.modal.as_dict(),
            "design": self._design(),
            "design_rules": {axis: list(k) for axis, k in self.comparison.rules.items()},
            "design_method": self.design.options.method,
            "designs": self.comparison.as_dict(),
            "simulation": self.simulation.as_dict(),
            "robustness": self.robustness.as_dict(),
            "robustness_comparison": {
                "ea": self.robustness.as_dict(),
                **{key: r.as_dict() for key, r in self.robustness_comparison.items()},
            },
            "margins": self.margins.as_dict(),
            "verdict": None if self.verdict is None else self.verdict.as_dict(),
            "run": self.run.as_dict(),
        }
        if self.campaign is not None:
            out["campaign"] = self.campaign.as_dict()
        imp = self.implementation
        if imp is not None:
            # keys only with the sections, so that other configs' documents are unchanged
            out["implementation"] = imp.as_dict()
            if imp.margins is not None:
                out["margins"]["digital"] = imp.margins.as_dict()
        return out

    def summary(self) -> dict[str, Any]:
        """The headline figures (what ``flexsat run --json`` prints)."""
        rules = self.comparison.rules
        mu = self.robustness
        keys = ("robust_stability", "nominal_performance", "robust_performance")
        return {
            "config": str(self.study.source),
            "spacecraft": self.study.spacecraft.name,
            "effective_model": bool(self.study.spacecraft.effective),
            "elapsed_s": self.run.elapsed_s,
            "open_loop_unstable": bool(any(unstable(m.eigenvalue) for m in self.modal.modes)),
            "designs": {
                key: {
                    "stable": d.stable,
                    "condition_number": d.condition_number,
                    "gain_norm": d.gain_norm,
                    "worst_table_3_coupling": d.worst_coupling(rules),
                }
                for key, d in self.comparison.designs.items()
            },
            "mu_peaks": {
                key: None if isinstance(mu, NotComputed) else mu.peak_upper(key) for key in keys
            },
            "robust_stability_margin": None
            if isinstance(mu, NotComputed)
            else list(mu.margin_bounds),
            "failed": self.failed,
            **({} if self.implementation is None else {"digital": self._digital_summary()}),
        }

    def _digital_summary(self) -> dict[str, Any]:
        imp = self.implementation
        loop, margins = imp.loop, imp.margins
        out: dict[str, Any] = {
            "stable": None if loop is None else loop.stable,
            "spectral_radius": None if loop is None else loop.spectral_radius,
        }
        if margins is not None and margins.stable:
            out["worst_margins"] = margins.margins.worst().as_dict()
        return out
