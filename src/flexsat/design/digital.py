"""The controller in discrete time: ``[implementation]``, the sampled loop and its eigenvalues.

The flight computer samples the state every ``sample_time`` T, computes ``u_k = K (x_k -
x_ref)`` and the torque reaches the wheels ``delay`` later (``0 <= delay <= T``), held until
the next command arrives. The plant is discretised exactly (zero-order hold) with the delay as
a state, ``z_k = [x_k, u_{k-1}]``, a fractional delay by splitting the sample where the command
arrives (the modified z-transform, :func:`flexsat.sim.sampled.delayed_zoh`).

The gain is the continuous design's, emulated: the eigenstructure assignment, its decoupling
and its kept panel modes are specified on the continuous model, where they mean what the
``[design]`` section says, and a design at 10 Hz whose attitude modes are below 1 rad/s is
shifted little by the sampling (``omega T`` ~ 0.05) and the delay. What the sampling does to
the loop is measured, not assumed: :func:`digital_loop` returns every closed-loop eigenvalue
in z, whether the loop is stable (all ``|z| < 1``; marginal panel modes allowed as in
:mod:`flexsat.stability`), and each attitude mode's eigenvalue beside the ``e^{lambda T}``
its continuous design asked for, with the relative error (the discretisation's error).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.optimize

from flexsat.config import reject_unknown, take_float, take_int
from flexsat.errors import ConfigError
from flexsat.names import AXES
from flexsat.stability import not_unstable

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from flexsat.spacecraft import Spacecraft

__all__ = [
    "ARCSEC",
    "DigitalLoop",
    "DigitalMode",
    "ImplementationOptions",
    "digital_loop",
    "discrete_stable",
    "options_from_config",
]

ARCSEC = math.pi / (180.0 * 3600.0)
"""One arcsecond, rad."""


@dataclass(frozen=True)
class ImplementationOptions:
    """How the controller is flown (``[implementation]``).

    Attributes
    ----------
    sample_time : float
        T, s (> 0).
    delay : float
        From sampling to the torque reaching the wheels, s (``0 <= delay <= T``).
    torque_quantum : float or None
        Resolution of the commanded torque, N m (rounded to the nearest multiple); None: exact.
    attitude_noise : float
        1-sigma noise on each measured attitude angle, rad (config: arcsec).
    rate_noise : float
        1-sigma noise on each measured body rate, rad/s.
    seed : int
        Seed of the ``numpy.random.Generator`` drawing the noise.
    """

    sample_time: float
    delay: float = 0.0
    torque_quantum: float | None = None
    attitude_noise: float = 0.0
    rate_noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_time) and self.sample_time > 0):
            raise ConfigError(
                "implementation.sample_time", self.sample_time, "must be positive, s", None
            )
        if not (math.isfinite(self.delay) and 0 <= self.delay <= self.sample_time):
            raise ConfigError(
                "implementation.delay",
                self.delay,
                f"must lie in [0, sample_time = {self.sample_time:g}] s",
                None,
            )

    @property
    def noisy(self) -> bool:
        """True when the measurements carry noise."""
        return self.attitude_noise > 0 or self.rate_noise > 0


MAX_SAMPLE_TIME = 1e4
"""Longest sample time, s."""


def options_from_config(
    section: Mapping[str, Any], source: str | None = None
) -> ImplementationOptions:
    """Validate an ``[implementation]`` table.

    Parameters
    ----------
    section : mapping
        The table: ``sample_time`` (s, required), ``delay`` (s, default 0),
        ``torque_quantum`` (N m), ``attitude_noise`` (arcsec, 1 sigma), ``rate_noise``
        (rad/s, 1 sigma), ``seed`` (whole number >= 0).
    source : str, optional
        The config file, for messages.

    Returns
    -------
    ImplementationOptions

    Raises
    ------
    flexsat.ConfigError
        Unknown key, wrong type, non-positive sample time, delay outside [0, sample_time].

    Examples
    --------
    >>> options_from_config({"sample_time": 0.1, "delay": 0.02}).delay
    0.02
    """
    path = "implementation"
    keys = ("sample_time", "delay", "torque_quantum", "attitude_noise", "rate_noise", "seed")
    reject_unknown(section, keys, path, source)
    sample_time = take_float(
        section, "sample_time", path, positive=True, maximum=MAX_SAMPLE_TIME, source=source
    )
    delay = take_float(section, "delay", path, default=0.0, nonnegative=True, source=source)
    if delay > sample_time:
        raise ConfigError(
            f"{path}.delay", delay, f"must be at most sample_time = {sample_time:g} s", source
        )
    quantum = take_float(
        section, "torque_quantum", path, default=None, positive=True, maximum=1e6, source=source
    )
    return ImplementationOptions(
        sample_time=sample_time,
        delay=delay,
        torque_quantum=quantum,
        attitude_noise=ARCSEC
        * take_float(
            section,
            "attitude_noise",
            path,
            default=0.0,
            nonnegative=True,
            maximum=36_000.0,
            source=source,
        ),
        rate_noise=take_float(
            section,
            "rate_noise",
            path,
            default=0.0,
            nonnegative=True,
            maximum=1.0,
            source=source,
        ),
        seed=take_int(section, "seed", path, default=0, minimum=0, source=source),
    )


def discrete_stable(eigenvalues: np.ndarray, sample_time: float) -> bool:
    """True when no eigenvalue lies outside the unit circle beyond rounding.

    ``z`` maps to ``s = ln(z) / T`` and the one test of :mod:`flexsat.stability` applies there
    (an undamped panel mode no torque reaches, ``|z| = 1`` to rounding, is marginal, not
    unstable); ``z = 0`` (a delay state) is stable.

    Parameters
    ----------
    eigenvalues : array_like of complex
        Closed-loop eigenvalues in z.
    sample_time : float
        T, s.

    Returns
    -------
    bool

    Examples
    --------
    >>> discrete_stable([0.5, 0.0, np.exp(1j * 0.3)], 0.1), discrete_stable([1.01], 0.1)
    (True, False)
    """
    z = np.asarray(eigenvalues, dtype=complex).ravel()
    z = z[z != 0]
    return bool(not_unstable(np.log(z) / sample_time, axis=None)) if z.size else True


@dataclass(frozen=True)
class DigitalMode:
    """An attitude mode of the sampled loop beside what the continuous design asked for.

    Attributes
    ----------
    axis : str
        ``"roll"``, ``"pitch"`` or ``"yaw"``.
    requested : complex
        ``e^{lambda T}`` of the continuous design's eigenvalue (Im >= 0).
    obtained : complex
        The closest closed-loop eigenvalue in z (Im >= 0).
    relative_error : float
        ``|obtained - requested| / |requested|``: what sampling and delay did to it.
    continuous : complex
        ``ln(obtained) / T``, rad/s: the equivalent continuous eigenvalue.
    """

    axis: str
    requested: complex
    obtained: complex
    relative_error: float
    continuous: complex


@dataclass(frozen=True)
class DigitalLoop:
    """The closed loop of the sampled controller (:func:`digital_loop`).

    Attributes
    ----------
    sample_time, delay : float
        T and the delay, s.
    eigenvalues : ndarray of complex
        Every closed-loop eigenvalue in z (2 nq, plus 3 for the delayed command when
        ``delay > 0``, plus 3 for the integrators with integral action).
    stable : bool
        No ``|z| > 1`` (beyond rounding; :func:`discrete_stable`).
    spectral_radius : float
        ``max |z|``.
    modes : tuple of DigitalMode
        The attitude modes, requested ``e^{lambda T}`` beside obtained.
    matrix : ndarray
        The closed-loop matrix ``[[Phi + Gamma0 K, Gamma1], [K, 0]]`` of ``[x_k, u_{k-1}]``
        (with integral action, of ``[x_k, u_{k-1}, z_k]``: ``z_{k+1} = z_k + T q_a,k``,
        ``u_k = K x_k + K_i z_k``; :func:`flexsat.design.loop.loop_controller`).
    """

    sample_time: float
    delay: float
    eigenvalues: np.ndarray
    stable: bool
    spectral_radius: float
    modes: tuple[DigitalMode, ...]
    matrix: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        """The JSON document (``flexsat design --json`` key ``"digital"``)."""
        return {
            "sample_time": self.sample_time,
            "delay": self.delay,
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "eigenvalues": self.eigenvalues,
            "modes": [
                {
                    "axis": m.axis,
                    "requested_z": m.requested,
                    "obtained_z": m.obtained,
                    "relative_error": m.relative_error,
                    "continuous": m.continuous,
                }
                for m in self.modes
            ],
        }

    def table(self) -> str:
        """The attitude modes in z as a text table."""
        head = (
            f"digital loop: T = {self.sample_time:g} s, delay = {self.delay:g} s, "
            f"max |z| = {self.spectral_radius:.6f} ({'stable' if self.stable else 'UNSTABLE'})"
        )
        lines = [head, f"{'axis':<6} {'requested z':>24} {'obtained z':>24} {'rel. error':>10}"]
        for m in self.modes:
            lines.append(
                f"{m.axis:<6} {m.requested.real:>12.6f}{m.requested.imag:+.6f}j "
                f"{m.obtained.real:>12.6f}{m.obtained.imag:+.6f}j {m.relative_error:>10.2e}"
            )
        return "\n".join(lines)

    def plot(self, ax: Axes | None = None) -> Figure:
        """The closed-loop eigenvalues in the z-plane with the unit circle.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; a new figure when omitted.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from flexsat.plotting import axes_grid

        figure, axes = axes_grid(ax, (1, 1), (5.0, 5.0))
        ax = axes[0, 0]
        theta = np.linspace(0.0, 2.0 * np.pi, 361)
        ax.plot(np.cos(theta), np.sin(theta), color="0.6", lw=0.8)
        z = self.eigenvalues
        ax.plot(z.real, z.imag, "x", label="closed loop")
        req = np.array([m.requested for m in self.modes])
        ax.plot(req.real, req.imag, "o", mfc="none", label="requested e^{lambda T}")
        ax.set_aspect("equal")
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        ax.set_title(f"T = {self.sample_time:g} s, delay {self.delay:g} s")
        ax.legend(loc="lower left", fontsize="small")
        return figure


def _attitude_modes(
    z: np.ndarray, requested: Mapping[str, complex], sample_time: float
) -> tuple[DigitalMode, ...]:
    targets = {axis: complex(np.exp(complex(requested[axis]) * sample_time)) for axis in AXES}
    upper = z[z.imag >= 0]
    cost = np.abs(np.array(list(targets.values()))[:, None] - upper[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    modes = []
    for i, j in zip(rows, cols, strict=True):
        axis = AXES[i]
        want, got = targets[axis], complex(upper[j])
        modes.append(
            DigitalMode(
                axis, want, got, abs(got - want) / abs(want), complex(np.log(got)) / sample_time
            )
        )
    return tuple(modes)


def digital_loop(
    spacecraft: Spacecraft,
    gain: object,
    options: ImplementationOptions,
    requested: Mapping[str, complex] | Sequence[complex] | None = None,
) -> DigitalLoop:
    """The sampled closed loop of a continuous design: eigenvalues in z and stability.

    Parameters
    ----------
    spacecraft : Spacecraft
        The model (linearised about the nominal attitude).
    gain : ndarray, shape (3, 2 nq), or a design with ``.gain``
        K of ``u_k = K x_k``, N m per state unit (the continuous design's, emulated); a
        design with integral action adds its integrators, discretised by forward Euler
        (``z_{k+1} = z_k + T q_a,k``).
    options : ImplementationOptions
        Sample time and delay.
    requested : mapping axis -> complex, optional
        The continuous attitude eigenvalues asked for (rad/s); from ``gain.options`` when
        ``gain`` is a :class:`~flexsat.design.Design`. Without them ``modes`` is empty.

    Returns
    -------
    DigitalLoop

    Examples
    --------
    >>> from flexsat import study
    >>> from flexsat.design import design
    >>> eosat = study.load(study.bundled_example("eosat.toml"))
    >>> result = design(eosat.spacecraft, eosat.design)
    >>> loop = digital_loop(eosat.spacecraft, result, ImplementationOptions(0.1, delay=0.1))
    >>> loop.stable, loop.eigenvalues.size
    (True, 21)
    """
    from flexsat.design.loop import loop_controller

    if requested is None and hasattr(gain, "options"):
        requested = gain.options.eigenvalues
    a, b = spacecraft.state_matrices()
    matrix = loop_controller(spacecraft, gain, implementation=options).closed_loop(a, b)
    z = np.linalg.eigvals(matrix)
    if requested is not None and not isinstance(requested, Mapping):
        requested = dict(zip(AXES, requested, strict=True))
    modes = () if requested is None else _attitude_modes(z, requested, options.sample_time)
    return DigitalLoop(
        sample_time=options.sample_time,
        delay=options.delay,
        eigenvalues=z,
        stable=discrete_stable(z, options.sample_time),
        spectral_radius=float(np.max(np.abs(z))),
        modes=modes,
        matrix=matrix,
    )
