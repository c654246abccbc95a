"""``flexsat modal CONFIG [--json] [--sweep NAME=START:STOP:STEP [--plot FILE]]``: open-loop modes
of a spacecraft (the paper's Table 1), or how they move over a parameter (a drive angle)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from flexsat.cli._common import add_config_argument, add_json_argument, bundled_example, info

__all__ = ["register", "run", "sweep_values"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``modal`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-commands of the ``flexsat`` parser.
    """
    parser = subparsers.add_parser(
        "modal",
        help="open-loop eigenvalues, damping and natural frequencies, modes named",
        description="Open-loop modal analysis of the linearised spacecraft (paper Table 1): "
        "one line per conjugate or real +- pair, named from where its energy lies.",
    )
    add_config_argument(parser, optional=True)
    add_json_argument(parser)
    parser.add_argument(
        "--sweep",
        metavar="NAME=START:STOP:STEP",
        help="tabulate the flexible modes over a parameter, e.g. array_left.angle=0:180:10 (an "
        "appendage's drive angle, deg) or any parameter of the registry (STOP included)",
    )
    parser.add_argument(
        "--plot", type=Path, metavar="FILE", help="with --sweep: draw the frequencies to FILE"
    )
    parser.set_defaults(func=run)


def sweep_values(text: str) -> tuple[str, np.ndarray]:
    """Parse ``NAME=START:STOP:STEP`` into the name and the values (STOP included).

    Parameters
    ----------
    text : str
        The ``--sweep`` argument.

    Returns
    -------
    name : str
    values : ndarray

    Raises
    ------
    InputError
        For a malformed argument.
    """
    from flexsat.errors import InputError

    name, _, spec = text.partition("=")
    parts = spec.split(":")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--sweep {text}: must be NAME=START:STOP:STEP, e.g. array_left.angle=0:180:10"
        ) from None
    if not name or step <= 0 or stop < start or not np.all(np.isfinite([start, stop, step])):
        raise InputError(f"--sweep {text}: need a name, START <= STOP and STEP > 0")
    count = int(np.floor((stop - start) / step + 1e-9)) + 1
    if count > 1000:
        raise InputError(f"--sweep {text}: {count} values, at most 1000")
    return name, start + step * np.arange(count)


def run(args: argparse.Namespace) -> int:
    """Print the modal table (or its JSON document) and return 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.
    """
    from flexsat import modal
    from flexsat.cli._common import print_json
    from flexsat.study import load

    path = args.config if args.config is not None else bundled_example("paper.toml")
    if args.plot is not None and args.sweep is None:
        from flexsat.errors import InputError

        raise InputError("--plot: only with --sweep")
    if args.sweep is not None:
        return _sweep(args, path)
    analysis = modal.analyse(load(path).spacecraft)
    if args.json:
        if analysis.note:
            info(f"flexsat modal: {analysis.note}")
        print_json(analysis.as_dict())
    else:
        print(f"{analysis.name}: open-loop modes ({path})")
        print(analysis.table())
    return 0


def _sweep(args: argparse.Namespace, path: Path) -> int:
    from flexsat import modal
    from flexsat.cli._common import check_plot_path, print_json
    from flexsat.files import check_output_file, save_figure
    from flexsat.study import load

    name, values = sweep_values(args.sweep)
    if args.plot is not None:
        check_output_file(args.plot, option="--plot")
        check_plot_path(args.plot)
    params = load(path).spacecraft.params
    result = modal.sweep(params, name, values)
    if args.plot is not None:
        save_figure(result.plot(), args.plot)
        info(f"flexsat modal: figure written to {args.plot}")
    if args.json:
        print_json(result.as_dict())
    else:
        print(f"{params.name}: flexible modes over {name} ({path})")
        print(result.table())
    return 0
