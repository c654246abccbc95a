"""The digital controller on the spacecraft: loop in z, manoeuvres, noise, quantisation, config.

Cross-checks: python-control (c2d zoh, a unit-delay block, feedback) for the closed-loop
eigenvalues; the issue's reference facts built by hand in python-control on eosat (issue 14:
10 Hz with one sample of delay stable; the angles-plus-rates gain at 2 Hz unstable, |z| max
1.15); solve_ivp DOP853 at tight tolerance restarted at every sample and command arrival for
the nonlinear manoeuvre.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import control
import numpy as np
import pytest
import scipy.integrate

from flexsat import ConfigError, InputError, study
from flexsat.design import design
from flexsat.design.digital import (
    ARCSEC,
    ImplementationOptions,
    digital_loop,
    discrete_stable,
    options_from_config,
)
from flexsat.design.tracking import tracking_feedforward
from flexsat.sim import simulate
from flexsat.sim.digital import digital_controller, measurement_noise, simulate_digital

EOSAT = study.bundled_example("eosat.toml")


def _eosat_text() -> str:
    """examples/eosat.toml without its [implementation] and [sensors]: the tests add theirs."""
    return re.sub(r"(?ms)^\[(implementation|sensors)\]\n.*?\n\n", "", EOSAT.read_text())


@pytest.fixture(scope="module")
def eosat():
    loaded = study.load(EOSAT)
    return loaded.spacecraft, design(loaded.spacecraft, loaded.design)


def _angles_and_rates(sc, gain):
    nq = sc.n_coordinates
    out = np.zeros_like(gain)
    out[:, :3] = gain[:, :3]
    out[:, nq : nq + 3] = gain[:, nq : nq + 3]
    return out


def _control_poles(sc, gain, period, delay):
    """Closed-loop poles by python-control: c2d of the plant on the sample's two intervals."""
    a, b = sc.state_matrices()
    n = a.shape[0]
    if delay == period:
        plant = control.c2d(control.ss(a, b, np.eye(n), 0), period, method="zoh")
        unit = control.ss(np.zeros((3, 3)), np.eye(3), np.eye(3), 0, dt=period)
        law = control.ss([], [], [], gain, dt=period)
        return control.feedback(control.series(unit, plant), law, 1).poles()
    early = control.c2d(control.ss(a, b, np.eye(n), 0), delay, method="zoh")
    late = control.c2d(control.ss(a, b, np.eye(n), 0), period - delay, method="zoh")
    phi = late.A @ early.A
    g1, g0 = late.A @ early.B, late.B
    top = np.hstack([phi + g0 @ gain, g1])
    return np.linalg.eigvals(np.vstack([top, np.hstack([gain, np.zeros((3, 3))])]))


@pytest.mark.parametrize(("period", "delay"), [(0.1, 0.1), (0.1, 0.02), (0.5, 0.5)])
def test_loop_eigenvalues_equal_python_control(eosat, period, delay):
    sc, result = eosat
    loop = digital_loop(sc, result, ImplementationOptions(period, delay=delay))
    expected = _control_poles(sc, result.gain, period, delay)
    ours = loop.eigenvalues
    # Match each python-control pole to the nearest of ours (repeated zeros of the delay).
    gaps = np.abs(ours[:, None] - expected[None, :]).min(axis=0)
    assert gaps.max() <= 1e-9
    assert loop.stable == bool(np.max(np.abs(expected)) < 1)


def test_issue_reference_facts(eosat):
    sc, result = eosat
    ten_hz = digital_loop(sc, result, ImplementationOptions(0.1, delay=0.1))
    assert ten_hz.stable and ten_hz.spectral_radius < 1
    slow = digital_loop(sc, _angles_and_rates(sc, result.gain), ImplementationOptions(0.5, 0.5))
    assert not slow.stable
    assert slow.spectral_radius == pytest.approx(1.15, abs=0.01)
    direct = np.max(np.abs(_control_poles(sc, _angles_and_rates(sc, result.gain), 0.5, 0.5)))
    assert slow.spectral_radius == pytest.approx(direct, rel=1e-9)


def test_attitude_modes_in_z_approach_the_continuous_request(eosat):
    sc, result = eosat
    errors, shifts = [], []
    wanted = {axis: complex(value) for axis, value in result.options.eigenvalues.items()}
    for period in (0.4, 0.2, 0.1, 0.05):
        loop = digital_loop(sc, result, ImplementationOptions(period))
        assert {m.axis for m in loop.modes} == {"roll", "pitch", "yaw"}
        errors.append(max(m.relative_error for m in loop.modes))
        shifts.append(max(abs(m.continuous - wanted[m.axis]) for m in loop.modes))
        for m in loop.modes:
            np.testing.assert_allclose(np.exp(m.continuous * period), m.obtained, rtol=1e-12)
            np.testing.assert_allclose(m.requested, np.exp(wanted[m.axis] * period), rtol=1e-12)
    # A zero-order hold acts like half a sample of delay: the equivalent continuous eigenvalue
    # moves by O(T) (halving T halves the shift), so z = e^{(lambda + shift) T} by O(T^2).
    ratios = np.array(shifts[:-1]) / np.array(shifts[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.6) & (ratios < 4.4))


def test_discrete_stability_test():
    assert discrete_stable([0.0, 0.99, np.exp(0.5j)], 0.1)  # undamped: marginal, allowed
    assert not discrete_stable([1.0 + 1e-6], 0.1)


def _restarted_dop853(sc, implementation, control_law, t_final, rtol=1e-12):
    """The wheel array's loop restarted at every sample and command arrival.

    Held inputs are the N wheel torque commands; X = [x, h (N)] or, with motor bandwidth,
    [x, h, tau_m (N)] with tau_m' = 2 pi f (tau_c - tau_m).
    """
    n = 2 * sc.n_coordinates
    wheels = sc.wheels
    count, mount = wheels.n_wheels, wheels.mounting
    omega = None if wheels.bandwidth is None else 2 * np.pi * wheels.bandwidth
    size = n + count * (1 if omega is None else 2)
    period, delay = implementation.sample_time, implementation.delay
    state, previous = np.zeros(size), np.zeros(count)

    def rhs(t, y, held):
        tau = held if omega is None else y[n + count :]
        parts = [sc.dynamics(t, y[:n], mount @ tau), -tau]
        if omega is not None:
            parts.append(omega * (held - tau))
        return np.concatenate(parts)

    out = [state]
    for k in range(round(t_final / period)):
        u = control_law(k, k * period, state)
        for length, held in ((delay, previous), (period - delay, u)):
            if length > 0:
                state = scipy.integrate.solve_ivp(
                    rhs, (0.0, length), state, method="DOP853", rtol=rtol, atol=rtol * 1e-2,
                    args=(held,),
                ).y[:, -1]  # fmt: skip
        previous = u
        out.append(state)
    return np.array(out)


def _hold(sc, reference):
    """``(x_ref, u_ff)``: the tracking feedforward's equilibrium at a step reference."""
    zeros = np.zeros(3)
    return tracking_feedforward(sc).evaluate(np.asarray(reference, float), zeros, zeros)


def _case(sc, result, implementation):
    x_ref, u_ff = _hold(sc, [0.1, 0.0, 0.0])
    noise = measurement_noise(implementation, sc.n_coordinates, 10_000)
    return digital_controller(
        result.gain, x_ref, noise=noise, wheels=sc.wheels, saturation=True,
        quantum=implementation.torque_quantum, feedforward=u_ff,
    )  # fmt: skip


@pytest.mark.parametrize(
    "implementation",
    [
        ImplementationOptions(1.0, delay=0.25),
        ImplementationOptions(0.5, delay=0.5, attitude_noise=5 * ARCSEC, rate_noise=1e-5, seed=4),
    ],
    ids=["1Hz", "2Hz-noise"],
)
def test_nonlinear_200s_manoeuvre_against_restarted_dop853(eosat, implementation):
    sc, result = eosat
    response = simulate_digital(sc, result, implementation, t_final=200.0, reference=[0.1, 0, 0])
    reference = _restarted_dop853(sc, implementation, _case(sc, result, implementation), 200.0)
    assert np.max(np.abs(response.states[:3].T - reference[:, :3])) <= 1e-6
    # Every state within 1e-5 of its largest magnitude over the run (wheel momenta reach ~1 N m s).
    scale = np.maximum(np.max(np.abs(reference), axis=0), 1.0)
    assert np.max(np.abs(response.states.T - reference) / scale) <= 1e-5
    assert response.stable
    assert np.max(np.abs(response.wheel_torque)) <= max(sc.wheels.max_torque) + 1e-12


@pytest.mark.slow
def test_nonlinear_10hz_with_delay_against_restarted_dop853(eosat):
    sc, result = eosat
    implementation = ImplementationOptions(0.1, delay=0.02)
    response = simulate_digital(sc, result, implementation, t_final=200.0, reference=[0.1, 0, 0])
    reference = _restarted_dop853(sc, implementation, _case(sc, result, implementation), 200.0,
                                  rtol=1e-10)  # fmt: skip
    assert np.max(np.abs(response.states[:3].T - reference[:, :3])) <= 1e-6


def test_linear_run_matches_the_closed_loop_recurrence(eosat):
    sc, result = eosat
    implementation = ImplementationOptions(0.1, delay=0.03)
    response = simulate_digital(
        sc, result, implementation, t_final=30.0, reference=[0.0, 0.02, 0.0], nonlinear=False,
        saturation=False,
    )  # fmt: skip
    n = 2 * sc.n_coordinates
    a, b = sc.state_matrices()
    early = control.c2d(control.ss(a, b, np.eye(n), 0), 0.03, method="zoh")
    late = control.c2d(control.ss(a, b, np.eye(n), 0), 0.07, method="zoh")
    x_ref, u_ff = _hold(sc, [0.0, 0.02, 0.0])
    x, u_prev = np.zeros(n), np.zeros(3)
    for k in range(response.time.size):
        np.testing.assert_allclose(response.states[:n, k], x, atol=1e-12)
        u = u_ff + result.gain @ (x - x_ref)
        x = late.A @ (early.A @ x + early.B @ u_prev) + late.B @ u
        u_prev = u


def test_noise_is_seeded_and_has_its_sigma():
    options = ImplementationOptions(0.1, attitude_noise=10 * ARCSEC, rate_noise=2e-5, seed=9)
    first = measurement_noise(options, 9, 20_000)
    np.testing.assert_array_equal(first, measurement_noise(options, 9, 20_000))
    other = measurement_noise(ImplementationOptions(0.1, attitude_noise=1e-5, seed=10), 9, 10)
    assert not np.allclose(other[:, :3], first[:10, :3] * 1e-5 / (10 * ARCSEC))
    np.testing.assert_allclose(first[:, :3].std(axis=0), 10 * ARCSEC, rtol=0.03)
    np.testing.assert_allclose(first[:, 9:12].std(axis=0), 2e-5, rtol=0.03)
    assert not np.any(first[:, 3:9]) and not np.any(first[:, 12:])


def test_commands_are_quantised(eosat):
    sc, result = eosat
    options = ImplementationOptions(0.1, delay=0.02, torque_quantum=1e-3)
    response = simulate_digital(sc, result, options, t_final=10.0, reference=[0.1, 0, 0],
                                nonlinear=False)  # fmt: skip
    # Each wheel's driver quantises its own torque (eosat: four wheels in a pyramid).
    assert response.wheel_torque.shape == (4, response.time.size)
    steps = response.wheel_torque / 1e-3
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    np.testing.assert_allclose(response.inputs, sc.wheels.mounting @ response.wheel_torque)
    assert np.max(np.abs(response.wheel_torque)) <= max(sc.wheels.max_torque) + 1e-12


def test_three_body_axis_wheels_quantise_the_body_torque(eosat):
    import dataclasses

    from flexsat.spacecraft.wheels import WheelArray

    sc, result = eosat
    three = dataclasses.replace(sc, wheels=WheelArray(max_torque=0.2, max_momentum=12.0))
    options = ImplementationOptions(0.1, delay=0.02, torque_quantum=1e-3)
    response = simulate_digital(three, result, options, t_final=10.0, reference=[0.1, 0, 0],
                                nonlinear=False)  # fmt: skip
    steps = response.inputs / 1e-3
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert response.state_labels[-3:] == ["hx", "hy", "hz"]


@pytest.mark.parametrize("bandwidth", [None, 2.0], ids=["ideal-motors", "2Hz-motors"])
def test_wheel_array_with_a_failed_wheel_against_restarted_dop853(eosat, bandwidth):
    import dataclasses

    from flexsat.spacecraft.wheels import WheelArray, pyramid_axes

    sc, result = eosat
    axes = pyramid_axes(float(np.degrees(np.arctan(0.5))))[[0, 1, 3]]  # rw3 failed
    wheels = WheelArray(axes, max_torque=0.05, max_momentum=2.0, bandwidth=bandwidth,
                        names=("rw1", "rw2", "rw4"), failed=(3,))  # fmt: skip
    sc3 = dataclasses.replace(sc, wheels=wheels)
    implementation = ImplementationOptions(1.0, delay=0.25)
    response = simulate_digital(sc3, result, implementation, t_final=60.0, reference=[0.1, 0, 0])
    reference = _restarted_dop853(sc3, implementation, _case(sc3, result, implementation), 60.0,
                                  rtol=1e-10)  # fmt: skip
    assert np.max(np.abs(response.states[:3].T - reference[:, :3])) <= 1e-6
    assert np.max(np.abs(response.states.T - reference)) <= 1e-5
    # The torque limit binds (0.05 N m per wheel) and every wheel's momentum is its own state.
    assert np.isclose(np.max(np.abs(response.wheel_torque)), 0.05)
    assert response.state_labels[-3:] == (
        ["h_rw1", "h_rw2", "h_rw4"] if bandwidth is None else ["tau_rw1", "tau_rw2", "tau_rw4"]
    )


def test_an_unstable_digital_loop_is_flagged(eosat):
    sc, result = eosat
    gain = _angles_and_rates(sc, result.gain)
    response = simulate_digital(sc, gain, ImplementationOptions(0.5, delay=0.5), t_final=10.0,
                                reference=[0.01, 0, 0], nonlinear=False)  # fmt: skip
    assert response.stable is False


def test_config_section_is_validated(tmp_path):
    assert options_from_config({"sample_time": 0.1, "attitude_noise": 2.0}).attitude_noise == (
        pytest.approx(2 * ARCSEC)
    )
    config = tmp_path / "bad.toml"
    config.write_text(_eosat_text() + "\n[implementation]\nsample_time = 0.1\ndelay = 0.2\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: implementation\.delay = 0\.2: must be at"):
        study.load(config)
    config.write_text(_eosat_text() + "\n[implementation]\nsample_time = 0.1\nrate = 1\n")
    with pytest.raises(ConfigError, match=r"implementation"):
        study.load(config)


def test_design_command_reports_the_digital_loop(tmp_path):
    config = tmp_path / "digital.toml"
    config.write_text(
        _eosat_text() + "\n[implementation]\nsample_time = 0.1\ndelay = 0.1\n"
        "[sensors]\nstar_tracker = { noise = 5.0, rate = 10.0 }\n"
        "gyro = { angle_random_walk = 1e-6 }\n"
    )  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run(
        [sys.executable, "-m", "flexsat", "design", str(config), "--json"],
        capture_output=True, text=True, env=env, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    import json

    document = json.loads(done.stdout)
    assert document["digital"]["stable"] is True
    assert len(document["digital"]["eigenvalues"]) == 21
    assert document["observer"]["stable"] is True
    assert len(document["observer"]["eigenvalues"]) == 39
    bad = tmp_path / "bad.toml"
    bad.write_text(_eosat_text() + "\n[implementation]\nsample_time = -1\n")
    done = subprocess.run(
        [sys.executable, "-m", "flexsat", "design", str(bad)],
        capture_output=True, text=True, env=env, check=False,
    )  # fmt: skip
    assert done.returncode == 2 and "implementation.sample_time" in done.stderr
    assert "Traceback" not in done.stderr


def test_an_unstable_digital_loop_is_flagged_by_the_command(tmp_path):
    config = tmp_path / "slow.toml"
    config.write_text(_eosat_text() + "\n[implementation]\nsample_time = 2.0\ndelay = 2.0\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run(
        [sys.executable, "-m", "flexsat", "design", str(config), "--json"],
        capture_output=True, text=True, env=env, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    import json

    document = json.loads(done.stdout)
    assert document["digital"]["stable"] is False
    assert document["digital"]["spectral_radius"] > 1.4
    assert '"stable": false' in done.stderr and "unstable" in done.stderr


def test_linear_model_with_a_periodic_disturbance_against_restarted_dop853(eosat):
    from flexsat.sim import Disturbance

    sc, result = eosat
    implementation = ImplementationOptions(1.0, delay=0.3)
    # Constant and orbit-periodic torques on the body (integrated with the plant, not sampled).
    disturbance = Disturbance(constant=(1e-3, 0.0, -2e-3), periodic=(0.0, 5e-3, 0.0))
    response = simulate_digital(
        sc, result, implementation, t_final=100.0, reference=[0.0, 0.05, 0.0], nonlinear=False,
        disturbance=disturbance,
    )  # fmt: skip
    a, b = sc.state_matrices()
    n = a.shape[0]
    x_ref, u_ff = _hold(sc, [0.0, 0.05, 0.0])
    law = digital_controller(
        result.gain, x_ref, wheels=sc.wheels, saturation=True, feedforward=u_ff
    )
    rate = sc.orbit_rate
    mount, count = sc.wheels.mounting, sc.wheels.n_wheels
    state, previous = np.zeros(n + count), np.zeros(count)
    for k in range(100):
        np.testing.assert_allclose(response.states[:, k], state, atol=1e-9)
        u = law(k, float(k), state)
        start = float(k)
        for offset, length, held in ((0.0, 0.3, previous), (0.3, 0.7, u)):

            def rhs(t, y, held=held, t0=start + offset):
                torque = mount @ held
                torque = torque + disturbance.torque(np.array([t0 + t]), np.array([rate]))[0]
                return np.concatenate([a @ y[:n] + b @ torque, -held])

            state = scipy.integrate.solve_ivp(
                rhs, (0.0, length), state, method="DOP853", rtol=1e-12, atol=1e-14
            ).y[:, -1]
        previous = u


def test_the_digital_step_reaches_its_reference():
    # The feedforward holds the reference on the linear model, sampled or not: the sampled
    # loop's equilibrium is the continuous one (a constant input through the hold), so the run
    # ends on the reference; the plain K (x - x_ref) ends off it by the attitude stiffness
    # (issue 14: 0.117 rad for a 0.1 rad roll command on examples/paper.toml).
    paper = study.load(study.bundled_example("paper.toml"))
    sc, result = paper.spacecraft, design(paper.spacecraft, paper.design)
    implementation = ImplementationOptions(0.05, delay=0.01)
    kwargs = {"t_final": 300.0, "reference": [0.1, 0.0, 0.0], "nonlinear": False,
              "saturation": False}  # fmt: skip
    run = simulate_digital(sc, result, implementation, **kwargs)
    np.testing.assert_allclose(run.steady_state[:3], [0.1, 0.0, 0.0], atol=1e-12)
    assert np.max(np.abs(run.states[:3, -1] - [0.1, 0.0, 0.0])) < 1e-5
    plain = simulate_digital(sc, result, implementation, feedforward=False, **kwargs)
    assert plain.steady_state[0] == pytest.approx(0.1167, abs=1e-4)
    np.testing.assert_allclose(plain.states[:3, -1], plain.steady_state[:3], atol=1e-5)


def test_discrete_integrators_hold_the_reference_under_a_constant_disturbance(observer_config):
    from flexsat.design.observer import observer_controller
    from flexsat.sim.closed_loop import Disturbance

    loaded = study.load(observer_config, overrides={"design": {"integral": True}})
    sc, imp = loaded.spacecraft, loaded.implementation
    integral = design(sc, loaded.design)
    plain = design(sc, study.load(observer_config).design)
    disturbance = Disturbance(constant=np.array([1e-3, -5e-4, 2e-4]))
    kwargs = {"t_final": 600.0, "reference": [0.1, 0.0, 0.0], "nonlinear": False,
              "saturation": False, "disturbance": disturbance}  # fmt: skip
    without = simulate_digital(sc, plain, imp, **kwargs)
    assert np.max(np.abs(without.states[:3, -1] - [0.1, 0.0, 0.0])) > 1e-5
    run = simulate_digital(sc, integral, imp, **kwargs)
    assert run.stable and run.closed_loop_eigenvalues.size == 14 + 3 + 3
    np.testing.assert_array_equal(run.integral_gain, integral.integral_gain)
    assert np.max(np.abs(run.states[:3, -1] - [0.1, 0.0, 0.0])) < 1e-9
    # through the observer, on the star tracker's angles: within the sensor noise (5 arcsec)
    observer = observer_controller(sc, integral, imp, loaded.sensors)
    flown = simulate_digital(sc, integral, imp, observer=observer, **kwargs)
    assert flown.stable and observer.eigenvalues.size == 2 * 14 + 3 + 3
    assert np.max(np.abs(flown.states[:3, -1] - [0.1, 0.0, 0.0])) < 1e-4
    with pytest.raises(InputError, match="disagree on integral action"):
        simulate_digital(sc, plain, imp, observer=observer, **kwargs)


def test_a_digital_slew_converges_to_the_continuous_one(eosat, eosat_slew):
    # The flight software reads the slew's x_ref and u_ff at each sample; on the linear model
    # the sampled run approaches the continuous tracking law's as T -> 0, at first order in T
    # (the command and the schedule held over a sample).
    sc, result = eosat
    options = study.load(eosat_slew).simulation
    slew = options.manoeuvre(sc)
    assert slew.duration == pytest.approx(45.09, abs=0.01)
    kwargs = {"t_final": 80.0, "reference": slew, "nonlinear": False, "saturation": False}
    errors = []
    for period in (0.04, 0.01):
        run = simulate_digital(sc, result, ImplementationOptions(period), **kwargs)
        exact = simulate(sc, result, dt=period, rtol=1e-10, atol=1e-12, **kwargs)
        np.testing.assert_array_equal(run.time, exact.time)
        np.testing.assert_allclose(run.reference_angles, exact.reference_angles, atol=1e-15)
        errors.append(np.max(np.abs(run.states[:3] - exact.states[:3])))
    assert errors[1] < 2e-6
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)
    # a step as three angles or as a (times, angles) table is still understood
    step = simulate_digital(sc, result, ImplementationOptions(0.1), t_final=2.0,
                            reference=(0.1, 0.0, 0.0), nonlinear=False)  # fmt: skip
    assert step.reference_angles[0, -1] == 0.1
