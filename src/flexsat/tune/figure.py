"""The Pareto figure of a search: objective against the tightest requirement margin."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from flexsat.plotting import axes_grid

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from flexsat.tune.result import TuneResult

__all__ = ["pareto_plot"]

_LABELS = {
    "gain_norm": "gain norm ||K||_F (N m per state unit)",
    "stability_margin": "robust stability margin (certified lower bound)",
    "wheel_torque": "peak wheel torque / limit",
}
"""Axis label of each objective, with its unit."""


def _finite(values: list[float]) -> np.ndarray:
    """``values`` as an array with the non-finite ones as NaN (not drawn)."""
    out = np.asarray(values, dtype=float)
    return np.where(np.isfinite(out), out, np.nan)


def pareto_plot(result: TuneResult, ax: Axes | None = None) -> Figure:
    """Each candidate's objective against its tightest requirement margin (margin / |target|).

    Candidates right of the dashed line (margin >= 0) meet every requirement checked so far;
    the filled ones are feasible (the finalists' checks passed). The line joins the Pareto
    front (a larger margin or a better objective, not both, beats each point on it); the winner
    (or the best compromise) and the one-pass design are marked.

    Parameters
    ----------
    result : TuneResult
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when omitted.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from flexsat.tune.options import OBJECTIVES

    figure, axes = axes_grid(ax, (1, 1), (6.4, 4.4))
    axis = axes[0, 0]
    objective = result.objective
    # the objective of each candidate, or its gain norm where it was not computed
    shown = [c.objective if np.isfinite(c.objective) else c.gain_norm for c in result.candidates]
    margin = _finite([max(c.tightest, -1.0) for c in result.candidates])
    value = _finite(shown)
    feasible = np.array([c.feasible for c in result.candidates])
    axis.scatter(margin[~feasible], value[~feasible], s=18, marker="o", facecolors="none",
                 edgecolors="tab:gray", label="candidates")  # fmt: skip
    axis.scatter(margin[feasible], value[feasible], s=30, color="tab:blue", label="feasible")
    sign = 1.0 if OBJECTIVES[objective] == "min" else -1.0
    order = np.argsort(-margin)
    front, best = [], np.inf
    for i in order:
        if np.isfinite(margin[i]) and np.isfinite(value[i]) and sign * value[i] < best:
            best = sign * value[i]
            front.append(i)
    if front:
        axis.plot(margin[front], value[front], color="tab:blue", lw=1.0, label="Pareto front")
    one = result.one_pass
    axis.scatter([margin[one.index]], [value[one.index]], marker="s", s=60, color="tab:red",
                 label="one-pass design")  # fmt: skip
    b = result.best
    axis.scatter([margin[b.index]], [value[b.index]], marker="*", s=160, color="tab:orange",
                 label="winner" if b.feasible else "best compromise", zorder=5)  # fmt: skip
    axis.axvline(0.0, color="k", ls="--", lw=0.8)
    axis.set_xlabel("tightest requirement margin (margin / |target|; >= 0 meets it)")
    label = _LABELS[objective]
    if objective == "stability_margin":
        label += " (gain norm where not computed)"
    axis.set_ylabel(label)
    if np.nanmin(value) > 0 and np.nanmax(value) / np.nanmin(value) > 30:
        axis.set_yscale("log")
    axis.set_title(f"{result.name}: {len(result.candidates)} candidates, seed {result.seed}")
    axis.legend(fontsize="small")
    axis.grid(True, alpha=0.3)
    return figure
