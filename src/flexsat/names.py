"""Names shared by every stage of the pipeline: the attitude axes, the coordinate kinds, the inputs.

One definition each, imported wherever an axis, a kind of coordinate or a wheel torque is named
(configs, tables, figures, JSON keys).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "AXES",
    "COORDINATE_KINDS",
    "FLEXIBLE_KINDS",
    "INPUT_NAMES",
    "PARTICIPATION_ROWS",
    "signal_names",
]

AXES: tuple[str, str, str] = ("roll", "pitch", "yaw")
"""The attitude axes (about body x, y, z), in the order of the attitude coordinates and of the
wheel torques; also the kinds of the three attitude coordinates phi, theta, psi."""

FLEXIBLE_KINDS: tuple[str, str] = ("bending", "torsion")
"""Kinds of the panel coordinates (``bending`` is the paper's "flexion")."""

COORDINATE_KINDS: tuple[str, ...] = (*AXES, *FLEXIBLE_KINDS)
"""Every kind of generalised coordinate: the attitude axes, then the panel kinds."""

INPUT_NAMES: tuple[str, str, str] = ("Tx", "Ty", "Tz")
"""The control inputs: wheel torques about body x, y, z, N m."""

PARTICIPATION_ROWS: tuple[str, ...] = ("Tx", "Ty", "Tz", "Rx", "Ry", "Rz")
"""Rows of an appendage's participation factors and effective masses: translation along, then
rotation about, the appendage's x, y, z axes."""


def signal_names(names: Sequence[str]) -> list[str]:
    """Coordinate or state names as python-control signal labels.

    python-control refuses a ``'.'`` in a signal name; the appendages' coordinates carry one
    (``antenna.mode1``), shown there as ``':'`` (``antenna:mode1``). Other names are unchanged.

    Parameters
    ----------
    names : sequence of str
        E.g. ``Spacecraft.state_names``.

    Returns
    -------
    list of str
    """
    return [name.replace(".", ":") for name in names]
