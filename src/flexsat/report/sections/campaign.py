"""The Monte Carlo campaign of ``[campaign]``: failure probability, worst samples by the
requirement they fail, histograms with units and the requirements' limits."""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexsat.campaign.settings import DEFAULT_REPORT_SAMPLES
from flexsat.report.document import Column, Figure, Section, Table, figure_png, format_cell
from flexsat.report.results import NotComputed

if TYPE_CHECKING:
    from flexsat.report.results import CampaignResults

__all__ = ["campaign_section"]


def _failure_text(campaign: CampaignResults) -> str:
    f = campaign.summary.failure
    if f is None:
        return "The dataset has no pass/fail column."
    return (
        f"Failure probability {format_cell(f.estimate)} ({f.failures:,} of {f.samples:,} "
        f"samples miss a requirement); {100 * f.confidence:.0f} % {f.method} interval "
        f"[{format_cell(f.low)}, {format_cell(f.high)}]."
    )


def _samples_text(campaign: CampaignResults, config: str) -> str:
    settings, run = campaign.settings, campaign.summary.samples
    what = (
        "closed-loop eigenvalues"
        if settings.compute == "eigenvalues"
        else "closed-loop eigenvalues and the [simulation] step manoeuvre"
    )
    text = (
        f"Each sample is the spacecraft with the parameters of [campaign.parameters] drawn from "
        f"their spread (seed {settings.seed}), closed by the nominal EA gain; it computes the "
        f"{what}."
    )
    if campaign.capped:
        defaults = " and ".join(f"{n:,} {kind}" for kind, n in DEFAULT_REPORT_SAMPLES.items())
        return text + (
            f" This report runs the first {run:,} of the campaign's {settings.samples:,} samples "
            f"([campaign] report_samples, default {defaults} samples, to keep flexsat run's "
            f"time bounded; docs/config.md#campaign); `flexsat campaign {config} --out DIR` "
            "runs them all (sample i is the same in both)."
        )
    return text + f" All {run:,} samples of the campaign are run."


def campaign_section(campaign: CampaignResults | NotComputed, config: str) -> Section:
    """The campaign's summary, its worst samples by requirement and its histograms.

    Parameters
    ----------
    campaign : CampaignResults or NotComputed
        From the study (NotComputed when it failed).
    config : str
        The config file, for the command that runs the whole campaign.

    Returns
    -------
    Section
    """
    if isinstance(campaign, NotComputed):
        return Section(
            key="campaign",
            title="Monte Carlo campaign",
            explanation=(f"The campaign of [campaign] FAILED: {campaign.message}",),
        )
    summary = campaign.summary
    by_requirement = Table(
        key="campaign-requirements",
        caption="Samples failing each requirement of the campaign, and the one that misses it most",
        columns=(
            Column("requirement", "text"),
            Column("metric", "text"),
            Column("limit"),
            Column("unit", "text"),
            Column("samples failing"),
            Column("worst sample", "text"),
            Column("its value"),
            Column("missed by"),
        ),
        rows=tuple(
            (
                name,
                row["metric"],
                row["limit"],
                row["unit"],
                row["failures"],
                str(row["worst"][0]["index"]) if row["worst"] else None,
                row["worst"][0]["value"] if row["worst"] else None,
                row["worst"][0]["by"] if row["worst"] else None,
            )
            for name, row in summary.by_requirement.items()
        ),
        note="stable: no closed-loop eigenvalue with a positive real part (its metric "
        "max_real_part, 1/s); the others are the keys of [campaign.requirements].",
    )
    parameters = list(campaign.settings.parameters)
    worst = Table(
        key="campaign-worst",
        caption=f"Worst samples (failing ones first, ranked by {summary.worst_by}) and the "
        "requirements each fails",
        columns=(
            Column("sample", "text"),
            Column(f"{summary.worst_by} ({summary.units.get(summary.worst_by, '')})"),
            Column("fails", "text"),
            *(Column(f"{name} ({summary.units.get(name, '')})") for name in parameters),
        ),
        rows=tuple(
            (
                str(row["index"]),
                row[summary.worst_by],
                ", ".join(
                    f"{f['requirement']} ({f['metric']} {format_cell(f['value'])}, limit "
                    f"{format_cell(f['limit'])})"
                    for f in row.get("failed", ())
                )
                or "none",
                *(row[name] for name in parameters),
            )
            for row in summary.worst
        ),
    )
    figure = Figure(
        key="campaign-histograms",
        caption="Histograms of the sampled parameters and the metrics, with units; each "
        "requirement of [campaign.requirements] is a red dashed line at its limit (with the "
        "count of samples failing it), the failing side shaded.",
        png=figure_png(summary.plot()),
    )
    return Section(
        key="campaign",
        title="Monte Carlo campaign",
        explanation=(_samples_text(campaign, config), _failure_text(campaign)),
        items=(by_requirement, worst, figure),
    )
