"""``flexsat margins CONFIG [--json] [--plot FILE]``: gain, phase, delay and disk margins.

With ``[implementation]`` the sampled loop's margins follow the continuous ones (text), under
the key ``"digital"`` (``--json``), and in ``FILE-digital.png`` beside ``--plot FILE.png``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from flexsat.cli._common import (
    add_config_argument,
    add_json_argument,
    add_strict_argument,
    info,
    require_requirements,
    verdict_exit,
)

if TYPE_CHECKING:
    from flexsat.robust import ChannelMargins
    from flexsat.robustness import LoopMargins

__all__ = ["print_margins", "register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``margins`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-commands of the ``flexsat`` parser.
    """
    parser = subparsers.add_parser(
        "margins",
        help="gain, phase, delay and disk margins of the design's loop",
        description="Margins of the linear model closed by the [design] gain u = K x: "
        "loop-at-a-time gain, phase and delay margins at each wheel torque (the others "
        "closed), and balanced disk margins loop-at-a-time and multiloop at the plant input "
        "(torques) and output (states). With a [robustness] section its nominal parameter "
        "values are used (as flexsat robust). With an [implementation] section the same "
        "margins of the sampled loop (exact zero-order hold with the delay, broken in z) "
        'follow, and --json gives them under the key "digital".',
    )
    add_config_argument(parser)
    parser.add_argument(
        "--plot", type=Path, metavar="FILE", help="write the Nichols and disk-margin figure"
    )
    add_json_argument(parser)
    add_strict_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compute the margins, print them (or the JSON document), write the figure.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0 (a loop without margins is a result, flagged on stderr and in the JSON), or 3 with
        ``--strict`` when a checked requirement of ``[requirements]`` fails (the margins of
        the continuous loop and of the sampled one).
    """
    from flexsat.cli._common import check_plot_path, print_json
    from flexsat.files import save_figure
    from flexsat.robustness import analyse_all_margins
    from flexsat.study import load

    if args.plot is not None:
        check_plot_path(args.plot)
    # Read first, so that a bad [requirements] or --strict without one fails before any work.
    study = load(args.config)
    require_requirements(args, study)
    analysis = analyse_all_margins(args.config)
    result = analysis.continuous
    if result.note:
        info(f"flexsat margins: {result.note}")
    for found in (result, analysis.digital):
        if found is not None:
            info(f"flexsat margins: loop: {found.loop}")
    for found, kind in ((result, ""), (analysis.digital, "digital loop: ")):
        if found is not None and not found.stable:
            info(f"flexsat margins: WARNING: {kind}not every margin exists: {found.margins.reason}")
    if args.plot is not None:
        save_figure(result.plot(), args.plot)
        info(f"flexsat margins: wrote {args.plot}")
        if analysis.digital is not None:
            digital_plot = args.plot.with_name(f"{args.plot.stem}-digital{args.plot.suffix}")
            save_figure(analysis.digital.plot(), digital_plot)
            info(f"flexsat margins: wrote {digital_plot} (the sampled loop)")
    verdict = None
    if study.requirements is not None:
        from flexsat.requirements import check_requirements

        loops = [found for found in (result, analysis.digital) if found is not None]
        verdict = check_requirements(study.requirements, margins=loops)
    if args.json:
        document = analysis.as_dict()
        if verdict is not None:
            document["verdict"] = verdict.as_dict()
        print_json(document)
        return verdict_exit("margins", verdict, strict=args.strict, text=False)
    print_margins(result)
    if analysis.digital is not None:
        print_margins(analysis.digital)
    return verdict_exit("margins", verdict, strict=args.strict, text=True)


def _number(value: float | None, spec: str, unit: str) -> str:
    if value is None or not math.isfinite(value):
        return "inf" if value is not None and value > 0 else "-inf" if value is not None else "-"
    return f"{value:{spec}} {unit}"


def _samples(channel: ChannelMargins) -> str:
    """`` (x.xx samples, n whole)`` for a discrete loop's channel, else empty."""
    samples = channel.delay_margin_samples
    if samples is None or not math.isfinite(samples):
        return ""
    return f" ({samples:.3g} samples, {channel.delay_margin_whole_samples} whole)"


def print_margins(result: LoopMargins) -> None:
    """Print the margins as lines on stdout.

    Parameters
    ----------
    result : LoopMargins
        The margins.
    """
    m = result.margins
    nominal = ", ".join(f"{k} = {v:.4g}" for k, v in result.nominal.items())
    imp = result.implementation
    ctrl = result.controller
    measured = ctrl is not None and (ctrl.feedback != "state" or ctrl.integral)
    loop = (
        f"the {ctrl.loop}"
        if measured
        else "u = K x"
        if imp is None
        else f"the sampled loop u_k = K x_k (T = {imp.sample_time:g} s, delay {imp.delay:g} s)"
    )
    print(f"{result.name}: margins of {loop}" + (f" ({nominal})" if nominal else ""))
    if not result.any_stable:
        print(f"  no margins: {m.reason}")
        return
    classical = m.classical["input"]
    if classical.stable:
        print("  loop-at-a-time at the wheel torques (the others closed):")
        for ch in classical.channels:
            print(
                f"    {ch.name:<4} gain {_number(ch.gain_margin_lower_db, '+.3g', 'dB')} / "
                f"{_number(ch.gain_margin_upper_db, '+.3g', 'dB')}, "
                f"phase {_number(ch.phase_margin_deg, '.3g', 'deg')}, "
                f"delay {_number(ch.delay_margin_s, '.3g', 's')}" + _samples(ch)
            )
        if imp is not None:
            print(
                "    (delay margin: phase margin / crossover frequency, a continuous added "
                "delay; whole samples: the most z^-1 factors tolerated)"
            )
    else:
        print(f"  no loop-at-a-time margins at the wheel torques: {classical.reason}")
    outputs = "states" if ctrl is None or ctrl.feedback == "state" else "measured outputs"
    for location, label in (("input", "wheel torques"), ("output", outputs)):
        d = m.disk[location]
        if not d.stable:
            print(f"  no disk margins at the {label}: {d.reason}")
            continue
        worst = min(d.channels, key=lambda c: c.alpha)
        name = d.names[d.channels.index(worst)]
        lo, hi = worst.gain_margin_db
        print(
            f"  disk at the {label}: loop-at-a-time alpha {worst.alpha:.4g} ({name}: "
            f"{lo:+.3g}/{hi:+.3g} dB, {worst.phase_margin_deg:.3g} deg)"
        )
        if d.multiloop is not None:
            lo, hi = d.multiloop.gain_margin_db
            print(
                f"    multiloop alpha in [{d.multiloop.alpha:.4g}, "
                f"{d.multiloop_alpha_upper:.4g}] ({lo:+.3g}/{hi:+.3g} dB, "
                f"{d.multiloop.phase_margin_deg:.3g} deg in every channel at once)"
            )
