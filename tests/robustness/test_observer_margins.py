"""Issue 14's done-when on eosat: star tracker + gyros, the observer-based controller at 10 Hz
with 20 ms delay: stable, its attitude eigenvalues where the continuous design asked (within the
emulation's stated error), margins equal to python-control's within 1e-3 on the OBSERVER loop
(broken at the plant input, continuous and digital), and a 0.5 rad slew within the wheel limits
with less than 5 % overshoot.

The plant is rebuilt here (continuous ``control.ss``; the sampled one from two python-control
``c2d`` zero-order holds), closed by the controller as a python-control ``StateSpace``; each
wheel-torque loop broken with the other two closed is python-control's ``feedback`` of the
series connection. python-control's ``stability_margins`` runs on the loop's frequency
response (its polynomial route is wrong for some discrete loops in 0.10.2) and
``disk_margins`` (SLICOT AB13MD for the multiloop one) on a grid dense around the peaks.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from flexsat import study
from flexsat.design import design
from flexsat.design.loop import study_controller
from flexsat.design.observer import observer_controller
from flexsat.robustness import loop_margins
from flexsat.sim import step_metrics
from flexsat.sim.digital import simulate_digital
from flexsat.sim.references import slew_profile
from flexsat.spacecraft import build, perturb

EOSAT = study.bundled_example("eosat.toml")


@pytest.fixture(scope="module")
def eosat(sampled_plant):
    loaded = study.load(EOSAT)
    sc = loaded.spacecraft
    result = design(sc, loaded.design)
    nominal = {p.name: p.nominal for p in loaded.robustness.parameters}
    a, b = build(perturb(loaded.config.params, nominal)).state_matrices()
    loops = {}
    for digital in (False, True):
        ctrl = study_controller(loaded, result, digital=digital)
        found = loop_margins(loaded.config.params, ctrl, loaded.robustness, name=sc.name)
        imp = loaded.implementation
        plant = (
            sampled_plant(a, b, ctrl.measurement, imp.sample_time, imp.delay)
            if digital
            else control.ss(a, b, ctrl.measurement, 0)
        )
        loops[digital] = (ctrl, found, plant)
    return loaded, result, loops


def _grid(found, period: float | None, points: int = 1500) -> np.ndarray:
    high = np.pi / period * (1 - 1e-9) if period else 1e3
    omega = [np.geomspace(1e-4, high, points)]
    for ch in found.margins.classical["input"].channels:
        for w in (ch.phase_margin_frequency, *(f for f, _ in ch.phase_crossings)):
            if w and np.isfinite(w):
                omega.append(np.geomspace(w / 1.02, min(w * 1.02, high), 201))
    disk = found.margins.disk["input"]
    for w in (*(ch.frequency for ch in disk.channels), disk.multiloop.frequency):
        if np.isfinite(w) and w > 0:
            omega.append(np.geomspace(w / 1.02, min(w * 1.02, high), 201))
    return np.unique(np.concatenate(omega))


@pytest.mark.parametrize("digital", [False, True])
def test_observer_loop_margins_equal_python_controls(eosat, digital):
    _, _, loops = eosat
    ctrl, found, plant = loops[digital]
    assert ctrl.feedback == "observer" and ctrl.digital is digital
    assert found.stable and "observer-based" in found.loop
    period = plant.dt if digital else None
    law = ctrl.system()
    series = control.series(plant, law)  # u -> the controller's command, K P
    omega = _grid(found, period)
    channels = found.margins.classical["input"].channels
    assert [ch.name for ch in channels] == ["Tx", "Ty", "Tz"]
    for i, ch in enumerate(channels):
        others = np.diag([0.0 if j == i else 1.0 for j in range(3)])
        closed = control.feedback(series, others, sign=1)
        loop = -closed[i, i]  # python-control's negative-feedback sense
        response = control.frequency_response(loop, omega)
        gm, pm, _, _, wgc, _ = control.stability_margins(response)
        assert ch.phase_margin_deg == pytest.approx(pm, rel=1e-3)
        assert ch.phase_margin_frequency == pytest.approx(wgc, rel=1e-3)
        assert ch.delay_margin_s == pytest.approx(np.radians(pm) / wgc, rel=1e-3)
        # python-control's frequency-response margins miss a phase crossing at omega = 0 (a
        # negative DC gain, the loop's lower gain margin here): that one against l(0)
        crossings = [(w, g) for w, g in ch.phase_crossings if w > 0]
        for w, g in ch.phase_crossings:
            if w == 0:
                dc = complex(loop(1.0 if digital else 0.0))
                assert dc.real < 0 and abs(dc.imag) <= 1e-9 * abs(dc)
                assert g == pytest.approx(-20 * np.log10(-dc.real), rel=1e-6)
        if crossings:
            nearest = min((g for _, g in crossings), key=abs)
            assert nearest == pytest.approx(20 * np.log10(gm), rel=1e-3)
        else:
            assert gm == np.inf
        pytest.importorskip("slycot")
        grid, _, _ = control.disk_margins(loop, omega)
        alpha = found.margins.disk["input"].channels[i].alpha
        assert alpha <= grid.min() * (1 + 1e-6)
        assert grid.min() == pytest.approx(alpha, rel=1e-3)
    multiloop = found.margins.disk["input"].multiloop
    grid, _, _ = control.disk_margins(-series, omega)
    assert multiloop.alpha <= grid.min() * (1 + 1e-4)
    assert grid.min() == pytest.approx(multiloop.alpha, rel=1e-3)


def test_observer_loop_at_10_hz_is_stable_and_flies_a_half_radian_slew(eosat):
    loaded, result, loops = eosat
    sc, imp = loaded.spacecraft, loaded.implementation
    assert (imp.sample_time, imp.delay) == (0.1, 0.02)
    ctrl, _, _ = loops[True]
    a, b = sc.state_matrices()
    z = ctrl.eigenvalues(a, b)
    assert np.max(np.abs(z)) < 1
    # the attitude modes where the continuous design asked, within the emulation's stated
    # error (DigitalMode.relative_error, in z), and exactly those of the sampled state feedback
    observer = observer_controller(sc, result, imp, loaded.sensors)
    for mode in observer.state_feedback.modes:
        assert mode.relative_error < 2e-3
        assert np.min(np.abs(z - mode.obtained)) <= 1e-8 * abs(mode.obtained)
    # on the linear model (exact at the samples; the nonlinear 0.5 rad slew under state
    # feedback is tests/sim/test_tracking.py's, and the observer's nonlinear step
    # tests/design/test_observer.py's), with the sensor noise and the gyro bias
    slew = slew_profile(sc, [0.5, 0.0, 0.0])
    run = simulate_digital(
        sc, result, imp, t_final=200.0, reference=slew, observer=observer,
        sensors=loaded.sensors, nonlinear=False,
    )  # fmt: skip
    metrics = step_metrics(run)
    assert run.stable and metrics.overshoot[0] < 5.0
    assert abs(run.states[0, -1] - 0.5) < 1e-5
    assert np.max(np.abs(run.wheel_torque)) < np.min(sc.wheels.max_torque)
    assert np.max(np.abs(run.wheel_momentum)) < np.min(sc.wheels.max_momentum)
