"""``flexsat design CONFIG [--json] [--plot FILE]``: the controller by eigenstructure assignment.

Prints the paper's Table 4 (desired and obtained eigenvalues, damping, natural frequency), the
gain K, the eigenvector condition number and the gain norm beside plain pole placement (scipy's
YT with the same eigenvalues), and the decoupling of each Table 3 pair, EA beside YT. With
``[design] feedback = "output"`` also the output gain K_y on the star tracker and gyros, the
eigenvalues assigned (requested, obtained) and those not assigned; an unstable closed loop is
warned about on stderr and is ``"stable": false`` in the JSON, whichever the feedback.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flexsat.cli._common import (
    add_config_argument,
    add_json_argument,
    add_strict_argument,
    bundled_example,
    info,
    require_requirements,
    verdict_exit,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``design`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-commands of the ``flexsat`` parser.
    """
    parser = subparsers.add_parser(
        "design",
        help="attitude controller by eigenstructure assignment (paper Table 4, Figure 4)",
        description="Design the attitude controller from the config's [design] section: "
        "desired eigenvalues per axis (or step requirements), decoupling rules (default the "
        "paper's Table 3), panel modes kept at their open-loop values. Prints Table 4, K, "
        "the conditioning and the decoupling beside plain pole placement (scipy YT).",
    )
    add_config_argument(parser, optional=True)
    add_json_argument(parser)
    parser.add_argument(
        "--plot",
        type=Path,
        metavar="FILE",
        help="write Figure 4 (open- and closed-loop eigenvalues) to FILE (.png, .pdf, .svg)",
    )
    parser.add_argument(
        "--export",
        type=Path,
        metavar="DIR",
        help="write the controller with row and column names to DIR/controller.json, "
        "controller.csv and controller.mat (MATLAB)",
    )
    add_strict_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Design, print the tables (or the JSON document), optionally write Figure 4.

    With ``[requirements]`` the verdict follows (``"verdict"`` in the JSON): the panel damping
    on the closed-loop eigenvalues; the others are listed as not checked.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0, or 3 with ``--strict`` when a checked requirement fails.
    """
    from flexsat.cli._common import check_plot_path, print_json
    from flexsat.design import DesignError, design, unstable_modes
    from flexsat.files import check_output_file, save_figure
    from flexsat.spacecraft import EFFECTIVE_NOTE
    from flexsat.study import load

    path = args.config if args.config is not None else bundled_example("paper.toml")
    study = load(path).require("design")
    options = study.design
    require_requirements(args, study)
    if args.plot is not None:
        check_output_file(args.plot, option="--plot")
        check_plot_path(args.plot)
    export = getattr(args, "export", None)
    if export is not None:
        from flexsat.design.export import check_export_dir

        check_export_dir(export)
    try:
        result = design(study.spacecraft, options)
    except DesignError as exc:
        raise _named(exc, study.source) from None
    unstable = unstable_modes(study.spacecraft, result)
    if export is not None:
        from flexsat.design.export import export_controller

        files = export_controller(result, export)
        info(f"flexsat design: controller written to {', '.join(str(f) for f in files)}")
    if args.plot is not None:
        save_figure(result.plot(), args.plot)
        info(f"flexsat design: Figure 4 written to {args.plot}")
    digital = None
    if study.implementation is not None:
        from flexsat.design.digital import digital_loop

        digital = digital_loop(study.spacecraft, result, study.implementation)
    observer = None
    if study.implementation is not None and study.sensors is not None:
        from flexsat.design.observer import observer_controller
        from flexsat.errors import ConfigError, InputError

        try:
            observer = observer_controller(
                study.spacecraft, result, study.implementation, study.sensors
            )
        except ConfigError:
            raise
        except InputError as exc:
            # No filter for these sensors on this model: the config's [sensors] asks for it.
            reason = str(exc).removeprefix("[sensors]: ")
            raise ConfigError("sensors", None, reason, str(study.source)) from None
    from flexsat.design.loop import loop_decoupling, study_controller

    # The loop that flies (the digital one with [implementation]) and Table 3 measured on it.
    flying = study_controller(study, result, digital=study.implementation is not None)
    decoupling = loop_decoupling(study.spacecraft, result, flying)
    info(f"flexsat design: loop: {flying.loop}")
    verdict = None
    if study.requirements is not None:
        from flexsat.requirements import check_requirements

        verdict = check_requirements(study.requirements, design=result)
    if args.json:
        document = {
            **result.as_dict(),
            "stable": not unstable,
            "unstable_modes": unstable,
            "loop": flying.as_dict(),
            "loop_decoupling": [
                {
                    "mode": c.mode,
                    "from": c.source,
                    "state_feedback": c.state_feedback,
                    "whole_loop": c.whole_loop,
                    "eigenvalue": c.eigenvalue,
                }
                for c in decoupling
            ],
        }
        if digital is not None:
            document = {**document, "digital": digital.as_dict()}
        if observer is not None:
            document = {**document, "observer": observer.as_dict()}
        if verdict is not None:
            document = {**document, "verdict": verdict.as_dict()}
        print_json(document)
    else:
        how = (
            "static output feedback on the star tracker and gyros"
            if result.output_gain is not None
            else "state feedback"
        )
        print(f"{result.name}: eigenstructure assignment ({options.method}, {how}) from {path}")
        print(result.table())
        if digital is not None:
            print(digital.table())
        if flying.feedback != "state" or flying.integral or flying.digital:
            print(f"Table 3 decoupling on the whole loop ({flying.loop}):")
            for c in decoupling:
                print(
                    f"  {c.mode:<6} from {c.source:<8} state feedback {c.state_feedback:.3g}, "
                    f"whole loop {c.whole_loop:.3g}"
                )
        if observer is not None:
            print(
                f"observer-based controller (Kalman filter, star tracker + gyros): max |z| = "
                f"{observer.spectral_radius:.6f} ({'stable' if observer.stable else 'UNSTABLE'})"
            )
    if unstable:
        info(
            "flexsat design: warning: the closed loop is UNSTABLE: "
            + "; ".join(f"{u['name']} at {_complex(u['eigenvalue'])} rad/s" for u in unstable)
        )
    if observer is not None and not observer.stable:
        info(
            "flexsat design: the observer-based digital loop is unstable (max |z| = "
            f'{observer.spectral_radius:.4f}; "stable": false)'
        )
    if digital is not None and not digital.stable:
        info(
            f"flexsat design: the digital loop is unstable at T = {digital.sample_time:g} s "
            f"with {digital.delay:g} s delay (max |z| = {digital.spectral_radius:.4f}; "
            '"stable": false)'
        )
    misses = result.assignment.unachieved
    if misses:
        where = sorted({result.state_names[miss.state] for miss in misses})
        worst = max(abs(miss.achieved - miss.desired) for miss in misses)
        info(
            f"flexsat design: {len(misses)} specified eigenvector entries ({', '.join(where)}) "
            f"are tied to others by the dynamics and were fitted, not forced (largest miss "
            f"{worst:.3g})"
        )
    if result.effective:
        info(f"flexsat design: {EFFECTIVE_NOTE}")
    return verdict_exit("design", verdict, strict=args.strict, text=not args.json)


def _named(exc: Exception, source: Path) -> Exception:
    """A :class:`flexsat.design.DesignError` as a config error naming the file and [design]."""
    from flexsat.errors import ConfigError

    return ConfigError("design", None, str(exc).removeprefix("[design]: "), str(source))


def _complex(pair: list[float]) -> str:
    re, im = pair
    return f"{re:.4g}" if im == 0 else f"{re:.4g}{im:+.4g}j"
