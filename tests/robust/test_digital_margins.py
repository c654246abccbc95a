"""The sampled loop's margins (``loop_margins(..., implementation=)``) against independent
computations.

The discrete plant is rebuilt here without :func:`flexsat.sim.sampled.delayed_zoh`: two
python-control ``c2d`` zero-order holds, over ``T - delay`` and over ``delay``, composed into
``x_{k+1} = Phi x_k + Gamma0 u_k + Gamma1 u_{k-1}``. Each wheel-torque loop broken with the
other two closed is then a SISO discrete ``control.StateSpace``; its response on a dense grid
of ``e^{j omega T}`` (python-control's ``frequency_response``) gives the gain and phase
crossings by interpolation, python-control's ``stability_margins`` the margins of the small
random case (on the loop's frequency response: its polynomial route for discrete loops in
python-control 0.10.2 reports a gain crossing where |l| is 0.58, found while writing this), and
python-control's ``disk_margins`` the disk margins (SLICOT AB13MD for the multiloop one). The
delay margin's meaning is checked on the loop itself: k whole samples of added delay (z^-k)
keep it stable up to ``delay_margin_whole_samples``, one more destabilises it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from flexsat import study as studies
from flexsat.design import design
from flexsat.design.digital import ImplementationOptions, digital_loop
from flexsat.robust import margins
from flexsat.robustness import digital_plant, loop_margins
from flexsat.spacecraft import build, perturb

ROOT = Path(__file__).resolve().parents[2]
EOSAT = ROOT / "examples" / "eosat.toml"
SRC = ROOT / "src"


def _sampled(a: np.ndarray, b: np.ndarray, period: float, delay: float):
    """(A, B, C) of the sampled plant on [x_k, u_{k-1}], from python-control's c2d."""
    n, m = b.shape
    whole = control.ss(a, b, np.eye(n), np.zeros((n, m)))
    if delay == 0:
        late = control.c2d(whole, period, "zoh")
        return late.A, late.B, np.eye(n)
    late = control.c2d(whole, period - delay, "zoh")
    early = control.c2d(whole, delay, "zoh")
    phi, gamma0, gamma1 = late.A @ early.A, late.B, late.A @ early.B
    big_a = np.block([[phi, gamma1], [np.zeros((m, n + m))]])
    big_b = np.vstack([gamma0, np.eye(m)])
    return big_a, big_b, np.hstack([np.eye(n), np.zeros((n, m))])


def _broken(big_a, big_b, c, gain, i, period) -> control.StateSpace:
    """Channel i's loop (negative-feedback sense, -K_i P), the other channels closed."""
    rest = [j for j in range(gain.shape[0]) if j != i]
    closed = big_a + big_b[:, rest] @ gain[rest] @ c
    return control.ss(closed, big_b[:, [i]], -gain[[i]] @ c, 0, period)


def _crossings(loop: control.StateSpace, period: float):
    """Gain crossing (frequency, phase margin deg) and phase crossings (frequency, gain change
    dB) of a SISO discrete loop, interpolated on a dense grid up to the Nyquist frequency."""
    omega = np.geomspace(1e-4, np.pi / period, 400_000)
    response = np.asarray(control.frequency_response(loop, omega).complex).ravel()
    size = np.abs(response) - 1.0
    gain_crossings = []
    for k in np.flatnonzero(np.sign(size[:-1]) != np.sign(size[1:])):
        w = omega[k] - size[k] * (omega[k + 1] - omega[k]) / (size[k + 1] - size[k])
        phase = np.angle(np.interp(w, omega[k : k + 2], response[k : k + 2]))
        gain_crossings.append((w, np.degrees(np.pi - abs(phase))))
    imag = response.imag
    phase_crossings = []
    for k in np.flatnonzero(np.sign(imag[:-1]) != np.sign(imag[1:])):
        t = imag[k] / (imag[k] - imag[k + 1])
        real = response[k].real + t * (response[k + 1].real - response[k].real)
        if real < 0:
            w = omega[k] + t * (omega[k + 1] - omega[k])
            phase_crossings.append((w, -20 * np.log10(-real)))
    # at the Nyquist frequency z = -1 and l is real
    nyquist = complex(loop(-1.0))
    if nyquist.real < 0 and abs(nyquist.imag) < 1e-9 * abs(nyquist):
        phase_crossings.append((np.pi / period, -20 * np.log10(-nyquist.real)))
    return gain_crossings, phase_crossings


def _stable_with_extra_delay(big_a, big_b, c, gain, i, samples):
    """Whether the loop stays inside the unit circle with z^-samples added in channel i."""
    n_plant = big_a.shape[0]
    m = gain.shape[0]
    size = n_plant + samples
    a = np.zeros((size, size))
    a[:n_plant, :n_plant] = big_a
    rest = [j for j in range(m) if j != i]
    a[:n_plant, :n_plant] += big_b[:, rest] @ gain[rest] @ c
    if samples == 0:
        a[:n_plant, :n_plant] += big_b[:, [i]] @ gain[[i]] @ c
    else:
        # shift register: s_1 <- K_i x, s_{j+1} <- s_j, channel i gets s_samples
        a[n_plant, :n_plant] = gain[i] @ c
        for j in range(1, samples):
            a[n_plant + j, n_plant + j - 1] = 1.0
        a[:n_plant, size - 1] = big_b[:, i]
    return bool(np.max(np.abs(np.linalg.eigvals(a))) < 1.0)


@pytest.fixture(scope="module")
def eosat():
    loaded = studies.load(EOSAT)
    assert loaded.implementation is not None
    found = design(loaded.spacecraft, loaded.design)
    nominal = {p.name: p.nominal for p in loaded.robustness.parameters}
    plant = build(perturb(loaded.config.params, nominal)).linearize()
    imp = loaded.implementation
    result = loop_margins(
        loaded.config.params, found, loaded.robustness, implementation=imp, name="eosat"
    )
    big = _sampled(np.asarray(plant.A), np.asarray(plant.B), imp.sample_time, imp.delay)
    return {"result": result, "gain": found.gain, "big": big, "imp": imp, "loaded": loaded}


def test_the_digital_plant_is_python_controls_zoh(eosat):
    loaded, imp = eosat["loaded"], eosat["imp"]
    nominal = {p.name: p.nominal for p in loaded.robustness.parameters}
    plant = build(perturb(loaded.config.params, nominal)).linearize()
    sampled = digital_plant(plant, imp)
    big_a, big_b, c = eosat["big"]
    assert sampled.dt == imp.sample_time
    np.testing.assert_allclose(sampled.A, big_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sampled.B, big_b, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sampled.C, c)


def test_eosat_loop_at_a_time_margins_match_a_frequency_sweep(eosat):
    result, gain, imp = eosat["result"], eosat["gain"], eosat["imp"]
    big_a, big_b, c = eosat["big"]
    period = imp.sample_time
    assert result.stable and result.margins.dt == period
    channels = result.margins.classical["input"].channels
    assert [ch.name for ch in channels] == ["Tx", "Ty", "Tz"]
    for i, ch in enumerate(channels):
        loop = _broken(big_a, big_b, c, gain, i, period)
        gains, phases = _crossings(loop, period)
        omega = np.geomspace(1e-4, np.pi / period, 50_000)
        _, pm, _, _, wgc, _ = control.stability_margins(control.frequency_response(loop, omega))
        assert ch.phase_margin_deg == pytest.approx(pm, rel=1e-5)
        assert ch.phase_margin_frequency == pytest.approx(wgc, rel=1e-5)
        # the smallest phase margin over the gain crossings, and its delay margin
        w_pm, pm = min(gains, key=lambda g: abs(g[1]))
        assert ch.phase_margin_deg == pytest.approx(pm, rel=1e-5)
        assert ch.phase_margin_frequency == pytest.approx(w_pm, rel=1e-5)
        delay = min(np.radians(p) / w for w, p in gains)
        assert ch.delay_margin_s == pytest.approx(delay, rel=1e-5)
        assert ch.delay_margin_samples == pytest.approx(delay / period, rel=1e-5)
        # the upper gain margin: the smallest gain increase over the phase crossings (the
        # sampled loop has one near the Nyquist frequency, where the continuous loop has none)
        ups = [g for _, g in phases if g > 0]
        assert ch.gain_margin_upper_db == pytest.approx(min(ups), rel=1e-4)
        assert np.isfinite(ch.gain_margin_upper_db)
        # sampling and the 20 ms delay cost phase: less than the continuous loop's margin
        assert 40.0 < ch.phase_margin_deg < 64.7


def test_whole_samples_of_added_delay(eosat):
    result, gain = eosat["result"], eosat["gain"]
    big_a, big_b, c = eosat["big"]
    for i, ch in enumerate(result.margins.classical["input"].channels):
        k = ch.delay_margin_whole_samples
        assert k == int(np.ceil(ch.delay_margin_samples)) - 1 and k >= 10
        assert _stable_with_extra_delay(big_a, big_b, c, gain, i, k)
        assert not _stable_with_extra_delay(big_a, big_b, c, gain, i, k + 1)


def test_eosat_disk_margins_match_python_control(eosat):
    pytest.importorskip("slycot")  # python-control's MIMO disk margin calls SLICOT AB13MD
    result, gain, imp = eosat["result"], eosat["gain"], eosat["imp"]
    big_a, big_b, c = eosat["big"]
    period = imp.sample_time
    disk = result.margins.disk["input"]
    omega = np.geomspace(1e-4, np.pi / period * (1 - 1e-9), 3000)
    for i, channel in enumerate(disk.channels):
        loop = _broken(big_a, big_b, c, gain, i, period)
        grid, _, _ = control.disk_margins(loop, omega)
        assert channel.alpha <= grid.min() * (1 + 1e-6)
        assert grid.min() == pytest.approx(channel.alpha, rel=1e-3)
    w0 = disk.multiloop.frequency
    dense = np.union1d(omega[::10], np.geomspace(w0 / 1.2, min(w0 * 1.2, omega[-1]), 61))
    loop = control.ss(big_a, big_b, -gain @ c, 0, period)
    grid, _, _ = control.disk_margins(loop, dense)
    assert disk.multiloop.alpha <= grid.min() * (1 + 1e-4)
    assert grid.min() == pytest.approx(disk.multiloop.alpha, rel=1e-3)
    # at the sampled states: loop-at-a-time in each of the 18 channels
    output = result.margins.disk["output"]
    grid_o = []
    for j in range(c.shape[0]):
        rest = [r for r in range(c.shape[0]) if r != j]
        # close the other state channels: x_rest fed back through -K
        closed = big_a + big_b @ gain[:, rest] @ c[rest]
        siso = control.ss(closed, (big_b @ -gain)[:, [j]], c[[j]], 0, period)
        # a coarse grid, dense around the peak flexsat reports (panel modes are sharp)
        w0 = output.channels[j].frequency
        local = np.geomspace(w0 / 1.05, min(w0 * 1.05, omega[-1]), 2001)
        grid_o.append(control.disk_margins(siso, np.union1d(omega[::3], local))[0].min())
    alphas = np.array([ch.alpha for ch in output.channels])
    assert np.all(alphas <= np.array(grid_o) * (1 + 1e-6))
    np.testing.assert_allclose(alphas, grid_o, rtol=1e-3)


def test_a_random_small_loop_matches_python_control():
    rng = np.random.default_rng(20261223)
    n, m = 4, 2
    a = rng.normal(size=(n, n))
    b = rng.normal(size=(n, m))
    k_lqr, _, _ = control.lqr(a, b, np.eye(n), np.eye(m))
    gain = -np.asarray(k_lqr)  # positive feedback u = K x
    period, delay = 0.05, 0.013
    imp = ImplementationOptions(period, delay=delay)
    plant = control.ss(a, b, np.eye(n), np.zeros((n, m)), inputs=["u1", "u2"])
    found = margins(digital_plant(plant, imp), gain, feedback="positive", locations=("input",))
    assert found.stable and found.dt == period
    big_a, big_b, c = _sampled(a, b, period, delay)
    for i, ch in enumerate(found.classical["input"].channels):
        loop = _broken(big_a, big_b, c, gain, i, period)
        # python-control's margins on the loop's frequency response (its polynomial route
        # for discrete loops, 0.10.2, reports a gain crossing where |l| = 0.58 here)
        omega = np.geomspace(1e-3, np.pi / period, 20_000)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frequency_response(loop, omega))
        gains, phases = _crossings(loop, period)
        w_pm, pm_sweep = min(gains, key=lambda g: abs(g[1]))
        assert ch.phase_margin_deg == pytest.approx(pm, rel=1e-5)
        assert ch.phase_margin_deg == pytest.approx(pm_sweep, rel=1e-5)
        assert ch.phase_margin_frequency == pytest.approx(w_pm, rel=1e-5)
        assert ch.phase_margin_frequency == pytest.approx(wgc, rel=1e-5)
        assert ch.delay_margin_s == pytest.approx(np.radians(pm) / wgc, rel=1e-5)
        # python-control's gain margin is the phase crossing nearest 0 dB, either side
        nearest = min(
            (g for g in (ch.gain_margin_upper_db, ch.gain_margin_lower_db) if np.isfinite(g)),
            key=abs,
        )
        assert nearest == pytest.approx(20 * np.log10(gm), rel=1e-5)
        assert sorted(g for _, g in phases) == pytest.approx(
            sorted(g for _, g in ch.phase_crossings), rel=1e-4
        )
        grid, _, _ = control.disk_margins(loop, omega)
        disk = found.disk["input"].channels[i].alpha
        assert disk <= grid.min() * (1 + 1e-6) and grid.min() == pytest.approx(disk, rel=1e-4)
        assert wpc > 0


def test_integral_action_is_the_loop_with_the_discrete_integrators():
    loaded = studies.load(EOSAT, overrides={"design": {"integral": True}})
    found = design(loaded.spacecraft, loaded.design)
    assert found.integral_gain is not None
    imp = ImplementationOptions(0.1, delay=0.02)
    result = loop_margins(loaded.config.params, found, implementation=imp)
    assert result.stable and "attitude-error integrators" in result.loop
    assert result.controller.integral and result.controller.a.shape == (3, 3)
    # the margins' closed loop is the digital loop with the integrators
    expected = digital_loop(loaded.spacecraft, found, imp).eigenvalues
    poles = np.asarray(result.margins.closed_loop_poles)
    assert poles.size == expected.size == 18 + 3 + 3
    gaps = np.abs(poles[:, None] - expected[None, :]).min(axis=1)
    assert gaps.max() <= 1e-9


def test_flexsat_margins_json_has_the_digital_loop():
    env = dict(os.environ, PYTHONPATH=str(SRC))
    done = subprocess.run(
        [sys.executable, "-m", "flexsat", "margins", str(EOSAT), "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)  # one JSON document, nothing else on stdout
    digital = document["digital"]
    assert document["dt"] is None and digital["dt"] == 0.1
    assert digital["sample_time"] == 0.1 and digital["delay"] == 0.02
    assert digital["stable"] and digital["spectral_radius"] < 1
    channels = digital["input"]["classical"]["channels"]
    assert [ch["name"] for ch in channels] == ["Tx", "Ty", "Tz"]
    for ch in channels:
        assert ch["delay_margin_samples"] == pytest.approx(ch["delay_margin_s"] / 0.1)
        assert ch["delay_margin_whole_samples"] >= 10
    continuous = document["input"]["classical"]["channels"]
    assert all(
        d["phase_margin_deg"] < c["phase_margin_deg"]
        for d, c in zip(channels, continuous, strict=True)
    )
    # the loop that flies: eosat's [sensors] make it the observer-based controller's
    assert digital["input"]["disk"]["multiloop"]["alpha"] > 0.5
    assert "observer-based" in digital["loop"] and "digital" in digital["loop"]
    assert "observer-based" in document["loop"] and "continuous" in document["loop"]
    assert len(document["observer_eigenvalues"]) == 18
