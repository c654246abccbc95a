"""The ``[requirements]`` section: what the designed controller must achieve (issue 15).

Per axis (``[requirements.roll]``, ``.pitch``, ``.yaw``, or inline tables) the step
requirements of the configured manoeuvre; beside them the panels', the wheels', robustness,
margins and campaign requirements. Every key is optional; a value is a bound (``max_*`` an upper
one, ``min_*`` a lower one), in SI units, fractions as in ``[design] requirements``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from flexsat.config import reject_unknown, take_choice, take_float, take_table
from flexsat.errors import ConfigError
from flexsat.names import AXES

__all__ = [
    "AXIS_KEYS",
    "DISK_MARGIN_LOCATIONS",
    "KEYS",
    "AxisRequirements",
    "Requirements",
    "requirements_from_config",
]

AXIS_KEYS = ("settling_time", "overshoot", "steady_state_error", "coupling")
"""The keys of each axis's table."""

# key -> (inclusive upper bound or None, zero allowed); every value is finite and >= 0
_BOUNDS: Mapping[str, tuple[float | None, bool]] = {
    "max_tip_deflection": (None, True),
    "max_tip_twist": (None, True),
    "min_damping": (1.0, True),
    "wheel_margin": (1.0, False),
    "max_mu_rs": (None, True),
    "min_stability_margin": (None, True),
    "max_mu_rp": (None, True),
    "min_disk_margin": (None, True),
    "min_gain_margin_db": (None, True),
    "min_phase_margin_deg": (180.0, True),
    "max_failure_probability": (1.0, True),
}

DISK_MARGIN_LOCATIONS = ("any", "input", "output")
"""``disk_margin_location``: where ``min_disk_margin`` is checked. ``"input"``: the loop broken at
the plant input (the wheel torques), the margin an engineer signs off for a full-state feedback;
``"output"``: broken at every measured state at once (for u = K x, all 2 nq states together: a
very conservative multiloop margin); ``"any"`` (default): the smaller of the two."""

KEYS = (*AXES, *_BOUNDS, "disk_margin_location")
"""The keys of ``[requirements]``."""


@dataclass(frozen=True)
class AxisRequirements:
    """Step requirements of one axis, checked when the configured manoeuvre steps it.

    Attributes
    ----------
    settling_time : float or None
        Largest 2 % settling time, s.
    overshoot : float or None
        Largest overshoot, fraction of the step (0.05 for 5 %).
    steady_state_error : float or None
        Largest |angle - reference| at the end of the manoeuvre, rad.
    coupling : float or None
        Largest peak |angle| of each other axis per rad commanded (rad/rad).
    """

    settling_time: float | None = None
    overshoot: float | None = None
    steady_state_error: float | None = None
    coupling: float | None = None


@dataclass(frozen=True)
class Requirements:
    """The validated ``[requirements]`` section (None: not required).

    Attributes
    ----------
    axes : mapping of str to AxisRequirements
        By axis name, only the axes given.
    max_tip_deflection : float or None
        Peak panel tip bending deflection in the manoeuvre, m.
    max_tip_twist : float or None
        Peak panel tip torsion angle in the manoeuvre, rad.
    min_damping : float, "keep" or None
        Smallest closed-loop damping ratio of the panel modes, or ``"keep"``: none below its
        open-loop damping ratio.
    wheel_margin : float or None
        Fraction of each wheel's torque and momentum limit the manoeuvre may use.
    max_mu_rs : float or None
        Largest certified upper bound on the robust-stability mu peak (1 / the margin's lower
        bound).
    min_stability_margin : float or None
        Smallest certified lower bound on the robust stability margin.
    max_mu_rp : float or None
        Largest robust-performance mu peak (upper bound, on the frequency grid).
    min_disk_margin : float or None
        Smallest multiloop disk margin alpha at ``disk_margin_location``.
    disk_margin_location : str
        Where ``min_disk_margin`` is checked, one of :data:`DISK_MARGIN_LOCATIONS`.
    min_gain_margin_db, min_phase_margin_deg : float or None
        Smallest loop-at-a-time gain margin (dB) and phase margin (deg) at the wheel torques.
    max_failure_probability : float or None
        Largest upper end of the campaign's 95 % Clopper-Pearson interval on the probability
        that a sample misses its ``[campaign.requirements]``.
    """

    axes: Mapping[str, AxisRequirements] = field(default_factory=dict)
    max_tip_deflection: float | None = None
    max_tip_twist: float | None = None
    min_damping: float | Literal["keep"] | None = None
    wheel_margin: float | None = None
    max_mu_rs: float | None = None
    min_stability_margin: float | None = None
    max_mu_rp: float | None = None
    min_disk_margin: float | None = None
    disk_margin_location: str = "any"
    min_gain_margin_db: float | None = None
    min_phase_margin_deg: float | None = None
    max_failure_probability: float | None = None


def _axis(table: Mapping[str, Any], path: str, source: str | None) -> AxisRequirements:
    reject_unknown(table, AXIS_KEYS, path, source)
    return AxisRequirements(
        settling_time=take_float(
            table, "settling_time", path, default=None, positive=True, source=source
        ),
        **{
            key: take_float(table, key, path, default=None, nonnegative=True, source=source)
            for key in AXIS_KEYS[1:]
        },
    )


def requirements_from_config(section: Mapping[str, Any], source: str | None = None) -> Requirements:
    """Validate a ``[requirements]`` section.

    Parameters
    ----------
    section : mapping
        The section as read from TOML.
    source : str, optional
        The config file, for messages.

    Returns
    -------
    Requirements

    Raises
    ------
    ConfigError
        For an unknown key, a value of the wrong type, a negative value, a bound out of range
        (fractions and damping ratios at most 1) or both ``max_mu_rs`` and
        ``min_stability_margin``; the message names the dotted key and the value.

    Examples
    --------
    >>> r = requirements_from_config({"roll": {"settling_time": 12.0}, "min_damping": "keep"})
    >>> r.axes["roll"].settling_time, r.min_damping
    (12.0, 'keep')
    """
    path = "requirements"
    reject_unknown(section, KEYS, path, source)
    axes = {
        axis: _axis(take_table(section, axis, path, source=source), f"{path}.{axis}", source)
        for axis in AXES
        if axis in section
    }
    values: dict[str, Any] = {}
    for key, (high, zero) in _BOUNDS.items():
        if key == "min_damping" and section.get(key) == "keep":
            values[key] = "keep"
            continue
        try:
            values[key] = take_float(
                section,
                key,
                path,
                default=None,
                nonnegative=zero,
                positive=not zero,
                maximum=high,
                source=source,
            )
        except ConfigError as exc:
            if key == "min_damping" and exc.reason == "must be a number":
                raise ConfigError(
                    exc.key, exc.value, 'must be a number in [0, 1] or "keep"', source
                ) from None
            raise
    if values["max_mu_rs"] is not None and values["min_stability_margin"] is not None:
        raise ConfigError(
            f"{path}.min_stability_margin",
            section["min_stability_margin"],
            "give max_mu_rs or min_stability_margin, not both (one is 1 / the other)",
            source,
        )
    location = take_choice(
        section, "disk_margin_location", DISK_MARGIN_LOCATIONS, path, default="any", source=source
    )
    return Requirements(axes=axes, disk_margin_location=location, **values)
