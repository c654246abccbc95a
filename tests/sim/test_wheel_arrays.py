"""Manoeuvres through a reaction-wheel array (flexsat.sim.wheel_loop), checked independently.

- A four-wheel pyramid with a failed wheel, saturating, on the nonlinear model: against
  scipy's DOP853 at rtol 1e-11 on a right-hand side written here from the spacecraft's dynamics
  and the documented allocation and limits.
- Three wheels given by their axes (the general loop) against the original three-channel loop.
- Motor bandwidth on the linear model: against python-control's feedback interconnection.
- Per-wheel momentum against minus the trapezoidal integral of the per-wheel torque output.
- The command line on a config with a pyramid and a failed wheel, as a subprocess.
- The tracking law through the array (feedforward, a slew profile, integral action against a
  constant disturbance): against DOP853 on the same independent right-hand side.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.integrate

import flexsat
from flexsat import design
from flexsat.design.tracking import tracking_feedforward
from flexsat.sim import Disturbance, simulate, simulate_batch, slew_profile, step_metrics
from flexsat.sim.closed_loop import MOMENTUM_FADE
from flexsat.spacecraft import WheelArray, stack_arrays
from flexsat.study import load

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SRC = Path(__file__).resolve().parents[2] / "src"


def _config(tmp_path: Path, wheels: str, name: str = "array.toml") -> Path:
    """eosat.toml with its [wheels] section replaced."""
    document = (EXAMPLES / "eosat.toml").read_text()
    start = document.index("[wheels]")
    end = document.index("\n[", start + 1) + 1
    text = document[:start] + wheels + "\n" + document[end:]
    tomllib.loads(text)
    path = tmp_path / name
    path.write_text(text)
    return path


PYRAMID = """[wheels]
layout = "pyramid"
angle = 26.565
max_torque = 0.2
max_momentum = 12.0
"""


@pytest.fixture(scope="module")
def eosat_gain():
    path = EXAMPLES / "eosat.toml"
    return design.design(flexsat.load(path), design.read_options(path)).gain


def _step_law(sc, reference):
    """``(x_ref, u_ff)`` of a step: the tracking feedforward's equilibrium at the reference."""
    return tracking_feedforward(sc).evaluate(np.asarray(reference, float), np.zeros(3), np.zeros(3))


def _reference_rhs(sc, gain, law, integral=None, disturbance=None, saturation=True, dynamics=None):
    """X' = [x', h', (tau_m'), (z')] from the documented law, written here independently.

    ``law(t) -> (x_ref, u_ff)``. Command ``tau_c = limit(M^+ (u_ff + K (x - x_ref) + K_i z))``
    (scaled as a whole or clipped per wheel); motors ``tau_m' = 2 pi f (tau_c - tau_m)`` (or
    ``tau_m = tau_c``); the applied torque fades out where it would spin a wheel past its
    momentum limit; ``x' = f(x, M tau + T_d)``, ``h' = -tau``, ``z' = q_a - r``.
    """
    wheels = sc.wheels
    n, count = gain.shape[1], wheels.n_wheels
    alloc, mount = wheels.allocation, wheels.mounting
    t_max, h_max = np.array(wheels.max_torque), np.array(wheels.max_momentum)
    motors = 0 if wheels.bandwidth is None else count
    dynamics = sc.dynamics if dynamics is None else dynamics

    def rhs(t, state):
        x, h = state[:n], state[n : n + count]
        x_ref, u_ff = law(t)
        u = u_ff + gain @ (x - x_ref)
        if integral is not None:
            u = u + integral @ state[n + count + motors :]
        command = alloc @ u
        if saturation and wheels.torque_limit == "scale":
            command = command / max(1.0, np.max(np.abs(command) / t_max))
        elif saturation:
            command = np.clip(command, -t_max, t_max)
        if wheels.bandwidth is None:
            motor, extra = command, []
        else:
            motor = state[n + count : n + 2 * count]
            extra = [2 * np.pi * wheels.bandwidth * (command - motor)]
        tau = motor
        if saturation:
            room = np.clip((h_max - np.abs(h)) / (MOMENTUM_FADE * h_max), 0.0, 1.0)
            tau = np.where(h * motor < 0, motor * room, motor)
        body = mount @ tau + (0.0 if disturbance is None else np.asarray(disturbance))
        if integral is not None:
            extra.append(x[:3] - x_ref[:3])
        return np.concatenate([dynamics(t, x, body), -tau, *extra])

    return rhs


@pytest.mark.parametrize(
    ("wheels", "names"),
    [
        (PYRAMID + "failed = [2]\n", ("rw1", "rw3", "rw4")),
        # momentum-limited (3 N m s is reached), clipped, with 1 Hz motors
        (
            PYRAMID.replace("12.0", "3.0") + 'torque_limit = "clip"\nbandwidth = 1.0\n',
            ("rw1", "rw2", "rw3", "rw4"),
        ),
    ],
    ids=["failed-wheel", "momentum-limited-motors"],
)
def test_pyramid_against_dop853(tmp_path, eosat_gain, wheels, names):
    sc = load(_config(tmp_path, wheels)).spacecraft
    assert sc.wheels.names == names
    n, count, t_final = eosat_gain.shape[1], len(names), 60.0
    law = _step_law(sc, [0.3, 0.0, 0.0])
    response = simulate(sc, eosat_gain, t_final=t_final, reference=[0.3, 0.0, 0.0], dt=0.5)
    size = response.states.shape[0]
    reference = scipy.integrate.solve_ivp(
        _reference_rhs(sc, eosat_gain, lambda t: law),
        (0.0, t_final),
        np.zeros(size),
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        t_eval=response.time,
    )
    assert reference.status == 0
    # The wheels saturate (the 0.3 rad step asks for more than 0.2 N m; motors approach the
    # limit by integration, to rounding) ...
    peak = np.max(np.abs(response.wheel_torque))
    assert peak == 0.2 if sc.wheels.bandwidth is None else peak == pytest.approx(0.2, rel=1e-9)
    if sc.wheels.max_momentum[0] == 3.0:  # ... and reach the momentum limit
        assert np.max(np.abs(response.wheel_momentum)) > 0.99 * 3.0
        assert np.max(np.abs(response.wheel_momentum)) <= 3.0
    # ... and the run agrees with DOP853 in attitude, panels, wheel momenta and motors.
    np.testing.assert_allclose(response.states[:n], reference.y[:n], rtol=0, atol=1e-6)
    np.testing.assert_allclose(response.states[n:], reference.y[n:], rtol=0, atol=1e-5)
    assert response.state_labels[n : n + count] == [f"h_{w}" for w in names]
    assert response.output_labels[size:] == [f"T_{w}" for w in names]
    np.testing.assert_array_equal(response.outputs[size:], response.wheel_torque)
    np.testing.assert_array_equal(response.outputs[n : n + count], response.wheel_momentum)
    assert response.input_labels == ["Tx", "Ty", "Tz"]
    np.testing.assert_allclose(response.inputs, sc.wheels.mounting @ response.wheel_torque)
    metrics = step_metrics(response)
    assert response.stable and metrics.wheels == names
    assert list(metrics.as_dict()["peak_torque"]) == list(names)


def test_three_wheels_by_their_axes_equal_the_original_loop(tmp_path, eosat_gain):
    explicit = """[wheels]
axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
torque_limit = "clip"
max_torque = 0.2
max_momentum = 1.0
"""
    array = load(_config(tmp_path, explicit)).spacecraft
    assert not array.wheels.per_axis
    kwargs = dict(t_final=80.0, reference=[0.3, 0.0, 0.1], dt=0.5)
    general = simulate(array, eosat_gain, **kwargs)
    # the original loop with the same limits: a [wheels] section of 0.2 N m and 1 N m s
    per_axis = flexsat.spacecraft.build(
        replace(array.params, wheels=WheelArray(max_torque=0.2, max_momentum=1.0))
    )
    assert per_axis.wheels.per_axis
    old = simulate(per_axis, eosat_gain, **kwargs)
    # both saturate torque and momentum (1 N m s is reached in the 0.3 rad roll step)
    assert np.max(np.abs(old.wheel_momentum)) > 0.99
    n = eosat_gain.shape[1]
    np.testing.assert_allclose(general.states[:n], old.states[:n], rtol=0, atol=2e-6)
    np.testing.assert_allclose(general.wheel_momentum, old.wheel_momentum, rtol=0, atol=2e-6)
    np.testing.assert_allclose(general.wheel_torque, old.inputs, rtol=0, atol=2e-5)
    np.testing.assert_allclose(general.inputs, old.inputs, rtol=0, atol=2e-5)
    np.testing.assert_array_equal(old.wheel_torque, old.inputs)


def test_motor_bandwidth_against_python_control(tmp_path, eosat_gain):
    sc = load(_config(tmp_path, PYRAMID + "bandwidth = 0.5\n")).spacecraft
    wheels = sc.wheels
    reference = np.array([0.05, -0.02, 0.03])
    n = eosat_gain.shape[1]
    response = simulate(
        sc, eosat_gain, t_final=60.0, reference=reference, nonlinear=False, saturation=False
    )
    # plant with wheel-torque inputs, after first-order motors w / (s + w), closed by M^+ K
    a, b = sc.state_matrices()
    omega = 2 * np.pi * 0.5
    count = wheels.n_wheels
    plant = control.ss(a, b @ wheels.mounting, np.eye(n), np.zeros((n, count)))
    motors = control.ss(-omega * np.eye(count), omega * np.eye(count), np.eye(count), 0)
    loop = control.feedback(control.series(motors, plant), wheels.allocation @ eosat_gain, sign=1)
    x_ref, u_ff = _step_law(sc, reference)
    command = wheels.allocation @ (u_ff - eosat_gain @ x_ref)
    expected = control.forced_response(
        loop, response.time, np.repeat(command[:, None], response.time.size, axis=1)
    )
    np.testing.assert_allclose(response.states[:n], expected.outputs, rtol=0, atol=1e-9)
    # closed-loop eigenvalues: the spacecraft's and the motors' (the momenta left out)
    np.testing.assert_allclose(
        np.sort_complex(response.closed_loop_eigenvalues),
        np.sort_complex(loop.poles()),
        rtol=1e-7,
    )
    assert response.state_labels[n + count :] == [f"tau_{w}" for w in wheels.names]
    # the motor torques lag the command: none at t = 0, equal to the applied torques
    np.testing.assert_allclose(response.wheel_torque[:, 0], 0.0, atol=1e-15)
    np.testing.assert_array_equal(response.wheel_torque, response.states[n + count :])


@pytest.mark.parametrize("bandwidth", ["", "bandwidth = 2.0\n"])
def test_momentum_is_minus_the_integral_of_wheel_torque(tmp_path, eosat_gain, bandwidth):
    sc = load(_config(tmp_path, PYRAMID + "failed = [4]\n" + bandwidth)).spacecraft
    dt = 0.02
    response = simulate(sc, eosat_gain, t_final=40.0, reference=[0.2, 0.05, 0.0], dt=dt)
    torque = response.wheel_torque
    integral = -scipy.integrate.cumulative_trapezoid(torque, response.time, initial=0.0)
    # trapezoid error: dt^2 / 12 times the integral of |tau''|; tau has kinks where a wheel
    # saturates, each worth about dt * |jump in tau'| * dt / 8
    scale = np.max(np.abs(response.wheel_momentum))
    assert scale > 1.0
    np.testing.assert_allclose(response.wheel_momentum, integral, rtol=0, atol=2e-4 * scale)
    assert step_metrics(response).peak_momentum == pytest.approx(
        np.max(np.abs(response.wheel_momentum), axis=1)
    )


def test_batch_of_an_array_equals_single_runs(tmp_path, eosat_gain):
    sc = load(_config(tmp_path, PYRAMID + "failed = [1]\n")).spacecraft
    refs = np.array([[0.2, 0.0, 0.0], [0.0, 0.0, 0.1]])
    batch = simulate_batch(
        stack_arrays([sc.arrays] * 2),
        np.stack([eosat_gain] * 2),
        refs,
        nominal=sc,
        t_final=40.0,
        dt=0.5,
    )
    assert batch.metrics.wheels == ("rw2", "rw3", "rw4")
    assert {f"peak_torque_{w}" for w in ("rw2", "rw3", "rw4")} <= set(batch.columns())
    for i, ref in enumerate(refs):
        single = step_metrics(simulate(sc, eosat_gain, t_final=40.0, reference=ref, dt=0.5))
        np.testing.assert_allclose(batch.metrics.peak_torque[i], single.peak_torque, rtol=1e-6)
        np.testing.assert_allclose(batch.metrics.peak_momentum[i], single.peak_momentum, rtol=1e-6)


def _flexsat(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.run(
        [sys.executable, "-m", "flexsat", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )


def test_cli_simulates_a_pyramid_with_a_failed_wheel(tmp_path):
    # A 0.2 rad step (eosat.toml flies a 2 mrad one, inside the torque limit), to saturate the
    # wheels.
    config = _config(tmp_path, PYRAMID + "failed = [3]\n")
    plot = tmp_path / "wheels.png"
    done = _flexsat(
        "simulate", str(config), "--json", "--t-final", "30", "--dt", "0.5", "--step", "0.2",
        "--plot", str(plot),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    names = ["rw1", "rw2", "rw4"]
    assert list(result["metrics"]["peak_torque"]) == names
    assert max(result["metrics"]["peak_torque"].values()) == pytest.approx(0.2, rel=1e-12)
    series = result["time_series"]
    assert list(series["inputs"]) == ["Tx", "Ty", "Tz"]
    assert list(series["wheel_torque"]) == names == list(series["wheel_momentum"])
    assert [f"h_{w}" for w in names] == list(series["states"])[-3:]
    for w in names:
        assert series["wheel_momentum"][w] == series["states"][f"h_{w}"]
    peak = max(max(map(abs, series["wheel_torque"][w])) for w in names)
    assert peak == 0.2
    assert plot.stat().st_size > 0
    # the same failure that leaves no torque about x: one line, exit 2, naming file and key
    bad = _config(tmp_path, PYRAMID + "failed = [1, 3]\n", "bad.toml")
    done = _flexsat("simulate", str(bad))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    line = done.stderr.strip()
    assert "\n" not in line
    assert (
        f"{bad}: wheels.failed = [1, 3]: the 2 wheels left cannot produce torque about body x"
        in line
    )


@pytest.mark.parametrize("nonlinear", [False, True], ids=["linear", "nonlinear"])
def test_slew_with_integral_action_through_a_failed_wheel_against_dop853(tmp_path, nonlinear):
    # eosat with [design] integral = true, a pyramid with wheel 2 failed and 1 Hz motors; a
    # 0.3 rad roll / -0.1 rad yaw slew against a constant push, wheels unlimited (the integrals
    # are then never held, so the reference right-hand side is smooth).
    config = _config(tmp_path, PYRAMID + "failed = [2]\nbandwidth = 1.0\n")
    config.write_text(config.read_text().replace("[design]\n", "[design]\nintegral = true\n", 1))
    loaded = load(config)
    sc = loaded.spacecraft
    result = design.design(sc, loaded.design)
    assert result.integral_gain is not None
    push = np.array([2e-3, -1e-3, 1.5e-3])
    target = np.array([0.3, 0.0, -0.1])
    slew = slew_profile(sc, target)
    t_final = slew.duration + 60.0
    response = simulate(
        sc, result, t_final=t_final, reference=slew, dt=0.5, nonlinear=nonlinear,
        saturation=False, disturbance=Disturbance(constant=push), rtol=1e-9, atol=1e-11,
    )  # fmt: skip
    ff = tracking_feedforward(sc)

    def law(t):
        angles, rates, accelerations = slew.evaluate(np.array([t]))
        x_ref, u_ff = ff.evaluate(angles, rates, accelerations)
        return x_ref[0], u_ff[0]

    n, count = result.gain.shape[1], sc.wheels.n_wheels
    a, b = sc.state_matrices()
    dynamics = sc.dynamics if nonlinear else (lambda t, x, u: a @ x + b @ u)
    rhs = _reference_rhs(
        sc, result.gain, law, integral=result.integral_gain, disturbance=push, saturation=False,
        dynamics=dynamics,
    )  # fmt: skip
    reference = scipy.integrate.solve_ivp(
        rhs, (0.0, t_final), np.zeros(n + 2 * count + 3), method="DOP853", rtol=1e-11,
        atol=1e-13, t_eval=response.time,
    )  # fmt: skip
    assert reference.status == 0
    size = n + 2 * count
    assert response.states.shape[0] == size  # the error integrals are not output
    np.testing.assert_allclose(response.states[:n], reference.y[:n], rtol=0, atol=1e-7)
    np.testing.assert_allclose(response.states[n:size], reference.y[n:size], rtol=0, atol=1e-6)
    # The integrals remove the push: the attitude ends on the slew's target.
    assert np.max(np.abs(response.states[:3, -1] - target)) < 1e-4
