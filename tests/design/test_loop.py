"""The controller that flies (flexsat.design.loop): every loop against python-control.

Cross-checks: each loop's closed-loop eigenvalues against the poles of python-control's
``feedback`` of the plant and the controller as ``StateSpace`` objects (the digital plant
rebuilt from python-control's ``c2d``: the ``sampled_plant`` fixture of tests/conftest.py);
separation (state-feedback loop and filter); the continuous Kalman gain against scipy's
Riccati solver; the discrete integrators' eigenvalues beside ``e^{lambda T}``; Table 3 on the
whole loop. The config is the small observer case of ``tests/conftest.py`` (paper.toml with
damped panels, star tracker and gyros, 10 Hz with 20 ms delay).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from flexsat import ConfigError, InputError, study
from flexsat.design import design
from flexsat.design.digital import digital_loop
from flexsat.design.loop import loop_controller, loop_decoupling, study_controller
from flexsat.design.observer import kalman_gain, measurement_matrix, observer_controller


def _match(ours: np.ndarray, theirs: np.ndarray) -> float:
    """Largest distance, relative to max(1, |z|), from each of ``ours`` to the nearest of
    ``theirs`` (and back: the two sets must be the same size)."""
    assert ours.size == theirs.size
    d = np.abs(ours[:, None] - theirs[None, :]) / np.maximum(1.0, np.abs(ours))[:, None]
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


@pytest.fixture(scope="module")
def cases(observer_config):
    loaded = study.load(observer_config)
    with_integral = study.load(observer_config, overrides={"design": {"integral": True}})
    return {
        False: (loaded, design(loaded.spacecraft, loaded.design)),
        True: (with_integral, design(with_integral.spacecraft, with_integral.design)),
    }


@pytest.mark.parametrize("integral", [False, True])
@pytest.mark.parametrize("digital", [False, True])
@pytest.mark.parametrize("observer", [False, True])
def test_every_loop_is_python_controls_feedback(cases, sampled_plant, integral, digital, observer):
    loaded, result = cases[integral]
    sc = loaded.spacecraft
    ctrl = loop_controller(
        sc,
        result,
        sensors=loaded.sensors if observer else None,
        implementation=loaded.implementation if digital else None,
    )
    assert ctrl.feedback == ("observer" if observer else "state")
    assert ctrl.integral is integral and ctrl.digital is digital
    a, b = sc.state_matrices()
    c = measurement_matrix(sc) if observer else np.eye(a.shape[0])
    np.testing.assert_array_equal(ctrl.measurement, c)
    if digital:
        imp = loaded.implementation
        plant = sampled_plant(a, b, c, imp.sample_time, imp.delay)
    else:
        plant = control.ss(a, b, c, 0)
    law = ctrl.system()
    assert law.dt == plant.dt
    poles = control.feedback(plant, law, sign=1).poles()
    assert _match(ctrl.eigenvalues(a, b), poles) <= 1e-9
    if not digital and not observer:
        # the design's own closed loop (Design.closed_loop(): with the integrators if any)
        assert _match(ctrl.eigenvalues(a, b), result.closed_loop().poles()) <= 1e-9


def test_separation_continuous_and_digital(cases):
    loaded, result = cases[True]
    sc = loaded.spacecraft
    a, b = sc.state_matrices()
    continuous = loop_controller(sc, result, sensors=loaded.sensors)
    expected = np.concatenate([result.closed_loop_eigenvalues, continuous.observer_eigenvalues])
    assert _match(continuous.eigenvalues(a, b), expected) <= 1e-9
    digital = study_controller(loaded, result, digital=True)
    state = digital_loop(sc, result, loaded.implementation)
    # the controller's copy of the previous command: three more eigenvalues at z = 0
    expected = np.concatenate([state.eigenvalues, digital.observer_eigenvalues, np.zeros(3)])
    assert _match(digital.eigenvalues(a, b), expected) <= 1e-8
    # observer_controller's own (minimal) loop with the integrators: the same but the zeros
    minimal = observer_controller(sc, result, loaded.implementation, loaded.sensors)
    assert minimal.stable
    assert _match(minimal.eigenvalues, expected[:-3]) <= 1e-8


def test_discrete_integrators_near_the_continuous_request(cases):
    loaded, result = cases[True]
    imp = loaded.implementation
    loop = digital_loop(loaded.spacecraft, result, imp)
    assert loop.stable and loop.eigenvalues.size == 14 + 3 + 3
    # each slow continuous eigenvalue (|lambda| T < 0.1, integrators included) lands near
    # e^{lambda T}: the forward-Euler integrators and the delay move it a little (the paper's
    # fast yaw mode, |lambda| T ~ 0.3, is moved 17 %: 10 Hz is slow for it)
    slow = result.closed_loop_eigenvalues[
        np.abs(result.closed_loop_eigenvalues) * imp.sample_time < 0.1
    ]
    assert slow.size >= 6
    requested = np.exp(slow * imp.sample_time)
    d = np.abs(requested[:, None] - loop.eigenvalues[None, :]).min(axis=1)
    assert np.max(d / np.abs(requested)) < 5e-3


def test_continuous_kalman_gain_solves_the_riccati_equation(cases):
    loaded, _ = cases[False]
    sc, sensors = loaded.spacecraft, loaded.sensors
    gain, noise = kalman_gain(sc, sensors)
    a, b = sc.state_matrices()
    c = measurement_matrix(sc)
    held = 1.0 / sensors.star_tracker_rate
    w = sensors.process_noise**2 * held * b @ b.T
    v = np.diag(noise**2)
    np.testing.assert_allclose(noise[:3] ** 2, sensors.star_tracker_noise**2 * held)
    np.testing.assert_allclose(noise[3:] ** 2, sensors.angle_random_walk**2)
    p = scipy.linalg.solve_continuous_are(a.T, c.T, w, v)
    np.testing.assert_allclose(gain, p @ c.T @ np.linalg.inv(v), rtol=1e-6, atol=1e-12)
    assert np.all(np.linalg.eigvals(a - gain @ c).real < 0)


def test_table_3_on_the_whole_loop(cases):
    loaded, result = cases[False]
    sc = loaded.spacecraft
    continuous = loop_decoupling(sc, result, study_controller(loaded, result))
    assert [(c.mode, c.source) for c in continuous] == [
        (c.mode, c.source) for c in result.decoupling
    ]
    # separation: the attitude eigenvectors' plant part is the state feedback's
    for c in continuous:
        assert c.whole_loop == pytest.approx(c.state_feedback, rel=1e-6, abs=1e-12)
    # in z, on x_k: near the continuous design's (sampling and delay move them a little)
    digital = loop_decoupling(sc, result, study_controller(loaded, result, digital=True))
    for c in digital:
        assert abs(c.eigenvalue) < 1
        assert c.whole_loop == pytest.approx(c.state_feedback, rel=0.2, abs=1e-3)


def test_undamped_panels_have_no_observer_and_the_error_names_the_file(tmp_path):
    config = tmp_path / "undamped.toml"
    sensors = "\n[sensors]\nstar_tracker = { noise = 5.0, rate = 10.0 }\n"
    sensors += "gyro = { angle_random_walk = 1e-6 }\n"
    config.write_text(study.bundled_example("paper.toml").read_text() + sensors)
    loaded = study.load(config)
    result = design(loaded.spacecraft, loaded.design)
    with pytest.raises(InputError, match="no steady-state Kalman filter"):
        loop_controller(loaded.spacecraft, result, sensors=loaded.sensors)
    with pytest.raises(ConfigError, match=r"undamped\.toml: sensors: no steady-state Kalman"):
        study_controller(loaded, result)
