"""One loader for every command, the report and the campaign: a config file made a :class:`Study`.

:func:`load` reads the TOML file once, validates the spacecraft sections and builds the
:class:`~flexsat.spacecraft.Spacecraft`, then validates every other section present with its
owner's parser (:data:`SECTIONS`), so that bad input fails before any work is done, with the
file, key and value named. A command then asks for what it needs with :meth:`Study.require`,
which words a missing section the same way everywhere.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.errors import ConfigError

if TYPE_CHECKING:
    from flexsat.campaign.settings import CampaignSettings
    from flexsat.design.digital import ImplementationOptions
    from flexsat.design.observer import SensorOptions
    from flexsat.design.options import DesignOptions
    from flexsat.requirements import Requirements
    from flexsat.robustness.options import RobustnessOptions
    from flexsat.sim.options import SimulationOptions
    from flexsat.spacecraft import Config, Spacecraft, SpacecraftParams
    from flexsat.tune.options import TuneOptions

__all__ = [
    "DESIGN_BANDWIDTH_FACTOR",
    "MAX_MODE_FREQUENCY",
    "MIN_DESIGN_BANDWIDTH",
    "REPRODUCTIONS",
    "SECTIONS",
    "Study",
    "bundled_example",
    "load",
]

MAX_MODE_FREQUENCY = 1e5
"""Largest open-loop |eigenvalue| of a model, rad/s: each input may be in its range and their
combination still give modes no integrator follows (a 1e-6 kg panel of stiffness 1e12 N m^2)."""

DESIGN_BANDWIDTH_FACTOR = 10.0
"""A requested closed-loop eigenvalue may be at most this many times faster than the model's
fastest open-loop mode (or :data:`MIN_DESIGN_BANDWIDTH`, whichever is larger)."""

MIN_DESIGN_BANDWIDTH = 10.0
"""Floor of the design bandwidth limit, rad/s (a rigid model's fastest mode is its orbit's)."""

REPRODUCTIONS = ("paper",)
"""The values of the top-level key ``reproduces``: the published studies a config may reproduce
(``"paper"``: the report sets its results beside the paper's, :mod:`flexsat.report.paper`)."""


def _design(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.design.options import options_from_config

    return options_from_config(section, source, tuple(a.name for a in params.appendages))


def _simulation(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.sim.options import options_from_config

    return options_from_config(section, source)


def _robustness(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.robustness.options import options_from_config

    return options_from_config(section, params, source)


def _campaign(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.campaign.settings import parse_campaign

    return parse_campaign(section, source)


def _implementation(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.design.digital import options_from_config

    return options_from_config(section, source)


def _sensors(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.design.observer import options_from_config

    return options_from_config(section, source)


def _requirements(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.requirements import requirements_from_config

    return requirements_from_config(section, source)


def _tune(section: Mapping[str, Any], params: SpacecraftParams, source: str) -> Any:
    from flexsat.tune.options import tune_options_from_config

    return tune_options_from_config(section, source)


SECTIONS: Mapping[str, Callable[[Mapping[str, Any], SpacecraftParams, str], Any]] = {
    "design": _design,
    "simulation": _simulation,
    "robustness": _robustness,
    "campaign": _campaign,
    "implementation": _implementation,
    "sensors": _sensors,
    "requirements": _requirements,
    "tune": _tune,
}
"""The sections beside the spacecraft's, each with its validator ``(section, params, source)``;
the :class:`Study` field of the same name holds the result. (Their names are also
``flexsat.spacecraft.params.OTHER_SECTIONS``, which the spacecraft's reader accepts.)"""


@dataclass(frozen=True)
class Study:
    """A validated config: its spacecraft and the options of every section present.

    Attributes
    ----------
    source : Path
        The config file.
    config : flexsat.spacecraft.Config
        The validated spacecraft parameters (``config.params``) and the raw other sections.
    document : mapping
        The whole TOML document as read (for identities of results, e.g. a campaign's).
    spacecraft : Spacecraft
        Built from ``config.params``.
    design : DesignOptions or None
        ``[design]``; None when the section is absent.
    simulation : SimulationOptions
        ``[simulation]``; its defaults when the section is absent.
    robustness : RobustnessOptions or None
        ``[robustness]``; None when absent.
    campaign : CampaignSettings or None
        ``[campaign]``; None when absent.
    implementation : ImplementationOptions or None
        ``[implementation]`` (the digital controller); None when absent.
    sensors : SensorOptions or None
        ``[sensors]`` (star tracker, gyros: the observer); None when absent.
    requirements : Requirements or None
        ``[requirements]`` (what the controller must achieve, checked by the commands); None
        when absent.
    tune : TuneOptions or None
        ``[tune]`` (what ``flexsat tune`` improves); None when absent.
    reproduces : str or None
        The top-level ``reproduces`` (one of :data:`REPRODUCTIONS`): the published study this
        config reproduces, whose values the report shows beside its own; None when absent (the
        report is then about this spacecraft alone).
    """

    source: Path
    config: Config
    document: Mapping[str, Any]
    spacecraft: Spacecraft
    design: DesignOptions | None
    simulation: SimulationOptions
    robustness: RobustnessOptions | None
    campaign: CampaignSettings | None
    implementation: ImplementationOptions | None = None
    sensors: SensorOptions | None = None
    requirements: Requirements | None = None
    tune: TuneOptions | None = None
    reproduces: str | None = None

    def has(self, section: str) -> bool:
        """True when the config file has the section.

        Parameters
        ----------
        section : str
            A name of :data:`SECTIONS`.

        Returns
        -------
        bool
        """
        return section in self.config.sections

    def require(self, *sections: str) -> Study:
        """Check that the config has these sections; return the study itself.

        Parameters
        ----------
        *sections : str
            Names of :data:`SECTIONS` a computation needs.

        Returns
        -------
        Study
            ``self``, for ``load(path).require("design").design``.

        Raises
        ------
        ConfigError
            ``missing section [name] (docs/config.md)``, naming the file.
        """
        for section in sections:
            if not self.has(section):
                raise ConfigError(
                    section, None, f"missing section [{section}] (docs/config.md)", str(self.source)
                )
        return self


def load(path: str | Path, *, overrides: Mapping[str, Mapping[str, Any]] | None = None) -> Study:
    """Read and validate a config file: the spacecraft and every section present.

    Parameters
    ----------
    path : str or Path
        A TOML config.
    overrides : mapping, optional
        Section name -> keys that replace the file's (e.g. command-line options); they go
        through the same checks, and messages name "the file or the command line".

    Returns
    -------
    Study

    Raises
    ------
    ConfigError
        For a missing or unreadable file or a section that is not valid; the message names
        the file, the key and the value.

    Examples
    --------
    >>> from flexsat import study
    >>> paper = study.load(study.bundled_example("paper.toml"))
    >>> paper.spacecraft.n_coordinates, paper.require("design").design.method
    (7, 'robust')
    >>> paper.robustness.parameters[0].name
    'hub.inertia.x'
    """
    from flexsat.config import read_toml
    from flexsat.spacecraft import build, parse_config

    source = Path(path)
    document = read_toml(source)
    config = parse_config(document, source=str(source), default_name=source.stem)
    reproduces = _reproduces(document, str(source))
    sections = dict(config.sections)
    where = {name: str(source) for name in SECTIONS}
    for name, keys in (overrides or {}).items():
        sections[name] = {**sections.get(name, {}), **keys}
        where[name] = f"{source} or the command line"
    options = {
        name: parse(sections[name], config.params, where[name]) if name in sections else None
        for name, parse in SECTIONS.items()
    }
    if options["simulation"] is None:
        options["simulation"] = SECTIONS["simulation"]({}, config.params, str(source))
    spacecraft = build(config.params)
    fastest = _check_modes(spacecraft, config.params, str(source))
    if options["design"] is not None:
        _check_design_bandwidth(options["design"], sections["design"], fastest, where["design"])
        if options["design"].feedback == "output" and options["sensors"] is None:
            raise ConfigError(
                "design.feedback",
                "output",
                "static output feedback needs a [sensors] section (star tracker and gyros: "
                "the measured outputs)",
                where["design"],
            )
    return Study(
        source=source,
        config=config,
        document=document,
        spacecraft=spacecraft,
        **options,
        reproduces=reproduces,
    )


def _reproduces(document: Mapping[str, Any], source: str) -> str | None:
    """The top-level ``reproduces``: None when absent, else one of :data:`REPRODUCTIONS`."""
    from flexsat.config import take_str

    value = take_str(document, "reproduces", default=None, source=source)
    if value is not None and value not in REPRODUCTIONS:
        known = ", ".join(repr(name) for name in REPRODUCTIONS)
        raise ConfigError("reproduces", value, f"unknown published study (known: {known})", source)
    return value


def _model_key(spacecraft: Spacecraft, params: SpacecraftParams, coordinate: int) -> str:
    """The config key behind one generalised coordinate, for messages."""
    import re

    if params.structure is not None:
        return "structure"
    found = re.match(r"[qr](\d+)", spacecraft.coordinates[coordinate])
    if found is None:
        return "hub.inertia"
    return f"panels[{int(found.group(1)) - 1}]"


def _check_modes(spacecraft: Spacecraft, params: SpacecraftParams, source: str) -> float:
    """Refuse a model whose open-loop modes cannot be computed or integrated; return the
    fastest |eigenvalue|, rad/s."""
    a, b = spacecraft.state_matrices()
    nq = spacecraft.n_coordinates
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ConfigError(
            "structure" if params.structure is not None else "panels",
            None,
            "the model's matrices are not finite (an input too large or too small for the others)",
            source,
        )
    values, vectors = np.linalg.eig(a)
    speeds = np.abs(values)
    j = int(np.argmax(speeds))
    if speeds[j] > MAX_MODE_FREQUENCY:
        coordinate = int(np.argmax(np.abs(vectors[:nq, j])))
        raise ConfigError(
            _model_key(spacecraft, params, coordinate),
            None,
            f"gives an open-loop mode of {speeds[j]:.3g} rad/s (coordinate "
            f"{spacecraft.coordinates[coordinate]}), beyond the {MAX_MODE_FREQUENCY:g} rad/s "
            "that can be integrated; check its masses, lengths and stiffnesses",
            source,
        )
    return float(speeds[j])


def _check_design_bandwidth(
    design: DesignOptions, section: Mapping[str, Any], fastest: float, source: str
) -> None:
    """Refuse requested eigenvalues far beyond the model's fastest mode (issue 12, item 11)."""
    limit = max(DESIGN_BANDWIDTH_FACTOR * fastest, MIN_DESIGN_BANDWIDTH)
    given = section.get("eigenvalues", {})
    for axis, value in design.eigenvalues.items():
        if abs(value) > limit:
            if isinstance(given, Mapping) and axis in given:
                key, shown = f"design.eigenvalues.{axis}", given[axis]
            else:
                key, shown = f"design.requirements.{axis}", section["requirements"][axis]
            raise ConfigError(
                key,
                shown,
                f"asks for a mode of {abs(value):.3g} rad/s, more than {limit:.3g} rad/s "
                f"({DESIGN_BANDWIDTH_FACTOR:g} times the model's fastest mode, "
                f"{fastest:.3g} rad/s, or {MIN_DESIGN_BANDWIDTH:g} rad/s): such a loop cannot "
                "be integrated in reasonable time and no actuator acts that fast",
                source,
            )


def bundled_example(name: str = "paper.toml") -> Path:
    """Return the path of a bundled example config.

    A wheel carries the examples inside the package (``flexsat/examples``); a source checkout
    (editable install) has them in ``examples/`` at the repository root.

    Parameters
    ----------
    name : str, optional
        File name, e.g. ``"minisat.toml"``.

    Returns
    -------
    Path

    Raises
    ------
    FileNotFoundError
        When no bundled example has that name.
    """
    package_dir = Path(__file__).resolve().parent
    for folder in (package_dir / "examples", package_dir.parents[1] / "examples"):
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(2, "bundled example not found", name)
