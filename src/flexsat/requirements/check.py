"""One checker of ``[requirements]`` against whatever results a command has (issue 15 item 2).

Each requirement is checked on what it is about: step metrics, panel tips and wheels on the
configured manoeuvre (as simulated: nonlinear and saturated when ``[simulation]`` says so), the
panel damping on the design's closed-loop eigenvalues, mu on the robustness study, margins on
:class:`~flexsat.robustness.LoopMargins`, the failure probability on a campaign's summary. A
requirement whose result is not given is listed as "not checked by this command".
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.names import AXES
from flexsat.requirements.options import Requirements

if TYPE_CHECKING:
    from flexsat.campaign.summary import CampaignSummary
    from flexsat.design.result import Design
    from flexsat.robust import StabilityMargin
    from flexsat.robustness import LoopMargins, RobustnessStudy
    from flexsat.sim.metrics import StepMetrics

__all__ = [
    "DAMPING_ATOL",
    "DAMPING_RTOL",
    "NOT_CHECKED",
    "ManoeuvreResult",
    "RequirementResult",
    "Verdict",
    "check_requirements",
]

NOT_CHECKED = "not checked by this command"
"""``checked_on`` of a requirement whose data the command does not have."""

DAMPING_RTOL = 1e-6
"""``min_damping = "keep"``: a panel mode may lose this fraction of its open-loop damping ratio
to rounding (a kept mode's eigenvalue is reassigned to about 1e-12) ..."""

DAMPING_ATOL = 1e-9
"""... and this much absolute (an undamped mode's damping ratio is 0 to about 1e-15)."""

_UNITS = {
    "settling_time": "s",
    "overshoot": "",
    "steady_state_error": "rad",
    "coupling": "rad/rad",
    "max_tip_deflection": "m",
    "max_tip_twist": "rad",
    "min_damping": "",
    "wheel_margin": "",
    "max_mu_rs": "",
    "min_stability_margin": "",
    "max_mu_rp": "",
    "min_disk_margin": "",
    "min_gain_margin_db": "dB",
    "min_phase_margin_deg": "deg",
    "max_failure_probability": "",
}


@dataclass(frozen=True)
class ManoeuvreResult:
    """One simulated manoeuvre, as the checker needs it.

    Attributes
    ----------
    axis : str
        The commanded axis (``"roll"``, ``"pitch"``, ``"yaw"``).
    metrics : StepMetrics
        Its metrics (:func:`flexsat.sim.step_metrics`).
    description : str
        How it was flown, for ``checked_on``, e.g. ``"nonlinear saturated roll slew"``.
    max_torque, max_momentum : tuple of float
        Each wheel's limits, N m and N m s (inf without limits), in the order of the metrics'
        ``peak_torque`` and ``peak_momentum``.
    """

    axis: str
    metrics: StepMetrics
    description: str
    max_torque: tuple[float, ...]
    max_momentum: tuple[float, ...]

    @classmethod
    def from_response(cls, response: Any, axis: str, profile: str = "step") -> ManoeuvreResult:
        """The manoeuvre of :func:`flexsat.sim.simulate`, its metrics and wheel limits.

        Parameters
        ----------
        response : ManoeuvreResponse
            The simulated manoeuvre.
        axis : str
            The commanded axis.
        profile : str, optional
            ``"step"`` or ``"slew"``, for the description.

        Returns
        -------
        ManoeuvreResult
        """
        from flexsat.sim.metrics import step_metrics

        return cls.from_metrics(
            step_metrics(response),
            axis,
            profile,
            wheels=response.wheels,
            nonlinear=response.nonlinear,
            saturation=response.saturation,
        )

    @classmethod
    def from_metrics(
        cls,
        metrics: StepMetrics,
        axis: str,
        profile: str = "step",
        *,
        wheels: Any = None,
        nonlinear: bool = True,
        saturation: bool = True,
    ) -> ManoeuvreResult:
        """A manoeuvre from its metrics (e.g. one sample of :func:`flexsat.sim.simulate_batch`).

        Parameters
        ----------
        metrics : StepMetrics
            Of one manoeuvre (no batch axis).
        axis : str
            The commanded axis.
        profile : str, optional
            ``"step"`` or ``"slew"``, for the description.
        wheels : WheelArray, optional
            The spacecraft's wheels (their limits); None: no limits.
        nonlinear, saturation : bool, optional
            How it was flown, for the description.

        Returns
        -------
        ManoeuvreResult
        """
        n = np.size(metrics.peak_torque)
        unlimited = (math.inf,) * n
        model = "nonlinear" if nonlinear else "linear"
        saturated = " saturated" if saturation and wheels is not None else ""
        return cls(
            axis=axis,
            metrics=metrics,
            description=f"{model}{saturated} {axis} {profile}",
            max_torque=unlimited if wheels is None else tuple(wheels.max_torque),
            max_momentum=unlimited if wheels is None else tuple(wheels.max_momentum),
        )


@dataclass(frozen=True)
class RequirementResult:
    """One requirement against what was achieved.

    Attributes
    ----------
    name : str
        The requirement's key, e.g. ``"roll.settling_time"``, ``"min_disk_margin"``.
    target : float or str
        The bound, in ``unit`` (``"keep"`` for ``min_damping = "keep"``).
    achieved : float or None
        The value found, in ``unit``; None when not checked or not measurable (e.g. an axis that
        did not settle: then ``passed`` is False).
    margin : float or None
        How far inside the bound, in ``unit``: target - achieved for a ``max``, achieved -
        target for a ``min``; negative when the requirement fails.
    passed : bool or None
        None when not checked.
    checked_on : str
        Where it was checked, e.g. ``"nonlinear saturated roll slew"``, ``"mu-analysis"``, or
        :data:`NOT_CHECKED`.
    unit : str
        Of target, achieved and margin (``""``: dimensionless).
    """

    name: str
    target: float | str
    achieved: float | None
    margin: float | None
    passed: bool | None
    checked_on: str
    unit: str = ""

    def as_dict(self) -> dict[str, Any]:
        """``{name, target, achieved, margin, pass, checked_on, unit}``."""
        return {
            "name": self.name,
            "target": self.target,
            "achieved": self.achieved,
            "margin": self.margin,
            "pass": self.passed,
            "checked_on": self.checked_on,
            "unit": self.unit,
        }


@dataclass(frozen=True)
class Verdict:
    """Every requirement of a config, checked or not.

    Attributes
    ----------
    passed : bool or None
        False when a checked requirement fails, True when every checked one passes, None when
        none could be checked.
    requirements : tuple of RequirementResult
    """

    passed: bool | None
    requirements: tuple[RequirementResult, ...]

    @property
    def failed(self) -> tuple[RequirementResult, ...]:
        """The checked requirements that fail."""
        return tuple(r for r in self.requirements if r.passed is False)

    def as_dict(self) -> dict[str, Any]:
        """``{"pass": bool or None, "requirements": [...]}`` for JSON."""
        return {"pass": self.passed, "requirements": [r.as_dict() for r in self.requirements]}

    def table(self) -> str:
        """The requirements as a text table, one line each."""
        status = {True: "pass", False: "FAIL", None: "-"}[self.passed]
        checked = sum(r.passed is not None for r in self.requirements)
        if checked < len(self.requirements):
            # a pass of what this command could check is not a pass of the rest
            status += f" ({checked} of {len(self.requirements)} checked)"
        lines = [f"requirements: {status}"]
        head = ("requirement", "target", "achieved", "margin", "", "checked on")
        rows = [
            (
                r.name,
                _shown(r.target, r.unit),
                _shown(r.achieved, r.unit),
                _shown(r.margin, r.unit),
                {True: "pass", False: "FAIL", None: "-"}[r.passed],
                r.checked_on,
            )
            for r in self.requirements
        ]
        widths = [max(len(row[i]) for row in (head, *rows)) for i in range(5)]
        for row in (head, *rows):
            cells = [row[0].ljust(widths[0])]
            cells += [cell.rjust(width) for cell, width in zip(row[1:5], widths[1:], strict=True)]
            lines.append("  " + "  ".join(cells) + "  " + row[5])
        return "\n".join(lines)

    def summary(self) -> str:
        """One line naming the failed requirements with their numbers."""
        parts = [
            f"{r.name} {_shown(r.achieved, r.unit)} (target {_shown(r.target, r.unit)})"
            for r in self.failed
        ]
        return f"{len(parts)} requirement{'s' if len(parts) != 1 else ''} not met: " + "; ".join(
            parts
        )


def _shown(value: float | str | None, unit: str) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    text = f"{value:.4g}" if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    return f"{text} {unit}" if unit else text


def _result(
    name: str, target: float | str, achieved: float | None, upper: bool, checked_on: str, unit: str
) -> RequirementResult:
    """Compare ``achieved`` with an upper (``upper``) or lower bound; None achieved fails."""
    if achieved is None or isinstance(target, str):
        return RequirementResult(name, target, achieved, None, False, checked_on, unit)
    margin = target - achieved if upper else achieved - target
    passed = achieved <= target if upper else achieved >= target
    return RequirementResult(name, target, float(achieved), float(margin), passed, checked_on, unit)


def _unchecked(name: str, target: float | str, unit: str, why: str = "") -> RequirementResult:
    where = f"{NOT_CHECKED} ({why})" if why else NOT_CHECKED
    return RequirementResult(name, target, None, None, None, where, unit)


def _axis_rows(
    requirements: Requirements, manoeuvres: Sequence[ManoeuvreResult] | None
) -> Iterable[RequirementResult]:
    flown = {m.axis: m for m in manoeuvres or ()}
    for axis in AXES:
        if axis not in requirements.axes:
            continue
        wanted = requirements.axes[axis]
        for f in fields(wanted):
            target = getattr(wanted, f.name)
            if target is None:
                continue
            name, unit = f"{axis}.{f.name}", _UNITS[f.name]
            if axis not in flown:
                why = (
                    f"its manoeuvre commands {', '.join(flown)}, not {axis}"
                    if flown
                    else "no manoeuvre"
                )
                yield _unchecked(name, target, unit, why)
                continue
            m = flown[axis]
            i = AXES.index(axis)
            where = m.description
            if f.name == "settling_time":
                value = float(m.metrics.settling_time[i])
                if not math.isfinite(value):
                    where = f"{where} (not settled at the end)"
                yield _result(
                    name, target, value if math.isfinite(value) else None, True, where, unit
                )
            elif f.name == "overshoot":
                # StepMetrics gives % of the step; the requirement is a fraction
                yield _result(
                    name, target, float(m.metrics.overshoot[i]) / 100.0, True, where, unit
                )
            elif f.name == "steady_state_error":
                yield _result(
                    name,
                    target,
                    abs(float(m.metrics.final_error[i])),
                    True,
                    f"{where}, at its end",
                    unit,
                )
            else:
                others = [float(m.metrics.coupling[j]) for j in range(3) if j != i]
                yield _result(name, target, max(others), True, where, unit)


def _panel_and_wheel_rows(
    requirements: Requirements, manoeuvres: Sequence[ManoeuvreResult] | None
) -> Iterable[RequirementResult]:
    for key, metric in (("max_tip_deflection", "peak_deflection"), ("max_tip_twist", "peak_twist")):
        target = getattr(requirements, key)
        if target is None:
            continue
        if not manoeuvres:
            yield _unchecked(key, target, _UNITS[key], "no manoeuvre")
        for m in manoeuvres or ():
            value = float(np.asarray(getattr(m.metrics, metric)))
            yield _result(key, target, value, True, m.description, _UNITS[key])
    target = requirements.wheel_margin
    if target is None:
        return
    for kind, metric, limits in (
        ("torque", "peak_torque", "max_torque"),
        ("momentum", "peak_momentum", "max_momentum"),
    ):
        name = f"wheel_margin.{kind}"
        if not manoeuvres:
            yield _unchecked(name, target, "", "no manoeuvre")
        for m in manoeuvres or ():
            limit = np.asarray(getattr(m, limits), dtype=float)
            if not np.all(np.isfinite(limit)):
                yield _unchecked(name, target, "", "the config has no [wheels] limits")
                continue
            used = np.asarray(getattr(m.metrics, metric), dtype=float) / limit
            worst = int(np.argmax(used))
            label = m.metrics.wheels[worst] if m.metrics.wheels else AXES[worst]
            where = f"{m.description}, {label} (peak {kind} / limit)"
            yield _result(name, target, float(used[worst]), True, where, "")


def _damping_rows(requirements: Requirements, design: Design | None) -> Iterable[RequirementResult]:
    target = requirements.min_damping
    if target is None:
        return
    if design is None:
        yield _unchecked("min_damping", target, "", "no design")
        return
    closed = [m for m in design.modes if m.kind == "bending"]
    if not closed:
        yield _unchecked("min_damping", target, "", "the model has no panel modes")
        return
    where = "design's closed-loop panel modes"
    if target != "keep":
        worst = min(closed, key=lambda m: m.damping)
        yield _result("min_damping", target, worst.damping, False, f"{where} ({worst.name})", "")
        return
    # "keep": each panel mode against the same mode open loop; the one that lost most shown
    opened = {m.name: m.damping for m in design.open_loop}
    pairs = [(m.name, opened[m.name], m.damping) for m in closed if m.name in opened]
    name, before, after = max(pairs, key=lambda p: p[1] - p[2])
    passed = all(c >= o - DAMPING_RTOL * abs(o) - DAMPING_ATOL for _, o, c in pairs)
    yield RequirementResult(
        "min_damping",
        "keep",
        float(after),
        float(after - before),
        passed,
        f"{where} ({name}: open loop {before:.4g}, closed loop {after:.4g})",
        "",
    )


def _robustness_rows(
    requirements: Requirements,
    robustness: RobustnessStudy | None,
    stability_margin: StabilityMargin | None,
    absent: str,
) -> Iterable[RequirementResult]:
    wanted = [
        (key, getattr(requirements, key))
        for key in ("max_mu_rs", "min_stability_margin", "max_mu_rp")
        if getattr(requirements, key) is not None
    ]
    margin = robustness.stability_margin if robustness is not None else stability_margin
    where = "mu-analysis" if robustness is not None else "robust stability margin"
    for key, target in wanted:
        if margin is None or (key == "max_mu_rp" and robustness is None):
            yield _unchecked(key, target, "", absent)
        elif key == "max_mu_rs":
            yield _result(
                key,
                target,
                float(margin.mu_peak_bound),
                True,
                f"{where} (certified upper bound on the RS peak)",
                "",
            )
        elif key == "min_stability_margin":
            yield _result(
                key,
                target,
                float(margin.margin_bounds[0]),
                False,
                f"{where} (certified lower bound on the margin)",
                "",
            )
        else:
            assert robustness is not None
            yield _result(
                key,
                target,
                float(robustness.robust_performance.peak_upper),
                True,
                "mu-analysis (RP peak upper bound on the frequency grid)",
                "",
            )


def _margin_rows(
    requirements: Requirements, margins: LoopMargins | Sequence[LoopMargins] | None
) -> Iterable[RequirementResult]:
    wanted = [
        (key, getattr(requirements, key))
        for key in ("min_disk_margin", "min_gain_margin_db", "min_phase_margin_deg")
        if getattr(requirements, key) is not None
    ]
    loops = () if margins is None else (margins,) if hasattr(margins, "margins") else margins
    for key, target in wanted:
        unit = _UNITS[key]
        if not loops:
            yield _unchecked(key, target, unit, "no margins")
        for loop in loops:
            kind = (
                "continuous loop"
                if loop.implementation is None
                else f"sampled loop, T = {loop.implementation.sample_time:g} s"
            )
            where = f"margins ({kind})"
            if not loop.stable:
                yield _result(
                    key, target, None, False, f"{where}: none, {loop.margins.reason}", unit
                )
                continue
            worst = loop.margins.worst()
            disk, disk_at = worst.disk_margin, worst.disk_margin_at
            location = requirements.disk_margin_location
            if key == "min_disk_margin" and location != "any":
                broken = loop.margins.disk.get(location)
                multiloop = None if broken is None else broken.multiloop
                disk = None if multiloop is None else multiloop.alpha
                disk_at = f"{location} multiloop"
            value, at = {
                "min_disk_margin": (disk, disk_at),
                "min_gain_margin_db": (worst.gain_margin_db, worst.gain_margin_at),
                "min_phase_margin_deg": (worst.phase_margin_deg, worst.phase_margin_at),
            }[key]
            if value is None:
                yield _unchecked(key, target, unit, f"{where}: no multiloop disk margin")
                continue
            yield _result(key, target, float(value), False, f"{where}, {at}", unit)


def _campaign_rows(
    requirements: Requirements, campaign: CampaignSummary | None, absent: str
) -> Iterable[RequirementResult]:
    target = requirements.max_failure_probability
    if target is None:
        return
    key = "max_failure_probability"
    if campaign is None:
        yield _unchecked(key, target, "", absent)
    elif campaign.failure is None:
        yield _unchecked(key, target, "", "the campaign has no pass/fail column")
    else:
        f = campaign.failure
        where = (
            f"campaign ({f.failures} of {f.samples} samples fail; upper end of the "
            f"{100 * f.confidence:.0f} % {f.method} interval)"
        )
        yield _result(key, target, float(f.high), True, where, "")


def check_requirements(
    requirements: Requirements,
    *,
    design: Design | None = None,
    manoeuvres: Sequence[ManoeuvreResult] | None = None,
    robustness: RobustnessStudy | None = None,
    margins: LoopMargins | Sequence[LoopMargins] | None = None,
    campaign: CampaignSummary | None = None,
    unavailable: Mapping[str, str] | None = None,
    stability_margin: StabilityMargin | None = None,
) -> Verdict:
    """Check every requirement on the results given; list the others as not checked.

    Parameters
    ----------
    requirements : Requirements
        The config's ``[requirements]``.
    design : Design, optional
        For ``min_damping`` (the closed-loop panel modes, kind ``"bending"``).
    manoeuvres : sequence of ManoeuvreResult, optional
        For the axis requirements of each commanded axis (settling time, s; overshoot,
        fraction; steady-state error: |angle - reference| at the end, rad; coupling: the
        largest peak of the other two axes per rad commanded), the panel tips (m, rad) and the
        wheels (peak / limit, the worst wheel).
    robustness : RobustnessStudy, optional
        For ``max_mu_rs`` (certified upper bound on the RS mu peak), ``min_stability_margin``
        (certified lower bound on the margin) and ``max_mu_rp`` (RP peak upper bound).
    margins : LoopMargins or sequence of them, optional
        For the margins (:meth:`flexsat.robust.Margins.worst` of each loop: the smallest
        multiloop disk margin alpha at ``disk_margin_location``, gain margin in dB and phase
        margin in deg).
    campaign : CampaignSummary, optional
        For ``max_failure_probability`` (the upper end of its confidence interval).
    unavailable : mapping of str to str, optional
        Why the robustness study (key ``"robustness"``) or the campaign (``"campaign"``) is
        not given, e.g. ``"mu-analysis failed: ..."``: said in the ``checked_on`` of their
        requirements instead of "no mu-analysis" / "no campaign".
    stability_margin : StabilityMargin, optional
        Without ``robustness``: the certified robust stability margin alone
        (:func:`flexsat.robust.robust_stability_margin`, what :func:`flexsat.tune.tune` computes
        for its finalists), for ``max_mu_rs`` and ``min_stability_margin``; ``max_mu_rp``
        then stays not checked.

    Returns
    -------
    Verdict
        One row per requirement (per manoeuvre or loop when several are given), in the order
        axes, panels, wheels, damping, robustness, margins, campaign.

    Examples
    --------
    >>> from flexsat.requirements import requirements_from_config
    >>> v = check_requirements(requirements_from_config({"max_mu_rs": 1.0}))
    >>> v.passed, v.requirements[0].checked_on
    (None, 'not checked by this command (no mu-analysis)')
    """
    why = unavailable or {}
    rows = (
        *_axis_rows(requirements, manoeuvres),
        *_panel_and_wheel_rows(requirements, manoeuvres),
        *_damping_rows(requirements, design),
        *_robustness_rows(
            requirements, robustness, stability_margin, why.get("robustness", "no mu-analysis")
        ),
        *_margin_rows(requirements, margins),
        *_campaign_rows(requirements, campaign, why.get("campaign", "no campaign")),
    )
    checked = [r.passed for r in rows if r.passed is not None]
    return Verdict(passed=all(checked) if checked else None, requirements=tuple(rows))
