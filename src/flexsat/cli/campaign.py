"""``flexsat campaign``: a Monte Carlo campaign on local processes or a Dask cluster."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from flexsat.cli._common import (
    add_config_argument,
    add_json_argument,
    add_strict_argument,
    info,
    print_json,
    require_requirements,
    to_jsonable,
    verdict_exit,
)

SUMMARY_FILE = "summary.json"
FIGURE_FILE = "histograms.png"


__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``campaign`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-commands of the ``flexsat`` parser.
    """
    parser = subparsers.add_parser(
        "campaign",
        help="Monte Carlo campaign over the spacecraft's parameter spread",
        description=(
            "Sample the spacecraft's uncertain parameters ([campaign] in the config), close each "
            "sample with the nominal design's gain, and compute closed-loop eigenvalues or step "
            "manoeuvres and the requirements. Results go to a Parquet dataset in DIR, chunk by "
            "chunk; an interrupted campaign continues with --resume."
        ),
    )
    add_config_argument(parser)
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help="number of samples (default: campaign.samples)",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="campaign folder")
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="K",
        help="local worker processes (default: one per CPU)",
    )
    engine.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tls://HOST:8786 (see docs/scaling.md: a "
        "plain tcp:// scheduler runs any code sent to it)",
    )
    for flag, what in (
        ("--tls-ca-file", "certificate authority that signed the cluster's certificates"),
        ("--tls-cert", "this client's certificate"),
        ("--tls-key", "this client's private key (default: in --tls-cert)"),
    ):
        parser.add_argument(
            flag, type=Path, default=None, metavar="PEM", help=f"tls:// scheduler: {what}"
        )
    parser.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        metavar="C",
        help="samples per chunk (default: campaign.chunk_size)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the campaign already in DIR"
    )
    parser.add_argument(
        "--worst", type=int, default=5, metavar="N", help="worst samples to list (default 5)"
    )
    add_json_argument(parser)
    add_strict_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the campaign, then summarise it; return the exit code.

    With ``[requirements]`` the verdict (``max_failure_probability`` on the summary) is printed
    after the summary and is ``"verdict"`` in the JSON and in ``summary.json``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0, or 3 with ``--strict`` when a checked requirement fails.
    """
    from flexsat.campaign import DaskExecutor, LocalExecutor, run_campaign
    from flexsat.campaign.executors import connect_dask, dask_security
    from flexsat.campaign.spacecraft import build_campaign, campaign_summary
    from flexsat.errors import InputError
    from flexsat.files import atomic_write, save_figure
    from flexsat.study import load

    for option, value in (
        ("--samples", args.samples),
        ("--workers", args.workers),
        ("--chunk-size", args.chunk_size),
    ):
        if value is not None and value < 1:
            raise InputError(f"{option} = {value}: must be at least 1")
    if args.worst < 0:
        raise InputError(f"--worst = {args.worst}: must not be negative")

    loaded = load(args.config)
    require_requirements(args, loaded)
    requirements = loaded.requirements
    security = dask_security(args.scheduler, args.tls_ca_file, args.tls_cert, args.tls_key)
    spec, settings = build_campaign(args.config, samples=args.samples, chunk_size=args.chunk_size)
    client = None
    if args.scheduler is not None:
        # Connect first: an unreachable scheduler must not leave a new, empty DIR behind.
        client = connect_dask(args.scheduler, security=security)
        executor: Any = DaskExecutor(client)
        engine = f"Dask cluster at {args.scheduler}"
    else:
        workers = args.workers or min(os.cpu_count() or 1, spec.n_chunks)
        executor = LocalExecutor(workers)
        engine = f"{workers} local process{'es' if workers > 1 else ''}"

    def announce(store: Any) -> None:
        info(f"campaign: loop: {spec.context.loop}")
        for message in store.discarded:
            info(f"campaign: {message}")
        done = store.samples_done
        resumed = f", {done:,} done before" if done else ""
        info(
            f"campaign: {spec.samples:,} samples ({settings.compute}{resumed}) in chunks of "
            f"{spec.chunk_size:,} on {engine} -> {args.out}"
        )

    document: dict[str, Any] = {"loop": spec.context.loop}
    verdicts: list[Any] = []

    def summarise(table: Any, outcome: Any) -> None:
        # Still under the folder's lock, so that a second process cannot race these files.
        summary = campaign_summary(table, outcome, settings, worst=args.worst)
        document.update(summary.as_dict())
        document["run"]["recomputed_chunks"] = list(outcome.discarded)
        if requirements is not None:
            from flexsat.requirements import check_requirements

            verdicts.append(check_requirements(requirements, campaign=summary))
            document["verdict"] = verdicts[-1].as_dict()
        figure_path = save_figure(summary.plot(), args.out / FIGURE_FILE)
        summary_path = args.out / SUMMARY_FILE
        document["files"] = {
            "dataset": str(args.out),
            "summary": str(summary_path),
            "figure": str(figure_path),
        }
        text = json.dumps(to_jsonable(document), indent=1, allow_nan=False).encode()
        atomic_write(summary_path, lambda handle: handle.write(text))

    try:
        run_campaign(
            spec,
            args.out,
            executor=executor,
            resume=args.resume,
            on_open=announce,
            finish=summarise,
        )
    except KeyboardInterrupt:
        raise KeyboardInterrupt(
            f"the chunks done are kept, continue with --resume --out {args.out}"
        ) from None
    finally:
        if client is not None:
            client.close()
    verdict = verdicts[-1] if verdicts else None
    if args.json:
        print_json(document)
    else:
        _print_summary(document, list(settings.parameters))
    return verdict_exit("campaign", verdict, strict=args.strict, text=not args.json)


def _print_summary(document: dict[str, Any], parameters: list[str]) -> None:
    run = document["run"]
    done = (
        f"{run['computed']:,} computed now, {run['samples_per_minute']:,.0f} samples/min"
        if run["computed"]
        else "all computed before"
    )
    print(f"{document['samples']:,} samples in {run['directory']} ({done})")
    failure = document["failure"]
    print(
        f"failure probability {failure['estimate']:.4g} ({failure['failures']:,} of "
        f"{failure['samples']:,} samples miss a requirement); {100 * failure['confidence']:.0f} % "
        f"{failure['method']} interval [{failure['low']:.4g}, {failure['high']:.4g}]"
    )
    worst_by = document["worst_by"]
    columns = ["index", worst_by, "requirements_met", *parameters]
    print(f"worst samples by {worst_by}:")
    print("  " + "  ".join(f"{name:>14.14s}" for name in columns))
    for row in document["worst"]:
        cells = (
            f"{row[name]:>14.5g}" if isinstance(row[name], float) else f"{row[name]!s:>14s}"
            for name in columns
        )
        print("  " + "  ".join(cells))
    print(f"summary: {document['files']['summary']}; histograms: {document['files']['figure']}")
