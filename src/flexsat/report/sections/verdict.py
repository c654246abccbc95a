"""The verdict: the report's first sentence, and its requirements table near the top."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from flexsat.report.document import Column, Section, Table, format_cell
from flexsat.requirements import NOT_CHECKED

if TYPE_CHECKING:
    from flexsat.report.verdict import Improvement, StudyVerdict
    from flexsat.requirements import RequirementResult

__all__ = ["verdict_paragraph", "verdict_section"]

_WORDS = {
    "settling_time": "settling time",
    "overshoot": "overshoot",
    "steady_state_error": "steady-state error",
    "coupling": "coupling",
    "max_tip_deflection": "panel tip deflection",
    "max_tip_twist": "panel tip twist",
    "min_damping": "panel damping",
    "wheel_margin.torque": "wheel torque",
    "wheel_margin.momentum": "wheel momentum",
    "max_mu_rs": "robust stability mu",
    "min_stability_margin": "robust stability margin",
    "max_mu_rp": "robust performance mu",
    "min_disk_margin": "disk margin",
    "min_gain_margin_db": "gain margin",
    "min_phase_margin_deg": "phase margin",
    "max_failure_probability": "campaign failure probability",
}
"""Each requirement key (after the axis) in words."""

NO_REQUIREMENTS = (
    "No requirements were given (the config has no [requirements] section, "
    "docs/config.md#requirements): this report checks nothing against targets, and what "
    "follows are the facts the results hold, not a verdict."
)


def _words(row: RequirementResult) -> str:
    axis, _, key = row.name.rpartition(".")
    if axis in ("roll", "pitch", "yaw"):
        return f"{axis} {_WORDS.get(key, key)}"
    return _WORDS.get(row.name, row.name)


def _value(value: float | str | None, unit: str) -> str:
    text = format_cell(value)
    return f"{text} {unit}" if unit and value is not None else text


def _lower(row: RequirementResult) -> bool:
    """A ``min_*`` requirement (a lower bound)."""
    return row.name.startswith("min_")


def _why(checked_on: str) -> str:
    """Why a value is missing: the trailing "(...)" or what follows ": " of ``checked_on``."""
    found = re.search(r"\(([^()]*)\)\s*$", checked_on)
    if found:
        return found[1]
    return checked_on.rpartition(": ")[2] if ": " in checked_on else checked_on


def _unchecked_why(checked_on: str) -> str:
    """``"no mu-analysis"`` of ``"not checked by this command (no mu-analysis)"``."""
    rest = checked_on.removeprefix(NOT_CHECKED).strip()
    return rest[1:-1] if rest.startswith("(") and rest.endswith(")") else checked_on


def _failure(row: RequirementResult, repeated: bool) -> str:
    """E.g. ``roll settling time (62.3 s > 12 s)``; where it was checked too when the same
    requirement fails on several results (``repeated``)."""
    target = _value(row.target, row.unit)
    if row.achieved is None:
        value = f"{_why(row.checked_on)}; target {target}"
    elif isinstance(row.target, str):
        value = f"{_value(row.achieved, row.unit)}, target {target}"
    else:
        value = f"{_value(row.achieved, row.unit)} {'<' if _lower(row) else '>'} {target}"
    where = f"; {row.checked_on}" if repeated else ""
    return f"{_words(row)} ({value}{where})"


def _listed(parts: list[str]) -> str:
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]


def _better_sentence(better: tuple[Improvement, ...]) -> str:
    """Which comparison design passes, or comes closer on, each requirement EA fails."""
    by_requirement: dict[tuple[str, str], list[str]] = {}
    for b in better:
        value = _value(b.other.achieved, b.other.unit)
        text = f"{b.label} passes it ({value})" if b.passes else f"{b.label} comes closer ({value})"
        key = (_words(b.ea), b.ea.checked_on)
        by_requirement.setdefault(key, []).append(text)
    if not by_requirement:
        return ""
    parts = [f"on {words}, {_listed(texts)}" for (words, _), texts in by_requirement.items()]
    return " Of the comparison designs, checked on the same results: " + "; ".join(parts) + "."


def verdict_paragraph(verdict: StudyVerdict | None) -> str:
    """The report's first sentence: how many requirements the EA design meets, which it fails
    (with the values), what could not be checked, and which comparison design does better.

    Parameters
    ----------
    verdict : StudyVerdict or None
        None when the config has no ``[requirements]``.

    Returns
    -------
    str
        E.g. "The EA design meets 3 of 5 requirements checked; it fails robust stability mu
        (1.056 > 1) and roll settling time (62.3 s > 12 s). ...".
    """
    if verdict is None:
        return NO_REQUIREMENTS
    rows = verdict.ea.requirements
    checked = [r for r in rows if r.passed is not None]
    failed = [r for r in checked if r.passed is False]
    unchecked = [r for r in rows if r.passed is None]
    names = [r.name for r in failed]
    if not checked:
        text = f"None of the {len(rows)} requirements could be checked"
    elif failed:
        text = (
            f"The EA design meets {len(checked) - len(failed)} of {len(checked)} requirements "
            "checked; it fails " + _listed([_failure(r, names.count(r.name) > 1) for r in failed])
        )
    else:
        text = f"The EA design meets all {len(checked)} requirements checked"
    if unchecked:
        text += "; not checked: " + ", ".join(
            f"{_words(r)} ({_unchecked_why(r.checked_on)})" for r in unchecked
        )
    return text + "." + _better_sentence(verdict.better)


def verdict_section(verdict: StudyVerdict | None) -> Section:
    """The requirements table (requirement, target, achieved, margin, pass / fail, where) and
    the comparison designs that do better on a failed one.

    Parameters
    ----------
    verdict : StudyVerdict or None
        None when the config has no ``[requirements]``.

    Returns
    -------
    Section
    """
    if verdict is None:
        return Section(key="verdict", title="Requirements", explanation=(NO_REQUIREMENTS,))
    status = {True: "pass", False: "FAIL", None: "not checked"}
    table = Table(
        key="requirements",
        caption="The requirements of [requirements] against what the EA design achieved",
        columns=(
            Column("requirement", "text"),
            Column("target"),
            Column("achieved"),
            Column("margin"),
            Column("unit", "text"),
            Column("pass / fail", "text"),
            Column("checked on", "text"),
        ),
        rows=tuple(
            (r.name, r.target, r.achieved, r.margin, r.unit, status[r.passed], r.checked_on)
            for r in verdict.ea.requirements
        ),
        note="Margin: target - achieved for a max, achieved - target for a min; negative when "
        "the requirement fails. Overshoot is a fraction of the step.",
    )
    items: tuple[Table, ...] = (table,)
    if verdict.better:
        items += (
            Table(
                key="requirements-comparison",
                caption="Requirements the EA design fails, where a comparison design does better",
                columns=(
                    Column("requirement", "text"),
                    Column("EA achieved"),
                    Column("design", "text"),
                    Column("achieved"),
                    Column("unit", "text"),
                    Column("pass / fail", "text"),
                    Column("checked on", "text"),
                ),
                rows=tuple(
                    (
                        b.ea.name,
                        b.ea.achieved,
                        b.label,
                        b.other.achieved,
                        b.ea.unit,
                        status[b.other.passed],
                        b.other.checked_on,
                    )
                    for b in verdict.better
                ),
            ),
        )
    return Section(
        key="verdict",
        title="Requirements",
        explanation=(
            "Each requirement of [requirements] checked by one checker "
            "(flexsat.requirements.check_requirements) on what it is about: the axis, panel "
            "and wheel requirements on each axis's nonlinear manoeuvre (every axis commanded "
            "in turn), the panel damping on the design's closed-loop modes, mu on the "
            "mu-analysis, the margins on the continuous (and sampled) loop, the failure "
            "probability on the campaign. A part of the study that was not run or failed "
            "leaves its requirements not checked, with why.",
            "The comparison designs (YT pole placement, LQR) are checked with the same checker "
            "on the results the study has for them: their nonlinear manoeuvres (the same "
            "manoeuvre and wheel limits) and their mu-analysis (on a coarser start grid); not "
            "their margins, panel damping or campaign. Where one passes a requirement the EA "
            "design fails, or comes closer to it, the second table says so.",
        ),
        items=items,
    )
