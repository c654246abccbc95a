"""``flexsat tune CONFIG [--out DIR] [--budget SECONDS] [--seed N] [--json]``: to requirements."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexsat.cli._common import (
    STRICT_EXIT,
    add_config_argument,
    add_json_argument,
    add_strict_argument,
    info,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``tune`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-commands of the ``flexsat`` parser.
    """
    parser = subparsers.add_parser(
        "tune",
        help="search the design's free choices for one that meets every [requirements]",
        description="Search the [design]'s free choices (axis eigenvalues inside the region "
        "the [requirements] allow, the panel modes kept or damped, the decoupling sets, the EA "
        "method) for a design that meets every requirement, cheap checks first (design, "
        "manoeuvres), the margins and the certified robust stability margin for the finalists; "
        "then improve the [tune] objective. Writes DIR/design.toml (the tuned [design]), "
        "DIR/config.toml (the config with it, for flexsat run), DIR/history.parquet, "
        "DIR/pareto.png and the winner's report in DIR/report/.",
    )
    add_config_argument(parser)
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="folder to create (default: CONFIG's name + '-tune'; refused if it exists and is "
        "not empty, unless --force)",
    )
    parser.add_argument(
        "--budget",
        type=float,
        default=120.0,
        metavar="SECONDS",
        help="seconds for the search, finalists' checks included (default 120; the report is "
        "written after it)",
    )
    parser.add_argument("--seed", type=int, help="seed of the search (default: [tune] seed, 0)")
    parser.add_argument(
        "--max-candidates",
        type=int,
        dest="max_candidates",
        metavar="N",
        help="stop drawing after N candidates (a search that does not depend on the speed)",
    )
    parser.add_argument(
        "--no-report", action="store_true", help="do not write the winner's report (DIR/report/)"
    )
    parser.add_argument(
        "--force", action="store_true", help="replace a non-empty DIR once the new one is complete"
    )
    add_json_argument(parser)
    add_strict_argument(parser)
    parser.set_defaults(func=run)


def _check_arguments(args: argparse.Namespace) -> None:
    from flexsat.errors import InputError

    if not args.budget > 0 or args.budget != args.budget or args.budget == float("inf"):
        raise InputError(f"--budget {args.budget:g}: must be a positive number of seconds")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed {args.seed}: must be a whole number >= 0")
    if args.max_candidates is not None and args.max_candidates < 1:
        raise InputError(f"--max-candidates {args.max_candidates}: must be at least 1")


def _write(result: Any, study: Any, folder: Path, report: bool) -> tuple[list[str], Any]:
    """The files of DIR (inside the staging folder), their names relative to DIR; and the
    verdict of the winner's report (``flexsat run``'s, None without the report)."""
    import pyarrow.parquet as pq

    from flexsat.files import save_figure
    from flexsat.study import load
    from flexsat.tune.result import design_toml, tuned_config

    status = "meets every requirement" if result.feasible else "best compromise (infeasible)"
    comment = (
        f"flexsat tune {study.source}: candidate {result.best.index} of "
        f"{len(result.candidates)}, {status}\nobjective {result.objective} = "
        f"{result.best.objective:.6g}, seed {result.seed}"
    )
    design = design_toml(result.design_options, comment)
    (folder / "design.toml").write_text(design)
    config = folder / "config.toml"
    # the config's relative paths (modal data files) are relative to its own folder
    text = tuned_config(study.source.read_text(), design, study.source.parent, folder)
    config.write_text(text)
    tuned = load(config)
    # the written config gives back the design that was checked (no silent change on the way)
    if tuned.design != result.design_options:
        raise AssertionError("config.toml does not give back the tuned [design]")
    pq.write_table(result.history(), folder / "history.parquet")
    save_figure(result.plot(), folder / "pareto.png")
    written = ["design.toml", "config.toml", "history.parquet", "pareto.png"]
    if not report:
        return written, None
    from flexsat.report.build import build_report
    from flexsat.report.output import write_report
    from flexsat.report.study import run_study

    info("flexsat tune: the winner's report (flexsat run of DIR/config.toml)")
    results = run_study(tuned)
    (folder / "report").mkdir()
    write_report(build_report(results, tuning=result), results.as_dict(), folder / "report")
    written.append("report/report.html")
    return written, None if results.verdict is None else results.verdict.ea


def run(args: argparse.Namespace) -> int:
    """Search, write DIR, print the outcome.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0 (an analysis, feasible or not); 3 with ``--strict`` when no design meets every
        requirement.
    """
    from flexsat.cli._common import print_json
    from flexsat.files import check_output_dir, staged_directory
    from flexsat.study import load
    from flexsat.tune import tune

    _check_arguments(args)
    study = load(args.config).require("design", "requirements")
    out = args.out if args.out is not None else Path(f"{args.config.stem}-tune")
    check_output_dir(out, force=args.force)
    with staged_directory(out, force=args.force) as staging:
        result = tune(study, budget=args.budget, seed=args.seed, max_candidates=args.max_candidates)
        _say(result)
        written, checked = _write(result, study, staging, report=not args.no_report)
    files = [str(out / name) for name in written]
    if checked is not None:
        # the report's own verdict: every requirement on flexsat run's results, mu included
        info(f"flexsat tune: the winner's report: {_passes(checked)}")
    if args.json:
        document = {**result.as_dict(), "files": files}
        document["report_verdict"] = None if checked is None else checked.as_dict()
        print_json(document)
    else:
        if result.verdict is not None:
            print(result.verdict.table())
        print(f"wrote {', '.join(files)}")
    if args.strict and not result.feasible:
        info(f"flexsat tune: --strict: no design meets every requirement ({_blocking(result)})")
        return STRICT_EXIT
    return 0


def _passes(verdict: Any) -> str:
    if verdict.passed:
        return "every requirement met"
    return verdict.summary() if verdict.passed is False else "nothing checkable"


def _blocking(result: Any) -> str:
    return "; ".join(
        f"{r.name} {r.achieved if r.achieved is not None else '-'} (target {r.target})"
        for r in result.blocking
    )


def _say(result: Any) -> None:
    """The outcome on stderr: times, the winner or what blocks."""
    n = len(result.candidates)
    if result.feasible:
        info(
            f"flexsat tune: first feasible design after {result.seconds_to_feasible:.1f} s; "
            f"final design after {result.seconds:.1f} s ({n} candidates, "
            f"{result.finalists_checked} finalists checked): candidate {result.best.index}, "
            f"{result.objective} {result.best.objective:.6g}"
        )
    else:
        info(
            f"flexsat tune: no design meets every requirement in {result.seconds:.1f} s "
            f"({n} candidates); blocking: {_blocking(result) or result.best.error}; best "
            f"compromise: candidate {result.best.index}"
        )
    if result.not_checked:
        info(f"flexsat tune: not checked by the search: {', '.join(result.not_checked)}")
