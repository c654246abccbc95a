"""The study's verdict: the config's ``[requirements]`` checked on the study's own results.

One computation for ``flexsat run`` (its ``--json`` and the table on stderr), ``results.json``
and the report's opening: :func:`study_verdict` checks the EA design with
:func:`flexsat.requirements.check_requirements` on its nonlinear manoeuvres, design,
mu-analysis, margins and campaign, then checks the comparison designs (YT pole placement, LQR)
with the same checker on the results the study has for them (their nonlinear manoeuvres and
mu-analysis: no margins, no panel damping, no campaign), and lists, for each requirement EA
fails, the comparison designs that pass it or come closer.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from flexsat.report.results import CampaignResults, NotComputed
from flexsat.requirements import ManoeuvreResult, RequirementResult, Verdict, check_requirements

if TYPE_CHECKING:
    from flexsat.report.results import StudyResults

__all__ = ["Improvement", "StudyVerdict", "study_verdict"]


@dataclass(frozen=True)
class Improvement:
    """A requirement the EA design fails, and a comparison design that passes it or does better.

    Attributes
    ----------
    design : str
        The comparison design's key (``"pole_placement"``, ``"lqr"``).
    label : str
        Its name in the report (``"YT"``, ``"LQR"``).
    ea : RequirementResult
        EA's failed row.
    other : RequirementResult
        The same requirement, checked on the same kind of result, for that design.
    """

    design: str
    label: str
    ea: RequirementResult
    other: RequirementResult

    @property
    def passes(self) -> bool:
        """True when the comparison design meets the requirement (else it only comes closer)."""
        return self.other.passed is True

    def as_dict(self) -> dict[str, Any]:
        """``{requirement, checked_on, design, label, pass, achieved, ea_achieved, unit}``."""
        return {
            "requirement": self.ea.name,
            "checked_on": self.other.checked_on,
            "design": self.design,
            "label": self.label,
            "pass": self.other.passed,
            "achieved": self.other.achieved,
            "ea_achieved": self.ea.achieved,
            "unit": self.ea.unit,
        }


@dataclass(frozen=True)
class StudyVerdict:
    """The requirements checked on the EA design and, where the study has the data, on the
    comparison designs.

    Attributes
    ----------
    ea : Verdict
        The EA design's (what ``flexsat run`` reports as the verdict).
    comparisons : mapping of str to Verdict
        Comparison design key -> its verdict (its rows without data are "not checked").
    labels : mapping of str to str
        Comparison design key -> its name in the report.
    better : tuple of Improvement
        For each requirement EA fails, the comparison designs that pass it or come closer.
    """

    ea: Verdict
    comparisons: Mapping[str, Verdict]
    labels: Mapping[str, str]
    better: tuple[Improvement, ...]

    @property
    def passed(self) -> bool | None:
        """The EA design's verdict (None when nothing could be checked)."""
        return self.ea.passed

    def as_dict(self) -> dict[str, Any]:
        """EA's ``{"pass", "requirements"}``, then ``"comparisons"`` (key -> ``{"label",
        "pass", "requirements"}``) and ``"better"`` (:meth:`Improvement.as_dict` each)."""
        return {
            **self.ea.as_dict(),
            "comparisons": {
                key: {"label": self.labels[key], **verdict.as_dict()}
                for key, verdict in self.comparisons.items()
            },
            "better": [b.as_dict() for b in self.better],
        }


def _subject(row: RequirementResult) -> tuple[str, str]:
    """What a row is about: its requirement and the result it was checked on (the manoeuvre's
    description, or "mu-analysis"), without the details after it."""
    return row.name, row.checked_on.split(",")[0].split(" (")[0]


def _does_better(ea: RequirementResult, other: RequirementResult) -> bool:
    """The other row passes, or measures a value where EA's does not, or misses by less."""
    if other.passed is None or other.achieved is None:
        return False
    if other.passed or ea.achieved is None:
        return True
    return other.margin is not None and ea.margin is not None and other.margin > ea.margin


def _unavailable(part: str, result: Any) -> str | None:
    """Why a part of the study gives no result to check (None: it has one)."""
    if result is None:
        return f"no [{part}] section"
    if isinstance(result, NotComputed):
        what = {"robustness": "mu-analysis", "campaign": "campaign"}[part]
        return f"{what} {result.reason}: {result.message}"
    return None


def _reasons(**parts: Any) -> dict[str, str]:
    return {
        part: why
        for part, result in parts.items()
        if (why := _unavailable(part, result)) is not None
    }


def study_verdict(results: StudyResults) -> StudyVerdict | None:
    """Check the config's ``[requirements]`` on a study's results.

    Parameters
    ----------
    results : StudyResults
        From :func:`flexsat.report.study.run_study` (its ``verdict`` unset).

    Returns
    -------
    StudyVerdict or None
        None when the config has no ``[requirements]``. EA: the axis, panel and wheel
        requirements on each axis's nonlinear manoeuvre (every axis is commanded in turn), the
        panel damping on the design, mu on the mu-analysis, the margins on the continuous (and
        sampled) loop, the failure probability on the campaign; a part that failed or was not
        run is listed as not checked, with why. Comparison designs: the same checker on their
        nonlinear manoeuvres (the same manoeuvre, wheel limits and description as EA's; a run
        that blew up is not checked) and their mu-analysis (on the coarser frequency grid of
        :data:`flexsat.report.study.COMPARISON_POINTS`).
    """
    requirements = results.study.requirements
    if requirements is None:
        return None
    profile = results.simulation.options.profile
    manoeuvres = {
        axis: ManoeuvreResult.from_response(nonlinear, axis, profile)
        for axis, (_linear, nonlinear) in results.simulation.ea.responses.items()
    }
    loops = [results.margins]
    implementation = results.implementation
    if implementation is not None and implementation.margins is not None:
        loops.append(implementation.margins)
    campaign = results.campaign
    ea = check_requirements(
        requirements,
        design=results.design,
        manoeuvres=list(manoeuvres.values()),
        robustness=None if isinstance(results.robustness, NotComputed) else results.robustness,
        margins=loops,
        campaign=campaign.summary if isinstance(campaign, CampaignResults) else None,
        unavailable=_reasons(robustness=results.robustness, campaign=campaign),
    )
    comparisons: dict[str, Verdict] = {}
    labels: dict[str, str] = {}
    for key, compared in results.comparison.designs.items():
        if key == "ea":
            continue
        flown = [
            ManoeuvreResult(
                axis, metrics, manoeuvres[axis].description, m.max_torque, m.max_momentum
            )
            for axis, metrics in results.simulation.comparison.get(key, {}).items()
            if not isinstance(metrics, NotComputed) and (m := manoeuvres.get(axis)) is not None
        ]
        mu = results.robustness_comparison.get(key)
        comparisons[key] = check_requirements(
            requirements,
            manoeuvres=flown,
            robustness=None if mu is None or isinstance(mu, NotComputed) else mu,
            unavailable=_reasons(robustness=mu),
        )
        labels[key] = compared.label
    better = []
    for failed in ea.failed:
        for key, verdict in comparisons.items():
            for other in verdict.requirements:
                if _subject(other) == _subject(failed) and _does_better(failed, other):
                    better.append(Improvement(key, labels[key], failed, other))
    return StudyVerdict(ea=ea, comparisons=comparisons, labels=labels, better=tuple(better))
