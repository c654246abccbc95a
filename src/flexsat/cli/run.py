"""``flexsat run [CONFIG] --out DIR``: the paper's whole study in one command, and its report."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexsat.cli._common import (
    STRICT_EXIT,
    add_config_argument,
    add_json_argument,
    add_strict_argument,
    bundled_example,
    info,
    require_requirements,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-commands of the ``flexsat`` parser.
    """
    parser = subparsers.add_parser(
        "run",
        help="the whole study (modes, EA design, manoeuvres, mu-analysis) and its report",
        description="Run the paper's whole study on a spacecraft config: open-loop modal "
        "analysis, eigenstructure-assignment design (beside scipy YT pole placement and an LQR "
        "design of similar bandwidth), linear and nonlinear step manoeuvres on each axis, and "
        "the RS / NP / RP mu-analysis. Writes DIR/report.html (self-contained), DIR/report.md, "
        "DIR/results.json and DIR/figures/*.png, all at once at the end.",
    )
    add_config_argument(parser, optional=True)
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="report folder to create (refused if it exists and is not empty, unless --force)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a non-empty DIR (only once the new report is complete)",
    )
    add_json_argument(parser)
    add_strict_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the study, write the report folder, print a summary.

    With ``[requirements]`` the study's verdict (:func:`flexsat.report.verdict.study_verdict`:
    the EA design's requirements, those of the comparison designs where the study has their
    data, and which of them do better on a failed one) follows the summary: ``"verdict"`` in
    the JSON, equal to ``results.json["verdict"]``, and EA's table on stderr. The report opens
    with it.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        1 when a part of the study failed (the report is written and says which); else 3 with
        ``--strict`` when a checked requirement fails; else 0.
    """
    from flexsat.cli._common import print_json
    from flexsat.report.build import build_report
    from flexsat.report.output import check_output_dir, staged_directory, write_report
    from flexsat.report.study import run_study
    from flexsat.study import load

    path = args.config if args.config is not None else bundled_example("paper.toml")
    # Bad input fails here, before any work and before anything is written; the destination is
    # checked again when the finished report is moved into place.
    study = load(path).require("design")
    require_requirements(args, study)
    check_output_dir(args.out, force=args.force)
    with staged_directory(args.out, force=args.force) as staging:
        results = run_study(study)
        write_report(build_report(results), results.as_dict(), staging)
    summary = {**results.summary(), "out": str(args.out), "report": str(args.out / "report.html")}
    # the study's verdict, as results.json and the report have it
    verdict = results.verdict
    if verdict is not None:
        summary["verdict"] = verdict.as_dict()
    if args.json:
        print_json(summary)
    else:
        info(f"flexsat run: report written to {args.out / 'report.html'}")
        if verdict is not None:
            info(verdict.ea.table())
    for part, message in results.failed.items():
        info(f"flexsat run: {part} failed (the report says so): {message}")
    if results.failed:
        return 1
    if args.strict and verdict is not None and verdict.passed is False:
        info(f"flexsat run: --strict: {verdict.ea.summary()}")
        return STRICT_EXIT
    return 0
