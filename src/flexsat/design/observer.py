"""Measured outputs and the observer-based digital controller: ``[sensors]`` and a Kalman filter.

The state-feedback gain needs panel deflections and rates that no sensor measures. With a star
tracker (attitude angles) and gyros (body rates), the flight computer estimates the state with
a steady-state Kalman filter in predictor form on the exact discrete plant (ZOH, delay),

    x^_{k+1} = Phi x^_k + Gamma0 u_k + Gamma1 u_{k-1} + L (y_k - C x^_k),    u_k = K (x^_k - x_ref),

``L`` from python-control's ``dlqe`` with the sensor noise (star tracker 1 sigma per sample,
gyro angle random walk over a sample) and a torque process noise. The previous command is known
to the computer, so it is an input of the filter, not a state to estimate. The loop's
eigenvalues are, by separation, those of the digital state-feedback loop and those of
``Phi - L C`` (the filter): both are computed from the closed loop of plant and controller
itself, not from that identity, and the test checks the identity.

Linearised measurements: the star tracker reads the 3-2-1 angles; the gyros read the body rate
``omega ~ [phi' - n psi, theta' - n, psi' + n phi]`` (n the orbit rate; the constant -n is
removed by the flight software), i.e. ``C`` has these rows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from flexsat.config import reject_unknown, take_float, take_table
from flexsat.design.digital import (
    ARCSEC,
    DigitalLoop,
    ImplementationOptions,
    digital_loop,
    discrete_stable,
)
from flexsat.errors import ConfigError, InputError

if TYPE_CHECKING:
    from flexsat.spacecraft import Spacecraft

__all__ = [
    "MEASUREMENT_NAMES",
    "ObserverController",
    "SensorOptions",
    "kalman_gain",
    "measurement_matrix",
    "observer_controller",
    "options_from_config",
]


@dataclass(frozen=True)
class SensorOptions:
    """The attitude sensors (``[sensors]``).

    Attributes
    ----------
    star_tracker_noise : float
        1-sigma noise of each measured angle, rad (config: arcsec).
    star_tracker_rate : float
        Measurement rate, Hz (at least the controller's).
    angle_random_walk : float
        Gyro angle random walk, rad / sqrt(s) (white rate noise of that density).
    bias_instability : float
        Gyro bias, 1 sigma, rad/s: a constant drawn per run in simulation; the filter does not
        estimate it.
    process_noise : float
        1-sigma disturbance torque per axis the filter assumes, N m (held over a sample).
    """

    star_tracker_noise: float
    star_tracker_rate: float
    angle_random_walk: float
    bias_instability: float = 0.0
    process_noise: float = 1e-4


MAX_ATTITUDE_NOISE = 36_000.0
"""Largest star-tracker noise, arcsec (10 degrees, 1 sigma): beyond, no attitude is measured."""
MAX_SENSOR_RATE = 1e4
"""Fastest sensor rate, Hz."""
MAX_RATE_NOISE = 1.0
"""Largest gyro angle random walk (rad/sqrt(s)) and bias instability (rad/s)."""
MAX_PROCESS_NOISE = 1e6
"""Largest process noise, N m (the largest torque a config may give)."""


def options_from_config(section: Mapping[str, Any], source: str | None = None) -> SensorOptions:
    """Validate a ``[sensors]`` table.

    Parameters
    ----------
    section : mapping
        ``star_tracker = {noise (arcsec), rate (Hz)}``, ``gyro = {angle_random_walk
        (rad/sqrt(s)), bias_instability (rad/s)}``, ``process_noise`` (N m).
    source : str, optional
        The config file, for messages.

    Returns
    -------
    SensorOptions

    Raises
    ------
    flexsat.ConfigError
        Unknown key, missing sensor, wrong type or sign, a value beyond its sane range
        (:data:`MAX_ATTITUDE_NOISE`, :data:`MAX_SENSOR_RATE`, :data:`MAX_RATE_NOISE`,
        :data:`MAX_PROCESS_NOISE`).

    Examples
    --------
    >>> s = options_from_config({"star_tracker": {"noise": 5.0, "rate": 10.0},
    ...                          "gyro": {"angle_random_walk": 1e-6}})
    >>> round(s.star_tracker_noise / ARCSEC, 6)
    5.0
    """
    path = "sensors"
    reject_unknown(section, ("star_tracker", "gyro", "process_noise"), path, source)
    star = take_table(section, "star_tracker", path, source=source)
    gyro = take_table(section, "gyro", path, source=source)
    reject_unknown(star, ("noise", "rate"), f"{path}.star_tracker", source)
    reject_unknown(gyro, ("angle_random_walk", "bias_instability"), f"{path}.gyro", source)
    sub, st = f"{path}.gyro", f"{path}.star_tracker"
    return SensorOptions(
        star_tracker_noise=ARCSEC
        * take_float(star, "noise", st, positive=True, maximum=MAX_ATTITUDE_NOISE, source=source),
        star_tracker_rate=take_float(
            star, "rate", st, positive=True, maximum=MAX_SENSOR_RATE, source=source
        ),
        angle_random_walk=take_float(
            gyro, "angle_random_walk", sub, positive=True, maximum=MAX_RATE_NOISE, source=source
        ),
        bias_instability=take_float(
            gyro, "bias_instability", sub, default=0.0, nonnegative=True,
            maximum=MAX_RATE_NOISE, source=source,
        ),
        process_noise=take_float(
            section, "process_noise", path, default=1e-4, positive=True,
            maximum=MAX_PROCESS_NOISE, source=source,
        ),
    )  # fmt: skip


MEASUREMENT_NAMES: tuple[str, ...] = (
    "phi_st",
    "theta_st",
    "psi_st",
    "omega_x",
    "omega_y",
    "omega_z",
)
"""The rows of :func:`measurement_matrix`: the star tracker's 3-2-1 angles (rad), then the gyros'
body rates (rad/s)."""


def measurement_matrix(spacecraft: Spacecraft) -> np.ndarray:
    """``C`` of y = [star tracker angles, gyro rates] = C x (linearised), shape (6, 2 nq).

    Rows named by :data:`MEASUREMENT_NAMES` (rad, then rad/s).

    Parameters
    ----------
    spacecraft : Spacecraft
        Its orbit rate n couples yaw into the roll rate and roll into the yaw rate.

    Returns
    -------
    ndarray, shape (6, 2 nq)
    """
    nq = spacecraft.n_coordinates
    n = spacecraft.orbit_rate
    c = np.zeros((6, 2 * nq))
    c[0:3, 0:3] = np.eye(3)
    c[3:6, nq : nq + 3] = np.eye(3)
    c[3, 2] = -n
    c[5, 0] = n
    return c


@dataclass(frozen=True)
class ObserverController:
    """The observer-based digital controller and its closed loop (:func:`observer_controller`).

    Attributes
    ----------
    gain : ndarray, shape (3, 2 nq)
        K, the state-feedback design's.
    observer_gain : ndarray, shape (2 nq, 6)
        L of the predictor-form Kalman filter.
    measurement : ndarray, shape (6, 2 nq)
        C.
    phi, gamma0, gamma1 : ndarray
        The discrete plant over one sample (:class:`~flexsat.sim.sampled.DelayedZOH`).
    measurement_noise : ndarray, shape (6,)
        1-sigma noise per sample of each measurement (rad, rad/s).
    eigenvalues : ndarray of complex
        Every eigenvalue of plant + controller in z (2 (2 nq) + 3).
    observer_eigenvalues : ndarray of complex
        Those of ``Phi - L C``.
    stable : bool
        No ``|z| > 1`` beyond rounding.
    state_feedback : DigitalLoop
        The digital loop with the state measured (its attitude modes beside the request).
    integral_gain : ndarray, shape (3, 3), or None
        K_i of the design's integral action: the integrators ``z_{k+1} = z_k + T q_st,k`` of
        the star tracker's angles (``eigenvalues`` then has 3 more).
    """

    gain: np.ndarray
    observer_gain: np.ndarray
    measurement: np.ndarray
    phi: np.ndarray
    gamma0: np.ndarray
    gamma1: np.ndarray
    measurement_noise: np.ndarray
    eigenvalues: np.ndarray
    observer_eigenvalues: np.ndarray
    stable: bool
    state_feedback: DigitalLoop
    integral_gain: np.ndarray | None = None

    @property
    def spectral_radius(self) -> float:
        """``max |z|`` of the closed loop."""
        return float(np.max(np.abs(self.eigenvalues)))

    def as_dict(self) -> dict[str, Any]:
        """The JSON document (``flexsat design --json`` key ``"observer"``)."""
        return {
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "observer_eigenvalues": self.observer_eigenvalues,
            "eigenvalues": self.eigenvalues,
            "observer_gain": self.observer_gain,
            "attitude_modes": self.state_feedback.as_dict()["modes"],
        }


def _loop_matrix(
    phi, gamma0, gamma1, gain, observer_gain, measurement, integral_gain=None, period=None
) -> np.ndarray:
    """Closed loop of plant and controller on [x, u_{k-1}, x^] (2 n + 3), then [z] with
    integral action (``z_{k+1} = z_k + T q_st,k``, ``u_k = K x^_k + K_i z_k``)."""
    n = phi.shape[0]
    m = gain.shape[0]
    big = np.zeros((2 * n + m, 2 * n + m))
    # x_{k+1} = Phi x + Gamma1 u_{k-1} + Gamma0 K x^
    big[:n, :n] = phi
    big[:n, n : n + m] = gamma1
    big[:n, n + m :] = gamma0 @ gain
    # u_k = K x^ becomes the next u_{k-1}
    big[n : n + m, n + m :] = gain
    # x^_{k+1} = Phi x^ + Gamma0 K x^ + Gamma1 u_{k-1} + L (C x - C x^)
    big[n + m :, :n] = observer_gain @ measurement
    big[n + m :, n : n + m] = gamma1
    big[n + m :, n + m :] = phi + gamma0 @ gain - observer_gain @ measurement
    if integral_gain is None:
        return big
    size = 2 * n + m
    out = np.zeros((size + 3, size + 3))
    out[:size, :size] = big
    out[:n, size:] = gamma0 @ integral_gain
    out[n : n + m, size:] = integral_gain
    out[n + m : size, size:] = gamma0 @ integral_gain
    out[size:, :n] = period * measurement[:3]  # the star tracker's angles
    out[size:, size:] = np.eye(3)
    return out


def _check_star_tracker_rate(sensors: SensorOptions, period: float) -> None:
    if sensors.star_tracker_rate * period < 1.0 - 1e-9:
        raise ConfigError(
            "sensors.star_tracker.rate",
            sensors.star_tracker_rate,
            f"must be at least the controller's rate 1 / sample_time = {1 / period:g} Hz "
            "(a slower star tracker is not supported yet)",
            None,
        )


def kalman_gain(
    spacecraft: Spacecraft,
    sensors: SensorOptions,
    implementation: ImplementationOptions | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The steady-state Kalman filter's gain from the sensor noise, discrete or continuous.

    Parameters
    ----------
    spacecraft : Spacecraft
        The model the filter runs on (its linear model).
    sensors : SensorOptions
        Star tracker, gyros and the assumed torque noise.
    implementation : ImplementationOptions, optional
        With it, the predictor-form filter on the exact discrete plant (ZOH, delay;
        python-control's ``dlqe``), the noise per sample. Without it, the continuous filter
        ``x^' = A x^ + B u + L (y - C x^)`` (``lqe``) with the noise as spectral densities:
        star tracker ``sigma^2 / rate`` (rad^2 s), gyro ``ARW^2`` (rad^2/s), torque
        ``process_noise^2 / rate`` (N^2 m^2 s, a torque held over a star-tracker sample).

    Returns
    -------
    gain : ndarray, shape (2 nq, 6)
        L.
    noise : ndarray, shape (6,)
        1-sigma noise per sample of each measurement (rad, rad/s); the spectral densities'
        square roots for the continuous filter (rad sqrt(s), rad/sqrt(s)).

    Raises
    ------
    InputError
        A plant the sensors cannot estimate (a mode on the stability boundary they do not see).
    flexsat.ConfigError
        A star tracker slower than the controller.
    """
    import control

    a, b = spacecraft.state_matrices()
    c = measurement_matrix(spacecraft)
    if implementation is not None:
        from flexsat.sim.sampled import delayed_zoh

        period = implementation.sample_time
        _check_star_tracker_rate(sensors, period)
        plant = delayed_zoh(a, b, period, implementation.delay)
        noise = np.concatenate(
            [
                np.full(3, sensors.star_tracker_noise),
                np.full(3, sensors.angle_random_walk / math.sqrt(period)),
            ]
        )
        process = plant.gamma0 + plant.gamma1  # a torque held over the whole sample
        torque = sensors.process_noise**2
        solve, state = control.dlqe, plant.phi
    else:
        held = 1.0 / sensors.star_tracker_rate
        noise = np.concatenate(
            [
                np.full(3, sensors.star_tracker_noise * math.sqrt(held)),
                np.full(3, sensors.angle_random_walk),
            ]
        )
        process, torque = b, sensors.process_noise**2 * held
        solve, state = control.lqe, a
    try:
        l_gain, _, _ = solve(
            state, process, c, torque * np.eye(3), np.diag(noise**2), method="scipy"
        )
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise InputError(
            f"[sensors]: no steady-state Kalman filter for {spacecraft.name!r} from star "
            f"tracker and gyros ({exc}); a mode on the stability boundary that they do not see "
            "(an undamped panel mode) has no stabilising filter: give the panels damping"
        ) from exc
    return np.asarray(l_gain, dtype=float), noise


def observer_controller(
    spacecraft: Spacecraft,
    design: object,
    implementation: ImplementationOptions,
    sensors: SensorOptions,
) -> ObserverController:
    """The state-feedback design with a steady-state Kalman filter, flown digitally.

    Parameters
    ----------
    spacecraft : Spacecraft
    design : Design or ndarray, shape (3, 2 nq)
        The state-feedback gain (a :class:`~flexsat.design.Design` also gives the requested
        attitude eigenvalues).
    implementation : ImplementationOptions
        Sample time and delay.
    sensors : SensorOptions
        Star tracker, gyros and the assumed torque noise.

    Returns
    -------
    ObserverController

    Raises
    ------
    InputError
        A star tracker slower than the controller, or a plant the sensors cannot estimate
        (a mode on the unit circle they do not see).

    Examples
    --------
    >>> from flexsat import study
    >>> from flexsat.design import design
    >>> eosat = study.load(study.bundled_example("eosat.toml"))
    >>> result = design(eosat.spacecraft, eosat.design)
    >>> sensors = SensorOptions(5 * ARCSEC, 10.0, 1e-6)
    >>> ctrl = observer_controller(eosat.spacecraft, result, ImplementationOptions(0.1, 0.02),
    ...                            sensors)
    >>> ctrl.stable, ctrl.eigenvalues.size
    (True, 39)
    """
    from flexsat.sim.sampled import delayed_zoh
    from flexsat.sim.simulate import check_gain

    period = implementation.sample_time
    n = 2 * spacecraft.n_coordinates
    gain = check_gain(design, n)
    a, b = spacecraft.state_matrices()
    plant = delayed_zoh(a, b, period, implementation.delay)
    c = measurement_matrix(spacecraft)
    l_gain, noise = kalman_gain(spacecraft, sensors, implementation)
    integral_gain = getattr(design, "integral_gain", None)
    big = _loop_matrix(
        plant.phi, plant.gamma0, plant.gamma1, gain, l_gain, c, integral_gain, period
    )
    z = np.linalg.eigvals(big)
    return ObserverController(
        gain=gain,
        observer_gain=l_gain,
        measurement=c,
        phi=plant.phi,
        gamma0=plant.gamma0,
        gamma1=plant.gamma1,
        measurement_noise=noise,
        eigenvalues=z,
        observer_eigenvalues=np.linalg.eigvals(plant.phi - l_gain @ c),
        stable=discrete_stable(z, period),
        state_feedback=digital_loop(spacecraft, design, implementation),
        integral_gain=integral_gain,
    )
