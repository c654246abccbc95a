"""The study's findings in a few sentences, for the report's opening, and how it was made."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from flexsat.names import AXES
from flexsat.report.document import Column, Section, Table, format_cell
from flexsat.report.results import NotComputed
from flexsat.report.sections._common import scalar, stepped
from flexsat.stability import unstable

if TYPE_CHECKING:
    from flexsat.report.results import RunInfo, StudyResults

__all__ = ["about_section", "at_a_glance", "what_holds"]


def _robust_stability_fact(results: StudyResults) -> str:
    """Whether the certified robust stability margin reaches 1, with its bounds."""
    mu = results.robustness
    if isinstance(mu, NotComputed):
        if mu.reason == "skipped":
            return f"robust stability was not analysed ({mu.message})"
        return f"robust stability could not be analysed (mu-analysis FAILED: {mu.message})"
    lower, upper = mu.margin_bounds
    bounds = f"{format_cell(lower)} to {format_cell(upper)}"
    if mu.robust_stable:
        return (
            f"the robust stability margin is ≥ 1 (certified lower bound {format_cell(lower)}, "
            f"bounds {bounds}): stable for the whole uncertainty of [robustness]"
        )
    if mu.robust_stable is False:
        return (
            f"the robust stability margin is NOT ≥ 1 (at most {format_cell(upper)}, bounds "
            f"{bounds}): a perturbation inside the uncertainty of [robustness] destabilises "
            "the loop"
        )
    return (
        f"the robust stability margin is undecided (bounds {bounds} straddle 1): not "
        "certified for the whole uncertainty of [robustness]"
    )


def _fitted_fact(results: StudyResults) -> str:
    """How many specified eigenvector entries were fitted, not forced, and the largest miss."""
    misses = results.design.assignment.unachieved
    if not misses:
        return "every specified eigenvector entry was obtained exactly (none fitted)"
    largest = max(abs(m.achieved - m.desired) for m in misses)
    return (
        f"{len(misses)} specified eigenvector entries could only be fitted, not forced "
        f"(largest miss {largest:.3g})"
    )


def _steps_fact(results: StudyResults) -> str:
    """Whether each nonlinear manoeuvre of the EA design reaches its reference."""
    options = results.simulation.options
    reached, missed = [], []
    for axis, models in results.simulation.ea.metrics.items():
        m = models["nonlinear"]
        settled = bool(np.asarray(m.settled).tolist()[AXES.index(axis)])
        if settled:
            reached.append(f"{axis} in {format_cell(stepped(m, axis, 'settling_time'))} s")
        else:
            error = stepped(m, axis, "final_error")
            missed.append(f"{axis} (final error {format_cell(error)} rad)")
    kind = "step" if options.profile == "step" else "slew"
    size = f"{options.step:g} rad nonlinear {kind}"
    if not missed:
        return (
            f"each {size} reaches its reference within 2 % ("
            + ", ".join(reached)
            + f", of {options.t_final:g} s)"
        )
    text = (
        f"NOT every {size} reaches its reference within 2 % by {options.t_final:g} s: "
        + ", ".join(missed)
        + (" does" if len(missed) == 1 else " do")
        + " not"
    )
    if reached:
        text += " (" + ", ".join(reached) + " do)"
    return text


def what_holds(results: StudyResults) -> str:
    """What holds and what does not, in one paragraph, from the study's results.

    The facts the results hold (this is no requirements check): whether the EA closed loop is
    stable, whether the certified robust stability margin reaches 1 (with its bounds), which
    eigenvector entries were fitted and not forced (and the largest miss), and whether each
    nonlinear manoeuvre reaches its reference.

    Parameters
    ----------
    results : StudyResults
        The whole study.

    Returns
    -------
    str
    """
    ea = results.comparison.designs["ea"]
    stability = (
        "The EA closed loop is stable"
        if ea.stable
        else "The EA closed loop is NOT stable (largest real part "
        f"{format_cell(ea.largest_real_part)} 1/s)"
    )
    facts = (
        f"{stability}; {_robust_stability_fact(results)}; {_fitted_fact(results)}; "
        f"{_steps_fact(results)}."
    )
    return facts


def at_a_glance(results: StudyResults, *, paper_study: bool = False) -> tuple[str, ...]:
    """The study's findings in a few sentences, from its results (for the report's opening).

    Parameters
    ----------
    results : StudyResults
        The whole study.
    paper_study : bool, optional
        True when the config reproduces the paper: the mu peaks beside what the
        paper says of them. False: nothing of the paper (and the rules are not its Table 3).

    Returns
    -------
    tuple of str
    """
    lines = []
    modes = [m for m in results.modal.modes if unstable(m.eigenvalue)]
    if modes:
        lines.append(
            "Open loop: unstable ("
            + ", ".join(
                f"{m.name} {format_cell(complex(m.eigenvalue), 'eigenvalue')} rad/s" for m in modes
            )
            + ")."
        )
    else:
        lines.append("Open loop: no eigenvalue in the right half-plane.")
    orbital = [m for m in results.design.modes if m.kind == "orbital"]
    miss = max(
        abs(complex(m.obtained) - complex(m.desired)) / abs(complex(m.desired)) for m in orbital
    )
    designs = results.comparison.designs
    rules = results.comparison.rules
    ea = designs["ea"]
    others = [d for key, d in designs.items() if key != "ea"]
    lines.append(
        f"EA design: attitude eigenvalues within {100 * miss:.2g} % of the targets, closed "
        f"loop {'stable' if ea.stable else 'NOT stable'}, eigenvector condition "
        f"number {format_cell(ea.condition_number)}, gain norm "
        f"{format_cell(ea.gain_norm)}; worst {'Table 3' if paper_study else 'decoupling-rule'} "
        "coupling "
        f"{format_cell(ea.worst_coupling(rules))}, against "
        + ", ".join(f"{format_cell(d.worst_coupling(rules))} for {d.label}" for d in others)
        + "."
    )
    steps = {axis: models["nonlinear"] for axis, models in results.simulation.ea.metrics.items()}
    settling = [stepped(m, axis, "settling_time") for axis, m in steps.items()]
    deflection = max(scalar(m, "peak_deflection") for m in steps.values())
    lines.append(
        "Nonlinear step manoeuvres (EA): settling times "
        + ", ".join(f"{a} {format_cell(t)} s" for a, t in zip(steps, settling, strict=True))
        + f"; largest panel tip deflection {format_cell(1e3 * deflection)} mm."
    )
    mu = results.robustness
    if not isinstance(mu, NotComputed):
        rs, rp = mu.robust_stability, mu.robust_performance
        rs_peak = f"{format_cell(rs.peak_upper)} at {format_cell(rs.peak_frequency)} rad/s"
        if mu.robust_stability_peak < rs.peak_upper:
            rs_peak = (
                f"at most {format_cell(mu.robust_stability_peak)} (certified over all "
                f"frequencies by the margin; the grid's bound reaches {rs_peak})"
            )
        if paper_study:
            lines.append(
                f"mu-analysis (EA): robust stability peak {rs_peak} (the paper: about 0.9 "
                f"near 27.7 rad/s), robust performance peak {format_cell(rp.peak_upper)} (the "
                "paper: below 1)."
            )
        else:
            lines.append(
                f"mu-analysis (EA): robust stability peak {rs_peak}, robust performance peak "
                f"{format_cell(rp.peak_upper)}."
            )
    elif mu.reason == "skipped":
        lines.append(f"mu-analysis: {mu.message}.")
    else:
        lines.append(f"mu-analysis: FAILED: {mu.message}.")
    imp = results.implementation
    if imp is not None and imp.loop is not None:
        line = (
            f"Digital controller (T = {imp.implementation.sample_time:g} s, delay "
            f"{imp.implementation.delay:g} s): sampled loop "
            f"{'stable' if imp.loop.stable else 'NOT stable'}, max |z| "
            f"{imp.loop.spectral_radius:.6f}"
        )
        if imp.margins is not None and imp.margins.stable:
            worst = imp.margins.margins.worst()
            line += (
                f"; smallest phase margin {format_cell(worst.phase_margin_deg)} deg, delay "
                f"margin {format_cell(worst.delay_margin_s)} s ({worst.delay_margin_at})"
            )
        lines.append(line + " (section Implementation).")
    campaign = results.campaign
    if isinstance(campaign, NotComputed):
        lines.append(f"Monte Carlo campaign: FAILED: {campaign.message}.")
    elif campaign is not None and campaign.summary.failure is not None:
        f = campaign.summary.failure
        lines.append(
            f"Monte Carlo campaign (EA gain, {f.samples:,} samples): failure probability "
            f"{format_cell(f.estimate)}, {100 * f.confidence:.0f} % interval "
            f"[{format_cell(f.low)}, {format_cell(f.high)}] (section Monte Carlo campaign)."
        )
    return tuple(lines)


def about_section(run: RunInfo, commands: Sequence[str], *, paper_study: bool = False) -> Section:
    """How the report was made: the steps and their run times, and how to redo each part.

    Parameters
    ----------
    run : RunInfo
        The steps' times, the whole study's and the versions.
    commands : sequence of str
        Single commands that recompute the parts of the study.
    paper_study : bool, optional
        True when the config reproduces the paper (its values are shown beside).

    Returns
    -------
    Section
    """
    steps = Table(
        key="steps",
        caption="Steps of the study and their run time",
        columns=(Column("step", "text"), Column("time (s)")),
        rows=(*tuple(run.step_s.items()), ("whole study", run.elapsed_s)),
    )
    return Section(
        key="about",
        title="How this report was made",
        explanation=(
            "Every number above was computed by flexsat in this run from the config alone"
            + (
                "; the paper's published values are shown beside them, never used in their place. "
                if paper_study
                else ". "
            )
            + "results.json, next to this page, holds every number at full precision (and each "
            "table's raw rows); report.md has the same content as Markdown and figures/ the "
            "figures as PNG files.",
            "Each part can be recomputed on its own: " + "; ".join(commands) + ".",
            f"flexsat {run.flexsat_version}, Python {run.python}.",
        ),
        items=(steps,),
    )
