"""The report's section "Tuning": how ``flexsat tune`` found the design the report is about."""

from __future__ import annotations

import math
from typing import Any

from flexsat.report.document import Column, Figure, Section, Table, figure_png

__all__ = ["tuning_section"]

_SHOWN = 12
"""Candidates listed: the best by the search's ranking (feasible first, then the objective)."""


def tuning_section(result: Any) -> Section:
    """The search that produced the report's design, from its :class:`flexsat.tune.TuneResult`.

    Parameters
    ----------
    result : flexsat.tune.TuneResult

    Returns
    -------
    Section
        A summary table (candidates, feasible ones, finalists, seconds, the objective of the
        winner beside the one-pass design's), the best candidates with the stage each reached
        and why it stopped, and the Pareto figure of the objective against the tightest
        requirement margin.
    """
    feasible = sum(c.feasible for c in result.candidates)
    one_pass = result.one_pass
    summary = Table(
        key="tuning-summary",
        caption="The search (flexsat tune): what it tried and what it found.",
        columns=(Column("quantity", "text"), Column("value", "text")),
        rows=(
            ("candidates evaluated", str(len(result.candidates))),
            ("candidates meeting every checked requirement", str(feasible)),
            ("finalists given the expensive checks (margins, robust stability)",
             str(result.finalists_checked)),
            ("seconds to the first feasible design", _seconds(result.seconds_to_feasible)),
            ("seconds of the search (budget)", f"{result.seconds:.1f} ({result.budget:g})"),
            ("seed", str(result.seed)),
            (f"objective ({result.objective}) of the winner, candidate {result.best.index}",
             f"{result.best.objective:.4g}"),
            ("objective of the one-pass design (candidate 0)", f"{one_pass.objective:.4g}"),
            ("one-pass design fails",
             ", ".join(r.name for r in one_pass.verdict.failed) if one_pass.verdict else "-"),
        ),
    )  # fmt: skip
    ranked = sorted(
        result.candidates,
        key=lambda c: (not c.feasible, c.objective if math.isfinite(c.objective) else math.inf),
    )[:_SHOWN]
    best = Table(
        key="tuning-candidates",
        caption=f"The best {len(ranked)} of {len(result.candidates)} candidates (feasible "
        f"first, then by {result.objective}); DIR/history.parquet has them all.",
        columns=(
            Column("candidate", "text"),
            Column("stage reached", "text"),
            Column("feasible", "text"),
            Column(result.objective),
            Column("tightest requirement margin"),
            Column("why it stopped", "text"),
        ),
        rows=tuple(
            (
                str(c.index),
                c.stage,
                "yes" if c.feasible else "no",
                c.objective,
                c.tightest,
                c.error or ("" if c.feasible else _failed(c)),
            )
            for c in ranked
        ),
    )
    figure = Figure(
        key="tuning-pareto",
        caption=f"Every candidate's {result.objective} against its tightest requirement "
        "margin (normalised; >= 0 meets it).",
        png=figure_png(result.plot()),
    )
    return Section(
        key="tuning",
        title="Tuning",
        explanation=(
            "The design of this report was found by flexsat tune: it searched the design's free "
            "choices (each axis's eigenvalue inside the region the requirements allow, the panel "
            "modes kept or damped, the decoupling sets, the EA method), cheap checks first "
            "(eigenvalues, a linear step, the nonlinear steps), the margins and the certified "
            "robust stability margin for the finalists only, and kept the feasible design with "
            "the best objective.",
        ),
        items=(summary, best, figure),
    )


def _seconds(value: float | None) -> str:
    return "none found" if value is None else f"{value:.1f}"


def _failed(candidate: Any) -> str:
    failed = () if candidate.verdict is None else candidate.verdict.failed
    return "fails " + ", ".join(r.name for r in failed) if failed else ""
