"""The ``flexsat`` command line: parse, call, print.

Each sub-command lives in its own module of this package (``flexsat.cli.<name>``) and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit code. Heavy imports belong inside that callable so that
``flexsat --help`` stays fast.

Bad input (a :class:`flexsat.InputError`: a config error or an impossible request; or a file
that cannot be opened) prints one message on stderr and exits 2, without a traceback; set
``FLEXSAT_DEBUG=1`` to see the traceback. Any other exception, a ``ValueError`` from deep in
numpy included, is a bug in flexsat: it shows its traceback and the exit code is 1.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from flexsat import __version__
from flexsat.errors import InputError

__all__ = ["COMMANDS", "build_parser", "main"]

# Sub-command modules, in the order of the pipeline.
COMMANDS: tuple[str, ...] = (
    "modal",
    "design",
    "simulate",
    "robust",
    "margins",
    "campaign",
    "run",
    "tune",
)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="flexsat",
        description="Attitude control of flexible spacecraft by eigenstructure assignment.",
    )
    parser.add_argument("--version", action="version", version=f"flexsat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"flexsat.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line and return its exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` when omitted.

    Returns
    -------
    int
        0 on success, 1 when a check the user asked for failed, 2 on bad input. Any other
        exception propagates (a bug: Python prints its traceback and exits 1).
    """
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        if os.environ.get("FLEXSAT_DEBUG"):
            raise
        print(f"flexsat {args.command}: error: {_message(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        # One line; a command may say what is kept and how to continue.
        hint = f"; {exc}" if str(exc) else ""
        print(f"flexsat {args.command}: interrupted{hint}", file=sys.stderr)
        return 130
    return int(code or 0)


def _message(exc: BaseException) -> str:
    if isinstance(exc, FileNotFoundError | IsADirectoryError | PermissionError) and exc.filename:
        return f"{exc.strerror}: {exc.filename}"
    return str(exc)
