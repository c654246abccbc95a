"""What ``flexsat tune`` found: every candidate, the winner, its ``[design]``, the Pareto figure."""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexsat.names import AXES
from flexsat.requirements import RequirementResult, Verdict

if TYPE_CHECKING:
    import pyarrow
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from flexsat.design.options import DesignOptions
    from flexsat.design.result import Design
    from flexsat.study import Study

__all__ = ["STAGES", "Candidate", "Choice", "TuneResult", "design_toml", "tuned_config"]

STAGES = ("design", "manoeuvre", "finalist")
"""The checks a candidate reached, in order of cost (:mod:`flexsat.tune.search`)."""


@dataclass(frozen=True)
class Choice:
    """The free choices of one design.

    Attributes
    ----------
    eigenvalues : mapping of str to complex
        Each axis's closed-loop eigenvalue (Im > 0), rad/s.
    keep_bending : bool
        Keep the panel modes at their open-loop eigenstructure, or move them to
        ``bending_damping``.
    bending_damping : float
        Damping ratio of the moved panel modes.
    decoupling : mapping of str to tuple of str
        Each axis's decoupling set (coordinate kinds).
    method : str
        The :func:`flexsat.ea.assign` method.
    """

    eigenvalues: Mapping[str, complex]
    keep_bending: bool
    bending_damping: float
    decoupling: Mapping[str, tuple[str, ...]]
    method: str

    def options(self, base: DesignOptions) -> DesignOptions:
        """``base`` (the config's ``[design]``) with these choices.

        Parameters
        ----------
        base : DesignOptions

        Returns
        -------
        DesignOptions
        """
        return dataclasses.replace(
            base,
            eigenvalues=dict(self.eigenvalues),
            keep_bending=self.keep_bending,
            bending_damping=self.bending_damping,
            decoupling=dict(self.decoupling),
            method=self.method,
        )

    def columns(self) -> dict[str, Any]:
        """Flat values for the history: per axis re, im (rad/s), damping, natural frequency
        (rad/s) and decoupling set (comma-separated); the panel treatment and the method."""
        out: dict[str, Any] = {}
        for axis in AXES:
            z = complex(self.eigenvalues[axis])
            out[f"{axis}_re"] = z.real
            out[f"{axis}_im"] = z.imag
            out[f"{axis}_damping"] = -z.real / abs(z)
            out[f"{axis}_natural_frequency"] = abs(z)
        out["keep_bending"] = self.keep_bending
        out["bending_damping"] = self.bending_damping
        for axis in AXES:
            out[f"{axis}_decoupling"] = ",".join(self.decoupling.get(axis, ()))
        out["method"] = self.method
        return out


@dataclass(frozen=True)
class Candidate:
    """One design tried, and how far it got.

    Attributes
    ----------
    index : int
        Order drawn (0: the config's one-pass design).
    choice : Choice
    stage : str
        The last check it reached (:data:`STAGES`).
    verdict : Verdict or None
        The requirements as far as checked (None when the design itself failed).
    feasible : bool
        Every checked requirement passes, the finalists' checks included.
    objective : float
        The objective (NaN when not computed at the stage reached).
    gain_norm : float
        ||K||_F, N m per state unit.
    tightest : float
        The smallest margin / |target| over the checked requirements (negative: one fails).
    seconds : float
        When its last check ended, s from the start of the search.
    error : str or None
        Why it stopped before the requirements (the design or a manoeuvre failed).
    """

    index: int
    choice: Choice
    stage: str
    verdict: Verdict | None
    feasible: bool
    objective: float
    gain_norm: float
    tightest: float
    seconds: float
    error: str | None = None


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float | int):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, Sequence):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def design_toml(options: DesignOptions, comment: str = "") -> str:
    """The ``[design]`` section (with ``[design.decoupling]``) that gives ``options``.

    Parameters
    ----------
    options : DesignOptions
    comment : str, optional
        Lines put first as TOML comments.

    Returns
    -------
    str
        TOML text; :func:`flexsat.design.options_from_config` of it gives ``options`` back
        (eigenvalues to the last bit: floats are written by ``repr``).
    """
    lines = [f"# {line}" if line else "#" for line in comment.splitlines()]
    lines.append("[design]")
    pairs = ", ".join(
        f"{axis} = [{complex(options.eigenvalues[axis]).real!r}, "
        f"{complex(options.eigenvalues[axis]).imag!r}]"
        for axis in AXES
    )
    lines.append(f"eigenvalues = {{ {pairs} }}  # rad/s")
    lines.append(f"method = {_toml_value(options.method)}")
    lines.append(f"keep_bending = {_toml_value(options.keep_bending)}")
    lines.append(f"bending_damping = {_toml_value(float(options.bending_damping))}")
    lines.append(f"fit_tolerance = {_toml_value(float(options.rtol))}")
    if options.feedback != "state":
        lines.append(f"feedback = {_toml_value(options.feedback)}")
    if options.integral:
        lines.append("integral = true")
        poles = ", ".join(
            f"{axis} = {float(options.integral_eigenvalues[axis])!r}" for axis in AXES
        )
        lines.append(f"integral_eigenvalues = {{ {poles} }}")
    lines.append("")
    lines.append("[design.decoupling]")
    for axis in AXES:
        lines.append(f"{axis} = {_toml_value(list(options.decoupling.get(axis, ())))}")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class TuneResult:
    """The search's outcome (:func:`flexsat.tune.tune`).

    Attributes
    ----------
    name : str
        Spacecraft name.
    objective : str
        The ``[tune] objective`` (:data:`flexsat.tune.OBJECTIVES`).
    seed : int
    budget : float
        Seconds allowed, s.
    seconds : float
        Seconds the search took, s.
    seconds_to_feasible : float or None
        Seconds to the first feasible design; None when none was found.
    candidates : tuple of Candidate
        Every candidate, in the order drawn.
    best : Candidate
        The winner (feasible, best objective) or the best compromise (none feasible: the
        largest tightest margin among the candidates that reached the furthest stage).
    design : Design
        The design of ``best`` (without YT's comparison).
    design_options : DesignOptions
        The ``[design]`` of ``best``.
    finalists_checked : int
        Candidates that got the expensive checks.
    """

    name: str
    objective: str
    seed: int
    budget: float
    seconds: float
    seconds_to_feasible: float | None
    candidates: tuple[Candidate, ...]
    best: Candidate
    design: Design
    design_options: DesignOptions
    finalists_checked: int

    @classmethod
    def from_candidates(
        cls,
        study: Study,
        candidates: Sequence[Candidate],
        *,
        objective: str,
        seed: int,
        budget: float,
        seconds: float,
        seconds_to_feasible: float | None,
        finalists_checked: int,
        designs: Mapping[int, Design],
    ) -> TuneResult:
        """Pick the winner (or the best compromise) among ``candidates``.

        Parameters
        ----------
        study : Study
            The tuned config (its ``[design]`` gives the fixed choices).
        candidates : sequence of Candidate
        objective, seed, budget, seconds, seconds_to_feasible, finalists_checked
            As the attributes.
        designs : mapping of int to Design
            Each candidate's design by index (those that could be designed).

        Returns
        -------
        TuneResult
        """
        from flexsat.tune.options import OBJECTIVES

        sign = 1.0 if OBJECTIVES[objective] == "min" else -1.0
        feasible = [c for c in candidates if c.feasible]
        if feasible:
            best = min(feasible, key=lambda c: (sign * c.objective, c.index))
        else:
            reached = [c for c in candidates if c.index in designs and c.verdict is not None]
            pool = reached or list(candidates)
            furthest = max(STAGES.index(c.stage) for c in pool)
            best = max(
                (c for c in pool if STAGES.index(c.stage) == furthest),
                key=lambda c: (c.tightest, -c.index),
            )
        return cls(
            name=study.spacecraft.name,
            objective=objective,
            seed=seed,
            budget=budget,
            seconds=seconds,
            seconds_to_feasible=seconds_to_feasible,
            candidates=tuple(candidates),
            best=best,
            design=designs.get(best.index),
            design_options=best.choice.options(study.design),
            finalists_checked=finalists_checked,
        )

    @property
    def feasible(self) -> bool:
        """A design meeting every checked requirement was found."""
        return self.best.feasible

    @property
    def one_pass(self) -> Candidate:
        """Candidate 0: the config's own ``[design]``."""
        return self.candidates[0]

    @property
    def verdict(self) -> Verdict | None:
        """The best candidate's requirements (as far as checked)."""
        return self.best.verdict

    @property
    def blocking(self) -> tuple[RequirementResult, ...]:
        """The requirements the best candidate fails (empty when feasible)."""
        return () if self.verdict is None else self.verdict.failed

    @property
    def not_checked(self) -> tuple[str, ...]:
        """The requirements the search could not check on the best candidate."""
        if self.verdict is None:
            return ()
        return tuple(r.name for r in self.verdict.requirements if r.passed is None)

    def history(self) -> pyarrow.Table:
        """Every candidate as a row: its choices, stage, feasibility, objective, tightest
        margin, and each requirement's achieved value (NaN when not checked) and pass.

        Returns
        -------
        pyarrow.Table
            Columns ``candidate``, ``stage``, ``feasible``, ``objective``, ``gain_norm``,
            ``tightest_margin``, ``seconds``, ``error``, the :meth:`Choice.columns`, then
            ``<requirement>`` (achieved, in the requirement's unit) and ``<requirement>:pass``
            for every requirement of the config.
        """
        import pyarrow as pa

        names: list[str] = []
        for c in self.candidates:
            for r in c.verdict.requirements if c.verdict is not None else ():
                if r.name not in names:
                    names.append(r.name)
        rows = []
        for c in self.candidates:
            row: dict[str, Any] = {
                "candidate": c.index,
                "stage": c.stage,
                "feasible": c.feasible,
                "objective": c.objective,
                "gain_norm": c.gain_norm,
                "tightest_margin": c.tightest,
                "seconds": c.seconds,
                "error": c.error,
                **c.choice.columns(),
            }
            found: dict[str, RequirementResult] = {}
            for r in c.verdict.requirements if c.verdict is not None else ():
                # several rows of one name (one per loop): the worst one
                if r.name not in found or (
                    r.margin is not None
                    and (found[r.name].margin is None or r.margin < found[r.name].margin)
                ):
                    found[r.name] = r
            for name in names:
                r = found.get(name)
                row[name] = math.nan if r is None or r.achieved is None else float(r.achieved)
                row[f"{name}:pass"] = None if r is None else r.passed
            rows.append(row)
        return pa.Table.from_pylist(rows)

    def as_dict(self) -> dict[str, Any]:
        """The ``flexsat tune --json`` document's result part."""
        return {
            "spacecraft": self.name,
            "feasible": self.feasible,
            "seconds_to_feasible": self.seconds_to_feasible,
            "seconds": self.seconds,
            "budget": self.budget,
            "seed": self.seed,
            "candidates": len(self.candidates),
            "finalists_checked": self.finalists_checked,
            "objective": {"name": self.objective, "value": self.best.objective},
            "design": {
                **{
                    "eigenvalues": {
                        axis: [z.real, z.imag]
                        for axis, z in (
                            (a, complex(self.design_options.eigenvalues[a])) for a in AXES
                        )
                    }
                },
                "method": self.design_options.method,
                "keep_bending": self.design_options.keep_bending,
                "bending_damping": self.design_options.bending_damping,
                "decoupling": {a: list(self.design_options.decoupling.get(a, ())) for a in AXES},
            },
            "candidate": self.best.index,
            "verdict": None if self.verdict is None else self.verdict.as_dict(),
            "blocking": [r.as_dict() for r in self.blocking],
            "not_checked": list(self.not_checked),
            "one_pass": {
                "feasible": self.one_pass.feasible,
                "failures": [r.name for r in self.one_pass.verdict.failed]
                if self.one_pass.verdict is not None
                else [self.one_pass.error],
            },
        }

    def plot(self, ax: Axes | None = None) -> Figure:
        """The Pareto figure: objective against the tightest requirement margin.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; a new figure (no GUI) when omitted.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from flexsat.tune.figure import pareto_plot

        return pareto_plot(self, ax)


_HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")


def tuned_config(
    text: str, design: str, source: Path | None = None, destination: Path | None = None
) -> str:
    """A config's text with its ``[design]`` tables (``[design]``, ``[design.*]``) replaced.

    Parameters
    ----------
    text : str
        The config file's TOML.
    design : str
        The new ``[design]`` section (:func:`design_toml`), appended at the end.
    source, destination : pathlib.Path, optional
        The folders of the config read and of the one written: the files the config names
        relative to its own folder (``[[appendages]] modal_data``) are then named relative to
        ``destination``, so that the written config reads the same files.

    Returns
    -------
    str
        Every other line of ``text`` as it was (comments included, the relative paths moved),
        then ``design``.
    """
    if source is not None and destination is not None:
        text = _moved_paths(text, source, destination)
    kept, inside = [], False
    for line in text.splitlines():
        header = _HEADER.match(line)
        if header:
            name = header.group(1).replace('"', "").replace("'", "").strip()
            inside = name == "design" or name.startswith("design.")
        if not inside:
            kept.append(line)
    return "\n".join(kept).rstrip() + "\n\n" + design


def _moved_paths(text: str, source: Path, destination: Path) -> str:
    """``text`` with each relative ``modal_data`` path (as ``[[appendages]]`` give it, in a
    table or an inline table) rewritten from ``source``'s folder to ``destination``'s."""
    import os
    import tomllib

    appendages = tomllib.loads(text).get("appendages", [])
    names = {
        entry["modal_data"]
        for entry in appendages
        if isinstance(entry, dict) and isinstance(entry.get("modal_data"), str)
    }
    for name in sorted(names):
        if Path(name).is_absolute():
            continue
        moved = Path(os.path.relpath((source / name).resolve(), destination.resolve())).as_posix()
        pattern = re.compile(r"(\bmodal_data\s*=\s*)([\"'])" + re.escape(name) + r"\2")
        text = pattern.sub(
            lambda m, moved=moved: f"{m.group(1)}{m.group(2)}{moved}{m.group(2)}", text
        )
    return text
