"""The ``[design]`` section: desired eigenvalues (or step requirements) and decoupling rules.

Each axis gets a conjugate pair of closed-loop eigenvalues, given directly
(``design.eigenvalues.<axis> = [re, im]``) or from a settling time and an overshoot
(``design.requirements.<axis>``, :class:`Requirement`), and a decoupling rule: the coordinate
kinds its mode must not move (default: the paper's Table 3).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flexsat.config import (
    reject_unknown,
    take_bool,
    take_choice,
    take_float,
    take_floats,
    take_table,
)
from flexsat.ea import METHODS
from flexsat.errors import ConfigError
from flexsat.names import AXES, COORDINATE_KINDS

__all__ = [
    "FEEDBACK",
    "SETTLING_FACTOR",
    "TABLE_3",
    "DesignOptions",
    "Requirement",
    "options_from_config",
    "read_options",
]
TABLE_3: Mapping[str, tuple[str, ...]] = {
    "roll": ("yaw", "bending", "torsion"),
    "pitch": ("torsion",),
    "yaw": ("roll", "bending", "torsion"),
}
"""The paper's decoupling criteria (Table 3): each axis's mode from these coordinate kinds."""

FEEDBACK: tuple[str, str] = ("state", "output")
"""``[design] feedback``: state feedback u = K x, or static output feedback u = K_y y on the
measured outputs of ``[sensors]`` (star tracker angles, gyro rates)."""

SETTLING_FACTOR = 4.0
"""Settling time (2 % criterion) of a second-order mode: t_s = 4 / (zeta omega_n)."""


@dataclass(frozen=True)
class Requirement:
    """Step-response requirement of one axis, met by a second-order mode.

    Attributes
    ----------
    settling_time : float
        Time to stay within 2 % of the final value, s.
    overshoot : float
        Peak overshoot as a fraction of the step, 0 < overshoot < 1.
    """

    settling_time: float
    overshoot: float

    @property
    def damping(self) -> float:
        """Damping ratio zeta = -ln(M) / sqrt(pi^2 + ln(M)^2) for overshoot M."""
        log = math.log(self.overshoot)
        return -log / math.sqrt(math.pi**2 + log**2)

    @property
    def natural_frequency(self) -> float:
        """omega_n = 4 / (zeta t_s), rad/s."""
        return SETTLING_FACTOR / (self.damping * self.settling_time)

    def eigenvalue(self) -> complex:
        """The eigenvalue with positive imaginary part, rad/s."""
        zeta, omega = self.damping, self.natural_frequency
        return complex(-zeta * omega, omega * math.sqrt(1.0 - zeta**2))


@dataclass(frozen=True)
class DesignOptions:
    """What the design asks for.

    Attributes
    ----------
    eigenvalues : Mapping of str to complex
        Desired closed-loop eigenvalue (Im > 0; its conjugate is implied) of each axis, rad/s.
    method : str
        :func:`flexsat.ea.assign` method.
    keep_bending : bool
        Keep the panel modes at their open-loop eigenvalues and eigenvectors; when False, move
        the controllable ones to ``bending_damping`` at their natural frequency (uncontrollable
        ones, e.g. antisymmetric modes of symmetric panels, are kept: no torque reaches them).
    bending_damping : float
        Damping ratio of the panel modes when ``keep_bending`` is False.
    decoupling : Mapping of str to tuple of str
        For each axis, the coordinate kinds its mode is to be decoupled from, or appendage
        names (``[[appendages]]``: all of that appendage's coordinates).
    rtol : float
        Relative tolerance of the rank-revealing eigenvector fit.
    integral : bool
        Add integral action: three attitude-error integrators, their eigenvalues assigned with
        the others on the augmented plant (:func:`flexsat.design.tracking.augmented_plant`).
    integral_eigenvalues : Mapping of str to float
        With ``integral``: the real closed-loop eigenvalue given to each axis's integrator,
        rad/s (< 0); default the real part of the axis's eigenvalue.
    feedback : str
        ``"state"`` (u = K x, every state measured) or ``"output"``: static output feedback
        u = K_y y on y = C x, the star tracker angles (rad) and gyro rates (rad/s) of
        :func:`flexsat.design.observer.measurement_matrix`. With ``"output"`` only the three
        attitude pairs are assigned (6 eigenvalues, p = 6 outputs); the panel modes are neither
        assigned nor kept and go where K_y puts them (reported). It needs ``keep_bending``
        True and ``integral`` False.
    """

    eigenvalues: Mapping[str, complex]
    method: str = "robust"
    keep_bending: bool = True
    bending_damping: float = 0.05
    decoupling: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: dict(TABLE_3))
    rtol: float = 1e-6
    integral: bool = False
    integral_eigenvalues: Mapping[str, float] = field(default_factory=dict)
    feedback: str = "state"


def _eigenvalue_entry(
    table: Mapping[str, Any], axis: str, path: str, source: str | None
) -> complex:
    re, im = take_floats(table, axis, path, length=2, source=source)
    where = f"{path}.{axis}"
    if re >= 0:
        raise ConfigError(where, [re, im], "real part must be negative (a stable mode)", source)
    if im <= 0:
        raise ConfigError(
            where,
            [re, im],
            "imaginary part must be positive: each axis is a conjugate pair (the conjugate is "
            "implied)",
            source,
        )
    return complex(re, im)


def _requirement_entry(
    table: Mapping[str, Any], axis: str, path: str, source: str | None
) -> Requirement:
    entry = take_table(table, axis, path, source=source)
    where = f"{path}.{axis}"
    reject_unknown(entry, ("settling_time", "overshoot"), where, source)
    settling = take_float(entry, "settling_time", where, positive=True, source=source)
    overshoot = take_float(entry, "overshoot", where, positive=True, maximum=0.99, source=source)
    return Requirement(settling, overshoot)


def _decoupling(
    section: Mapping[str, Any], source: str | None, appendages: Sequence[str]
) -> dict[str, tuple[str, ...]]:
    rules = dict(TABLE_3)
    table = take_table(section, "decoupling", "design", default={}, source=source)
    reject_unknown(table, AXES, "design.decoupling", source)
    for axis, kinds in table.items():
        where = f"design.decoupling.{axis}"
        if not isinstance(kinds, list) or not all(isinstance(k, str) for k in kinds):
            raise ConfigError(where, kinds, "must be an array of coordinate kinds", source)
        for kind in kinds:
            if kind == axis or not (kind in COORDINATE_KINDS or kind in appendages):
                allowed = ", ".join([*(k for k in COORDINATE_KINDS if k != axis), *appendages])
                raise ConfigError(
                    where,
                    kind,
                    f"unknown coordinate kind or appendage (one of {allowed})",
                    source,
                )
        rules[axis] = tuple(kinds)
    return rules


def _real(table: Mapping[str, Any], axis: str, source: str | None) -> float:
    value = take_float(table, axis, "design.integral_eigenvalues", source=source)
    if value >= 0:
        raise ConfigError(
            f"design.integral_eigenvalues.{axis}",
            value,
            "must be negative (a stable real eigenvalue, rad/s)",
            source,
        )
    return value


def options_from_config(
    section: Mapping[str, Any], source: str | None = None, appendages: Sequence[str] = ()
) -> DesignOptions:
    """Validate a ``[design]`` section and return its options.

    Parameters
    ----------
    section : Mapping
        The ``[design]`` table (``Config.sections["design"]``).
    source : str, optional
        The config file, for messages.
    appendages : sequence of str, optional
        The spacecraft's appendage names, which ``[design.decoupling]`` may name.

    Returns
    -------
    DesignOptions

    Raises
    ------
    ConfigError
        Naming the key, the value and what is wrong.
    """
    reject_unknown(
        section,
        ("eigenvalues", "requirements", "method", "keep_bending", "bending_damping",
         "fit_tolerance", "decoupling", "integral", "integral_eigenvalues", "feedback"),
        "design",
        source,
    )  # fmt: skip
    given = take_table(section, "eigenvalues", "design", default={}, source=source)
    required = take_table(section, "requirements", "design", default={}, source=source)
    reject_unknown(given, AXES, "design.eigenvalues", source)
    reject_unknown(required, AXES, "design.requirements", source)
    eigenvalues: dict[str, complex] = {}
    for axis in AXES:
        if axis in given and axis in required:
            raise ConfigError(
                f"design.requirements.{axis}",
                dict(required[axis]),
                f"give either design.eigenvalues.{axis} or design.requirements.{axis}, not both",
                source,
            )
        if axis in given:
            eigenvalues[axis] = _eigenvalue_entry(given, axis, "design.eigenvalues", source)
        elif axis in required:
            req = _requirement_entry(required, axis, "design.requirements", source)
            eigenvalues[axis] = req.eigenvalue()
        else:
            raise ConfigError(
                f"design.eigenvalues.{axis}",
                None,
                f"missing: give design.eigenvalues.{axis} = [re, im] or "
                f"design.requirements.{axis} = {{settling_time, overshoot}}",
                source,
            )
    integral = take_bool(section, "integral", "design", default=False, source=source)
    poles = take_table(section, "integral_eigenvalues", "design", default={}, source=source)
    reject_unknown(poles, AXES, "design.integral_eigenvalues", source)
    if poles and not integral:
        raise ConfigError(
            "design.integral_eigenvalues", dict(poles), "needs design.integral = true", source
        )
    integral_eigenvalues: dict[str, float] = {}
    if integral:
        for axis in AXES:
            given_pole = axis in poles
            integral_eigenvalues[axis] = (
                _real(poles, axis, source) if given_pole else eigenvalues[axis].real
            )
    feedback = take_choice(section, "feedback", FEEDBACK, "design", default="state", source=source)
    keep_bending = take_bool(section, "keep_bending", "design", default=True, source=source)
    if feedback == "output" and integral:
        raise ConfigError(
            "design.feedback",
            feedback,
            "static output feedback does not take design.integral = true (use feedback = "
            '"state" for integral action)',
            source,
        )
    if feedback == "output" and not keep_bending:
        raise ConfigError(
            "design.keep_bending",
            keep_bending,
            'with design.feedback = "output" the 6 measured outputs assign the three attitude '
            "pairs only: the panel modes cannot be moved (leave keep_bending = true)",
            source,
        )
    return DesignOptions(
        feedback=feedback,
        integral=integral,
        integral_eigenvalues=integral_eigenvalues,
        eigenvalues=eigenvalues,
        method=take_choice(section, "method", METHODS, "design", default="robust", source=source),
        keep_bending=keep_bending,
        bending_damping=take_float(
            section, "bending_damping", "design", default=0.05, positive=True, maximum=0.99,
            source=source,
        ),
        decoupling=_decoupling(section, source, appendages),
        rtol=take_float(
            section, "fit_tolerance", "design", default=1e-6, positive=True, maximum=0.1,
            source=source,
        ),
    )  # fmt: skip


def read_options(path: str | Path) -> DesignOptions:
    """The design options of a config file (its ``[design]`` section, which must be there).

    Parameters
    ----------
    path : str or Path
        A TOML config.

    Returns
    -------
    DesignOptions

    Raises
    ------
    ConfigError
        When the section is missing or invalid.
    """
    from flexsat.study import load

    return load(path).require("design").design
