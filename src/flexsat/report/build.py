"""The report of a study: its sections in order (each draws its figures with the result objects'
``plot``), the title, the summary at a glance and the metadata."""

from __future__ import annotations

from typing import Any

from flexsat.report import paper
from flexsat.report.document import Report
from flexsat.report.results import RunInfo, StudyResults
from flexsat.report.sections import (
    about_section,
    at_a_glance,
    campaign_section,
    comparison_section,
    decoupling_section,
    design_section,
    implementation_section,
    margins_section,
    open_loop_section,
    robustness_section,
    simulation_section,
    tuning_section,
    verdict_paragraph,
    verdict_section,
    what_holds,
)

__all__ = ["build_report"]


def build_report(results: StudyResults, *, tuning: Any = None) -> Report:
    """Build every section of the report of a study.

    Parameters
    ----------
    results : StudyResults
        From :func:`flexsat.report.study.run_study`.
    tuning : flexsat.tune.TuneResult, optional
        The search that found the study's design (``flexsat tune``): a section "Tuning"
        after the requirements.

    Returns
    -------
    Report
    """
    sc = results.study.spacecraft
    config = results.study.source
    # Only a config that says it reproduces the paper gets the paper's values beside its own.
    reproduces = results.study.reproduces == "paper"
    commands = [
        f"flexsat modal {config}",
        f"flexsat design {config} --plot {'figure-4' if reproduces else 'eigenvalues'}.png",
    ]
    sections = (
        verdict_section(results.verdict),
        *(() if tuning is None else (tuning_section(tuning),)),
        open_loop_section(results.modal, paper_study=reproduces),
        design_section(
            results.design,
            sc.input_names,
            paper_study=reproduces,
            spacecraft=sc,
            controllers=tuple(
                m.controller
                for m in (results.margins, results.digital_margins)
                if m is not None and m.controller is not None
            ),
        ),
        decoupling_section(results.comparison, paper_study=reproduces),
        comparison_section(results.comparison, paper_study=reproduces),
        simulation_section(
            results.simulation, list(results.comparison.designs), paper_study=reproduces
        ),
        robustness_section(
            results.robustness,
            {"ea": results.robustness, **results.robustness_comparison},
            paper_study=reproduces,
        ),
        margins_section(results.margins, results.digital_margins),
        *(
            ()
            if results.implementation is None
            else (
                implementation_section(results.implementation, results.margins, results.simulation),
            )
        ),
        *(() if results.campaign is None else (campaign_section(results.campaign, str(config)),)),
        about_section(results.run, commands, paper_study=reproduces),
    )
    # The first paragraph is the verdict (or that no requirements were given).
    verdict = verdict_paragraph(results.verdict)
    run = results.run
    if not reproduces:
        return Report(
            title=f"Design dossier of {sc.name!r}: attitude control by eigenstructure assignment",
            summary=(
                verdict,
                f"What holds for {sc.name!r} and what does not, from this run's results: "
                + what_holds(results),
                "This report is the design dossier of the spacecraft described by the config "
                "named above: its open-loop modes, a state-feedback gain u = K x (flown as the "
                "Design section's loop says) designed by eigenstructure assignment (EA) so that "
                "attitude manoeuvres do not "
                "excite the panels, with the eigenvalues requested and obtained and the "
                "eigenvector entries that could only be fitted, EA beside pole placement and "
                "LQR, linear and nonlinear manoeuvres, stability margins and a mu-analysis of "
                "robust stability and performance.",
                *at_a_glance(results, paper_study=False),
            ),
            metadata=_metadata(run),
            sections=sections,
        )
    return Report(
        title=f"flexsat study of {sc.name!r}: eigenstructure assignment for a flexible spacecraft",
        summary=(
            verdict,
            "This report reruns the study of the paper “" + paper.PAPER_TITLE + "” on the "
            "spacecraft described by the config named above: the open-loop modes of the "
            "linearised model, a static state-feedback controller u = K x designed by "
            "eigenstructure assignment (EA) so that attitude manoeuvres do not excite the solar "
            "panels, linear and "
            "nonlinear step manoeuvres, and a mu-analysis of robust stability and performance. "
            "Wherever the paper publishes a number it is shown beside flexsat's, with the "
            "difference.",
            *at_a_glance(results, paper_study=True),
        ),
        metadata=_metadata(run),
        sections=sections,
    )


def _metadata(run: RunInfo) -> tuple[tuple[str, str], ...]:
    return (
        ("config", run.config),
        ("spacecraft", run.spacecraft),
        ("flexsat", run.flexsat_version),
        ("date (UTC)", run.date),
        ("run time", f"{run.elapsed_s:.1f} s"),
    )
