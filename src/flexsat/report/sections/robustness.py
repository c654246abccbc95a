"""Robustness: the certified robust stability margin, RS, NP and RP peaks beside the paper's
claims (Figure 7), the destabilising perturbation, and the other designs' peaks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from flexsat.design.compare import LABELS
from flexsat.report import paper
from flexsat.report.document import Column, Figure, Section, Table, figure_png, format_cell
from flexsat.report.paper import relative_difference
from flexsat.report.results import NotComputed

if TYPE_CHECKING:
    from flexsat.robustness import RobustnessStudy

__all__ = ["figure_7", "robustness_section"]


def figure_7(robustness: RobustnessStudy, *, paper_study: bool = False) -> Figure:
    """Figure 7, the EA design's mu bounds over frequency, as a report figure.

    Parameters
    ----------
    robustness : RobustnessStudy
        The EA design's study.
    paper_study : bool, optional
        True: named as the paper's Figure 7; False: key ``mu``.

    Returns
    -------
    Figure
    """
    return Figure(
        "figure-7-mu" if paper_study else "mu",
        ("Figure 7 — mu" if paper_study else "Mu")
        + " over frequency for the EA design: upper (solid) and lower (dashed) "
        "bounds of robust stability and robust performance, and nominal performance; "
        "below the dotted line at 1 the property holds for the whole uncertainty set. The "
        "dash-dotted line is the certified bound on robust-stability mu at every frequency "
        "(1 / the margin's lower bound), the circle the destabilising perturbation found "
        "(1 / the margin's upper bound, at the critical frequency).",
        figure_png(robustness.plot()),
    )


def robustness_section(
    robustness: RobustnessStudy | NotComputed,
    comparison: Mapping[str, RobustnessStudy | NotComputed],
    *,
    paper_study: bool = False,
) -> Section:
    """RS, NP and RP peaks beside the paper's claims (Figure 7), and for the other designs.

    Parameters
    ----------
    robustness : RobustnessStudy or NotComputed
        The EA design's study (:func:`flexsat.robustness.study`), or why there is none
        (skipped: the config asks for no mu-analysis; failed). A study's ``plot`` draws
        Figure 7.
    comparison : mapping
        Design key -> its study, or why there is none.
    paper_study : bool, optional
        True when the config reproduces the paper: the peaks beside what its text says of
        Figure 7, with the differences. False: the peaks alone.

    Returns
    -------
    Section
    """
    explanation = [
        "The structured singular value mu measures how large an uncertainty (here: the "
        "parameters listed in the config's [robustness] section, within their ranges, and "
        "unmodelled dynamics on the wheel torques) must be to destabilise the loop (robust "
        "stability, RS) or to violate the weighted performance requirement (robust "
        "performance, RP); nominal performance (NP) is the weighted requirement on the model "
        "itself. A peak below 1 over all frequencies means the property holds for every "
        "uncertainty in the set. flexsat computes an upper and a lower bound; the true mu lies "
        "between them. The peaks are read on a frequency grid; the robust stability margin is "
        "not: its lower bound is certified at every frequency (no peak between grid points is "
        "missed), its upper bound is the size of a destabilising perturbation that was found "
        "and checked by a closed-loop pole on the imaginary axis.",
    ]
    if isinstance(robustness, NotComputed):
        why = (
            f"Not run: {robustness.message}."
            if robustness.reason == "skipped"
            else f"FAILED: {robustness.message}"
        )
        return Section(
            key="robustness",
            title="Robustness: mu-analysis",
            explanation=(*explanation, why),
        )
    explanation.append(f"Loop analysed: {robustness.loop} (the comparison designs: u = K x).")
    claim = paper.ROBUST_STABILITY
    rs = robustness.robust_stability
    # the margin's certified bound where it is below the grid's (it holds at every frequency)
    rs_upper = robustness.robust_stability_peak
    certified_note = (
        f"The robust stability row's upper bound is the margin's, certified over all "
        f"frequencies ({format_cell(rs_upper)}, 1 / the margin's lower bound): the grid's "
        f"solve stopped at {format_cell(rs.peak_upper)} at {format_cell(rs.peak_frequency)} "
        "rad/s, above it (a valid but looser bound; the figure shows both)."
        if rs_upper < rs.peak_upper
        else None
    )
    rows = [
        (
            "robust stability (RS)",
            rs_upper,
            rs.peak_lower,
            rs.peak_frequency,
            1.0 / rs_upper if rs_upper else None,
            rs_upper < 1.0,
            "below 1; peak ≈ 0.9 near the flexion frequency (27.7 rad/s)",
            relative_difference(rs_upper, claim.robust_stability_peak),
            relative_difference(rs.peak_frequency, claim.peak_frequency),
        )
    ]
    for peak, title, text in (
        (robustness.nominal_performance, "nominal performance (NP)", "—"),
        (robustness.robust_performance, "robust performance (RP)", "below 1 at all frequencies"),
    ):
        upper = peak.peak_upper
        rows.append(
            (
                title,
                upper,
                peak.peak_lower,
                peak.peak_frequency,
                None if not upper else 1.0 / upper,
                upper < 1.0,
                text,
                None,
                None,
            )
        )
    columns = (
        Column("property", "text"),
        Column("peak, upper bound"),
        Column("peak, lower bound"),
        Column("at frequency (rad/s)"),
        Column("1 / peak (grid)"),
        Column("below 1 at all frequencies"),
    )
    if paper_study:
        table = Table(
            key="mu-peaks",
            caption="Peaks of mu over frequency, EA design, beside what the paper reports",
            columns=(
                *columns,
                Column("paper (Figure 7, text)", "text"),
                Column("peak vs paper", "percent"),
                Column("frequency vs paper", "percent"),
            ),
            rows=tuple(rows),
            note="The paper prints no table for Figure 7; its text says the RS peak is about "
            "0.9 near the flexion frequency and that RS and RP stay below 1. Its uncertainty "
            "set and weights are not published, so only the shape can be compared."
            + ("" if certified_note is None else " " + certified_note),
        )
    else:
        table = Table(
            key="mu-peaks",
            caption="Peaks of mu over frequency, EA design",
            columns=columns,
            rows=tuple(row[: len(columns)] for row in rows),
            note=certified_note or "",
        )
    lower, upper = robustness.margin_bounds
    verdict = {True: "yes", False: "NO: destabilised inside the uncertainty", None: "undecided"}
    margin_table = Table(
        key="mu-margin",
        caption="Robust stability margin, certified over all frequencies (EA design)",
        columns=(
            Column("lower bound (guaranteed)"),
            Column("upper bound (destabilising)"),
            Column("gap", "percent"),
            Column("critical frequency (rad/s)"),
            Column("robustly stable for the stated uncertainty", "text"),
        ),
        rows=(
            (
                lower,
                upper if robustness.stability_margin.destabilised else None,
                robustness.stability_margin.gap,
                robustness.stability_margin.critical_frequency,
                verdict[robustness.robust_stable],
            ),
        ),
        note="The margin is the size of the smallest destabilising perturbation, relative to "
        "the uncertainty stated in [robustness] (1: its edge). Every perturbation smaller than "
        "the lower bound leaves the loop stable, at every frequency; one of the size of the "
        "upper bound destabilises it.",
    )
    items: list[Table | Figure] = [
        figure_7(robustness, paper_study=paper_study),
        margin_table,
        table,
    ]
    if robustness.worst_delta or robustness.unmodelled_size is not None:
        rows = [
            (n, delta, robustness.worst_values[n], robustness.worst_parameters[n])
            for n, delta in robustness.worst_delta.items()
        ]
        if robustness.unmodelled_size is not None:
            rows.append(("unmodelled dynamics (x weight)", robustness.unmodelled_size, None, None))
        items.append(
            Table(
                key="mu-worst-case",
                caption="Smallest destabilising perturbation found (the margin's upper bound)",
                columns=(
                    Column("parameter", "text"),
                    Column("normalised δ"),
                    Column("value"),
                    Column("relative change", "percent"),
                ),
                rows=tuple(rows),
                note="Closing the loop with these values puts an eigenvalue at "
                + format_cell(complex(robustness.critical_eigenvalue), "eigenvalue")
                + " rad/s, "
                + f"{robustness.distance_to_j_omega:.2g} from j × the critical "
                "frequency (the check that the upper bound is a real destabilising "
                "perturbation)."
                + (
                    ""
                    if robustness.unphysical is None
                    else " These values lie outside the physical model (the LFT extends it "
                    f"beyond its validity): {robustness.unphysical}."
                ),
            )
        )
    keys = list(comparison)
    compare_rows = []
    for key, title in (
        ("robust_stability", "RS peak, upper bound"),
        ("nominal_performance", "NP peak, upper bound"),
        ("robust_performance", "RP peak, upper bound"),
    ):
        compare_rows.append(
            (
                title,
                *(
                    None
                    if isinstance(comparison[k], NotComputed)
                    else comparison[k].peak_upper(key)
                    for k in keys
                ),
            )
        )
    errors = [
        f"{LABELS[k]}: {comparison[k].message}"
        for k in keys
        if isinstance(comparison[k], NotComputed)
    ]
    items.append(
        Table(
            key="mu-comparison",
            caption="mu peaks: EA beside pole placement and LQR",
            columns=(Column("quantity", "text"), *(Column(LABELS[k]) for k in keys)),
            rows=tuple(compare_rows),
            note=" ".join(
                [
                    "EA is swept on the config's frequency grid (as flexsat robust); the others "
                    "start from a coarser grid, refined around the peaks in the same way.",
                    *errors,
                ]
            ),
        )
    )
    return Section(
        key="robustness",
        title="Robustness: mu-analysis",
        explanation=tuple(explanation),
        items=tuple(items),
    )
