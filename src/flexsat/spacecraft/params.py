"""Spacecraft parameters: frozen, validated objects read from the TOML config.

The spacecraft sections of a config are ``[hub]``, ``[orbit]``, ``[[panels]]``,
``[[appendages]]`` (:mod:`flexsat.spacecraft.appendages`), ``[wheels]``, ``[calibration]`` and
``[structure]`` (the last an alternative to ``[hub]``, ``[[panels]]`` and ``[[appendages]]``),
plus the top-level ``name``. The other known sections (``[design]``, ``[simulation]``,
``[robustness]``, ``[campaign]``) belong to other modules and are returned raw in
:attr:`Config.sections`. Every key is documented in ``docs/config.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexsat.config import (
    read_toml,
    reject_unknown,
    take_choice,
    take_float,
    take_floats,
    take_int,
    take_str,
    take_table,
)
from flexsat.errors import ConfigError
from flexsat.names import AXES, FLEXIBLE_KINDS
from flexsat.spacecraft.appendages import BEAM_KEYS, Appendage, appendages_from_config
from flexsat.spacecraft.modes import MAX_MODES
from flexsat.spacecraft.wheels import WheelArray, wheels_from_config

__all__ = [
    "EARTH_MU",
    "EARTH_RADIUS",
    "OTHER_SECTIONS",
    "STUDY_KEYS",
    "Calibration",
    "Config",
    "HubParams",
    "OrbitParams",
    "PanelParams",
    "SpacecraftParams",
    "StructureParams",
    "WheelParams",
    "check_inertia",
    "circular_orbit_rate",
    "parse_config",
    "read_config",
    "take_beam_properties",
]

EARTH_MU = 3.986004418e14
"""Earth's gravitational parameter, m^3/s^2."""
EARTH_RADIUS = 6378137.0
"""Earth's equatorial radius, m."""

OTHER_SECTIONS = (
    "design",
    "simulation",
    "robustness",
    "campaign",
    "implementation",
    "sensors",
    "requirements",
    "tune",
)
"""Top-level sections owned by other modules, returned unvalidated in :attr:`Config.sections`."""

PANEL_SIDES = ("+y", "-y", "+x", "-x")

# Sane ranges of the physical inputs, SI units (issue 12, item 5). Values outside them are not
# spacecraft: they overflow the assembly (1e308), make it singular (1e-300) or give modes that
# no integrator can follow. Each is inclusive; docs/config.md and docs/reliability.md list them.
LENGTH_RANGE = (1e-6, 1e6)
"""Lengths (hub size, panel length, width, root offset), m."""
MASS_RANGE = (1e-6, 1e6)
"""Panel masses, kg."""
INERTIA_RANGE = (1e-6, 1e12)
"""Hub principal moments of inertia, kg m^2."""
STIFFNESS_RANGE = (1e-6, 1e12)
"""Panel bending (EI) and torsional (GJ) stiffness, N m^2."""
PANEL_RANGES = {
    "length": LENGTH_RANGE,
    "width": LENGTH_RANGE,
    "mass": MASS_RANGE,
    "bending_stiffness": STIFFNESS_RANGE,
    "torsional_stiffness": STIFFNESS_RANGE,
}
"""Ranges of a uniform panel's (or beam appendage's) required properties, SI."""


def take_beam_properties(
    table: Mapping[str, Any], path: str, source: str | None
) -> dict[str, float]:
    """The required properties of a uniform panel or beam appendage, checked against
    :data:`PANEL_RANGES`.

    Parameters
    ----------
    table : mapping
        A ``[[panels]]`` or beam ``[[appendages]]`` table.
    path : str
        Its dotted path, for messages.
    source : str or None
        The config file, for messages.

    Returns
    -------
    dict
        ``length``, ``width`` (m), ``mass`` (kg), ``bending_stiffness``,
        ``torsional_stiffness`` (N m^2).
    """
    return {
        key: take_float(table, key, path, positive=True, minimum=low, maximum=high, source=source)
        for key, (low, high) in PANEL_RANGES.items()
    }


MAX_DAMPING_RATIO = 1.0
"""Largest structural damping ratio of a panel mode (critical damping)."""
MAX_ALTITUDE = 1e9
"""Largest orbit altitude, m (the Moon is at 3.8e8 m)."""
MAX_ORBIT_RATE = 1.0
"""Largest orbit rate, rad/s (a grazing Earth orbit has 1.2e-3 rad/s)."""
# The wheel limits' ranges (MAX_WHEEL_TORQUE, MAX_WHEEL_MOMENTUM) live in spacecraft/wheels.py.
MAX_CALIBRATION = 1e12
"""Largest magnitude of a calibration term (N m/rad, N m s/rad)."""
MAX_MATRIX_ENTRY = 1e15
"""Largest magnitude of a ``[structure]`` matrix entry (SI)."""


@dataclass(frozen=True)
class HubParams:
    """The rigid hub.

    Attributes
    ----------
    inertia : tuple of 3 float
        Principal moments of inertia ``(Ix, Iy, Iz)`` about the hub's centre of mass, kg m^2.
    size : tuple of 3 float or None
        Edge lengths ``(a, b, c)`` along x, y, z, m; sets the default panel root offset.
    """

    inertia: tuple[float, float, float]
    size: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class OrbitParams:
    """A circular orbit.

    Attributes
    ----------
    rate : float
        Orbit rate n, rad/s.
    altitude : float or None
        Altitude, m, when the config gave it (the rate then follows from it).
    """

    rate: float
    altitude: float | None = None


@dataclass(frozen=True)
class PanelParams:
    """A uniform solar panel clamped to the hub, standing out along ``side``.

    Attributes
    ----------
    side : str
        ``"+y"``, ``"-y"`` (long axis the pitch axis, the paper's layout), ``"+x"`` or ``"-x"``
        (long axis the roll axis).
    length, width : float
        Panel length (from the root) and width, m.
    mass : float
        Panel mass, kg.
    bending_stiffness : float
        Out-of-plane bending stiffness EI, N m^2.
    torsional_stiffness : float
        Torsional stiffness GJ about the long axis, N m^2.
    damping_ratio : float
        Structural damping ratio of every clamped panel mode.
    bending_modes, torsion_modes : int
        Assumed modes per panel, 1 to 4.
    root_offset : float
        Distance from the hub's centre of mass to the panel root, m.
    """

    side: str
    length: float
    width: float
    mass: float
    bending_stiffness: float
    torsional_stiffness: float
    damping_ratio: float
    bending_modes: int
    torsion_modes: int
    root_offset: float


WheelParams = WheelArray
"""The ``[wheels]`` section: a :class:`flexsat.spacecraft.wheels.WheelArray` (the old name)."""


@dataclass(frozen=True)
class Calibration:
    """Effective orbital terms that replace the physical ones (``[calibration]``).

    Each attribute left ``None`` keeps the physical term.

    Attributes
    ----------
    stiffness : tuple of 3 float or None
        Effective roll, pitch, yaw stiffness (the attitude block of K becomes
        ``diag(stiffness)``), N m/rad.
    gyroscopic : float or None
        Effective roll-yaw gyroscopic coupling g: ``G[roll, yaw] = -g``, ``G[yaw, roll] = g``,
        N m s/rad (physically ``n (Jx - Jy + Jz)``).
    damping : tuple of 3 float or None
        Viscous roll, pitch, yaw damping (the attitude block of D becomes ``diag(damping)``),
        N m s/rad.
    note : str or None
        Where the calibration comes from, repeated in every output.
    """

    stiffness: tuple[float, float, float] | None = None
    gyroscopic: float | None = None
    damping: tuple[float, float, float] | None = None
    note: str | None = None


@dataclass(frozen=True, eq=False)
class StructureParams:
    """A model given directly as matrices (``[structure]``), e.g. from finite elements.

    ``M q'' + (D + G) q' + K q = [T; 0]`` with ``q = coordinates``; the first three coordinates
    are roll, pitch and yaw (rad), the rest flexible.

    Attributes
    ----------
    coordinates : tuple of str
        Coordinate names, nq of them.
    kinds : tuple of str
        ``"roll", "pitch", "yaw"`` then ``"bending"`` or ``"torsion"`` per flexible coordinate.
    mass, damping, gyroscopic, stiffness : ndarray, shape (nq, nq)
        Read-only matrices (D and G zero when not given).
    """

    coordinates: tuple[str, ...]
    kinds: tuple[str, ...]
    mass: np.ndarray
    damping: np.ndarray
    gyroscopic: np.ndarray
    stiffness: np.ndarray


@dataclass(frozen=True)
class SpacecraftParams:
    """Everything that defines a spacecraft model.

    Attributes
    ----------
    name : str
        Name shown in outputs.
    orbit : OrbitParams
        The circular orbit.
    hub : HubParams or None
        The hub (None for a ``[structure]`` model).
    panels : tuple of PanelParams
        Zero or more panels (empty for a rigid spacecraft or a ``[structure]`` model).
    appendages : tuple of Appendage
        Appendages given by their clamped modes or as beams along any axis
        (``[[appendages]]``, :mod:`flexsat.spacecraft.appendages`), after the panels.
    wheels : WheelArray or None
        The reaction wheels (``flexsat.spacecraft.wheels``), if given.
    calibration : Calibration or None
        Effective orbital terms, if given.
    structure : StructureParams or None
        Matrices given directly, instead of hub and panels.
    """

    name: str
    orbit: OrbitParams
    hub: HubParams | None = None
    panels: tuple[PanelParams, ...] = ()
    wheels: WheelArray | None = None
    calibration: Calibration | None = None
    structure: StructureParams | None = None
    appendages: tuple[Appendage, ...] = ()


@dataclass(frozen=True)
class Config:
    """A read config file.

    Attributes
    ----------
    source : Path
        The file.
    params : SpacecraftParams
        The validated spacecraft sections.
    sections : Mapping
        The other known sections (``design``, ``simulation``, ``robustness``, ``campaign``)
        present in the file, raw, for their owners to validate.
    """

    source: Path
    params: SpacecraftParams
    sections: Mapping[str, Any]


def circular_orbit_rate(altitude: float) -> float:
    """Orbit rate of a circular Earth orbit, rad/s.

    Parameters
    ----------
    altitude : float
        Altitude above the equatorial radius, m.
    """
    return math.sqrt(EARTH_MU / (EARTH_RADIUS + altitude) ** 3)


def read_config(path: str | Path) -> Config:
    """Read and validate a config file.

    Parameters
    ----------
    path : str or Path
        A TOML config.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        Naming the key, the value and what is wrong (or the file, when it cannot be read).
    """
    path = Path(path)
    document = read_toml(path)
    return parse_config(document, source=str(path), default_name=path.stem)


_SPACECRAFT_KEYS = (
    "name",
    "hub",
    "orbit",
    "panels",
    "appendages",
    "wheels",
    "calibration",
    "structure",
)

STUDY_KEYS = ("reproduces",)
"""Top-level keys that are not the spacecraft's and not sections: read by :func:`flexsat.study.load`
(``reproduces``: the published study the config reproduces)."""


def parse_config(
    document: Mapping[str, Any], *, source: str | None = None, default_name: str = "spacecraft"
) -> Config:
    """Validate a parsed config document.

    Parameters
    ----------
    document : mapping
        The parsed TOML.
    source : str, optional
        The file, for messages.
    default_name : str
        Name when the document has no ``name``.

    Returns
    -------
    Config
    """
    reject_unknown(document, (*_SPACECRAFT_KEYS, *STUDY_KEYS, *OTHER_SECTIONS), "", source)
    name = take_str(document, "name", default=default_name, source=source)
    orbit = _orbit(take_table(document, "orbit", source=source), source)
    wheels = None
    if "wheels" in document:
        wheels = _wheels(take_table(document, "wheels", source=source), source)
    calibration = None
    if "calibration" in document:
        calibration = _calibration(take_table(document, "calibration", source=source), source)
    if "structure" in document:
        for key in ("hub", "panels", "appendages"):
            if key in document:
                raise ConfigError(
                    key,
                    None,
                    "give either [structure] or [hub] with [[panels]] / [[appendages]], not both",
                    source,
                )
        structure = _structure(take_table(document, "structure", source=source), source)
        params = SpacecraftParams(
            name=name, orbit=orbit, wheels=wheels, calibration=calibration, structure=structure
        )
    else:
        hub = _hub(take_table(document, "hub", source=source), source)
        panels = _panels(document.get("panels", []), hub, source)
        appendages = ()
        if "appendages" in document:
            appendages = appendages_from_config(document["appendages"], source)
        params = SpacecraftParams(
            name=name,
            orbit=orbit,
            hub=hub,
            panels=panels,
            wheels=wheels,
            calibration=calibration,
            appendages=appendages,
        )
    # Other owners validate their sections' contents; here only that each is a table.
    sections = {
        key: take_table(document, key, source=source) for key in OTHER_SECTIONS if key in document
    }
    return Config(source=Path(source) if source else Path(), params=params, sections=sections)


def check_inertia(inertia: Sequence[float], key: str, source: str | None = None) -> None:
    """Check that principal inertias are positive and satisfy ``|Ia - Ib| <= Ic``.

    Parameters
    ----------
    inertia : sequence of 3 float
        Principal moments ``(Ix, Iy, Iz)``, kg m^2.
    key : str
        Dotted config key, for the message.
    source : str, optional
        The config file, for the message.

    Raises
    ------
    ConfigError
        Naming ``key`` and the inertias.
    """
    names = "xyz"
    for i, value in enumerate(inertia):
        if value <= 0:
            raise ConfigError(f"{key}[{i}]", value, "must be positive", source)
    for c in range(3):
        a, b = (i for i in range(3) if i != c)
        # A relative slack keeps thin-plate and rod limits (equality) acceptable.
        if abs(inertia[a] - inertia[b]) > inertia[c] * (1 + 1e-12):
            raise ConfigError(
                key,
                tuple(inertia),
                f"principal inertias must satisfy the triangle inequality |Ia - Ib| <= Ic; "
                f"here |I{names[a]} - I{names[b]}| = {abs(inertia[a] - inertia[b]):g} > "
                f"I{names[c]} = {inertia[c]:g}",
                source,
            )


def _hub(table: Mapping[str, Any], source: str | None) -> HubParams:
    reject_unknown(table, ("inertia", "size"), "hub", source)
    low, high = INERTIA_RANGE
    inertia = take_floats(table, "inertia", "hub", length=3, source=source)
    check_inertia(inertia, "hub.inertia", source)
    take_floats(table, "inertia", "hub", length=3, minimum=low, maximum=high, source=source)
    low, high = LENGTH_RANGE
    size = take_floats(
        table,
        "size",
        "hub",
        length=3,
        default=None,
        positive=True,
        minimum=low,
        maximum=high,
        source=source,
    )
    return HubParams(inertia=inertia, size=size)


def _orbit(table: Mapping[str, Any], source: str | None) -> OrbitParams:
    reject_unknown(table, ("altitude", "rate"), "orbit", source)
    given = [key for key in ("altitude", "rate") if key in table]
    if len(given) != 1:
        shown = {key: table[key] for key in given} or None
        raise ConfigError(
            "orbit", shown, "give exactly one of orbit.altitude (m) and orbit.rate (rad/s)", source
        )
    if given == ["altitude"]:
        altitude = take_float(
            table, "altitude", "orbit", positive=True, maximum=MAX_ALTITUDE, source=source
        )
        return OrbitParams(rate=circular_orbit_rate(altitude), altitude=altitude)
    rate = take_float(table, "rate", "orbit", positive=True, maximum=MAX_ORBIT_RATE, source=source)
    return OrbitParams(rate=rate)


_PANEL_KEYS = ("side", *BEAM_KEYS, "root_offset")


def _panels(value: Any, hub: HubParams, source: str | None) -> tuple[PanelParams, ...]:
    if isinstance(value, Mapping) or not isinstance(value, list):
        raise ConfigError("panels", value, "must be an array of tables ([[panels]])", source)
    panels: list[PanelParams] = []
    for i, table in enumerate(value):
        panel = _panel(table, f"panels[{i}]", hub, source)
        if any(p.side == panel.side for p in panels):
            raise ConfigError(
                f"panels[{i}].side", panel.side, "another panel is already on this side", source
            )
        panels.append(panel)
    return tuple(panels)


def _panel(table: Any, path: str, hub: HubParams, source: str | None) -> PanelParams:
    if not isinstance(table, Mapping):
        raise ConfigError(path, table, "must be a table", source)
    reject_unknown(table, _PANEL_KEYS, path, source)
    side = take_choice(table, "side", PANEL_SIDES, path, source=source)
    if "root_offset" in table:
        root_offset = take_float(
            table, "root_offset", path, nonnegative=True, maximum=LENGTH_RANGE[1], source=source
        )
    elif hub.size is None:
        raise ConfigError(
            "hub.size",
            None,
            f"needed for the default {path}.root_offset (half the hub size along the panel)",
            source,
        )
    else:
        root_offset = hub.size["xy".index(side[1])] / 2
    positive = take_beam_properties(table, path, source)
    modes = {
        key: take_int(table, key, path, default=1, minimum=1, maximum=MAX_MODES, source=source)
        for key in ("bending_modes", "torsion_modes")
    }
    return PanelParams(
        side=side,
        damping_ratio=take_float(
            table,
            "damping_ratio",
            path,
            default=0.0,
            nonnegative=True,
            maximum=MAX_DAMPING_RATIO,
            source=source,
        ),
        root_offset=root_offset,
        **positive,
        **modes,
    )


def _wheels(table: Mapping[str, Any], source: str | None) -> WheelArray:
    return wheels_from_config(table, source)


def _calibration(table: Mapping[str, Any], source: str | None) -> Calibration:
    keys = ("stiffness", "gyroscopic", "damping", "note")
    reject_unknown(table, keys, "calibration", source)
    if not any(key in table for key in keys[:3]):
        raise ConfigError(
            "calibration",
            dict(table),
            "give at least one of stiffness, gyroscopic, damping",
            source,
        )
    bound = {"minimum": -MAX_CALIBRATION, "maximum": MAX_CALIBRATION, "source": source}
    return Calibration(
        stiffness=take_floats(table, "stiffness", "calibration", length=3, default=None, **bound),
        gyroscopic=take_float(table, "gyroscopic", "calibration", default=None, **bound),
        damping=take_floats(
            table, "damping", "calibration", length=3, default=None, nonnegative=True, **bound
        ),
        note=take_str(table, "note", "calibration", default=None, source=source),
    )


def _matrix(table: Mapping[str, Any], key: str, n: int, source: str | None) -> np.ndarray | None:
    if key not in table:
        return None
    where = f"structure.{key}"
    rows = table[key]
    if not isinstance(rows, list) or len(rows) != n:
        raise ConfigError(where, rows, f"must be an array of {n} rows ({n} coordinates)", source)
    values = []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != n:
            raise ConfigError(f"{where}[{i}]", row, f"must be a row of {n} numbers", source)
        values.append(
            take_floats(
                {f"{key}[{i}]": row},
                f"{key}[{i}]",
                "structure",
                minimum=-MAX_MATRIX_ENTRY,
                maximum=MAX_MATRIX_ENTRY,
                source=source,
            )
        )
    matrix = np.array(values)
    matrix.flags.writeable = False
    return matrix


def _check_symmetric(matrix: np.ndarray, key: str, source: str | None) -> None:
    scale = max(float(np.max(np.abs(matrix))), np.finfo(float).tiny)
    asymmetry = float(np.max(np.abs(matrix - matrix.T)))
    if asymmetry > 1e-9 * scale:
        i, j = np.unravel_index(np.argmax(np.abs(matrix - matrix.T)), matrix.shape)
        raise ConfigError(
            key,
            matrix.tolist(),
            f"must be symmetric; entry [{i}][{j}] = {matrix[i, j]:g} but [{j}][{i}] = "
            f"{matrix[j, i]:g}",
            source,
        )


def _structure(table: Mapping[str, Any], source: str | None) -> StructureParams:
    reject_unknown(table, ("coordinates", "kinds", "M", "D", "G", "K"), "structure", source)
    coordinates = table.get("coordinates")
    if (
        not isinstance(coordinates, list)
        or len(coordinates) < 3
        or not all(isinstance(c, str) and c for c in coordinates)
    ):
        raise ConfigError(
            "structure.coordinates",
            coordinates,
            "must be an array of at least 3 names (roll, pitch, yaw first)",
            source,
        )
    for i, name in enumerate(coordinates):
        if "." in name:
            raise ConfigError(
                f"structure.coordinates[{i}]",
                name,
                "must not contain '.' (coordinate names name the model's signals)",
                source,
            )
    if len(set(coordinates)) != len(coordinates):
        raise ConfigError("structure.coordinates", coordinates, "names must be unique", source)
    n = len(coordinates)
    kinds_given = table.get("kinds", ["bending"] * (n - 3))
    if not isinstance(kinds_given, list) or len(kinds_given) != n - 3:
        raise ConfigError(
            "structure.kinds",
            kinds_given,
            f"must give the kind of each of the {n - 3} flexible coordinates",
            source,
        )
    for i, kind in enumerate(kinds_given):
        if kind not in FLEXIBLE_KINDS:
            raise ConfigError(
                f"structure.kinds[{i}]", kind, "must be 'bending' or 'torsion'", source
            )
    for key in ("M", "K"):
        if key not in table:
            raise ConfigError(f"structure.{key}", None, "missing required key", source)
    mass = _matrix(table, "M", n, source)
    stiffness = _matrix(table, "K", n, source)
    zero = np.zeros((n, n))
    zero.flags.writeable = False
    damping = _matrix(table, "D", n, source)
    gyroscopic = _matrix(table, "G", n, source)
    _check_symmetric(mass, "structure.M", source)
    _check_symmetric(stiffness, "structure.K", source)
    if damping is not None:
        _check_symmetric(damping, "structure.D", source)
    if np.min(np.linalg.eigvalsh(mass)) <= 0:
        raise ConfigError("structure.M", mass.tolist(), "must be positive definite", source)
    return StructureParams(
        coordinates=tuple(coordinates),
        kinds=(*AXES, *kinds_given),
        mass=mass,
        damping=zero if damping is None else damping,
        gyroscopic=zero if gyroscopic is None else gyroscopic,
        stiffness=stiffness,
    )
