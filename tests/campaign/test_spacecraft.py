"""The spacecraft evaluator: [campaign] parsing, closed-loop metrics against python-control."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

from flexsat import ConfigError, spacecraft
from flexsat.campaign import Sampler, TruncatedNormal, Uniform
from flexsat.campaign.evaluate import SpacecraftContext, band_split, evaluate
from flexsat.campaign.settings import Requirements, absolute_distributions, parse_campaign

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

SECTION = {
    "samples": 50,
    "seed": 11,
    "parameters": {
        "hub.inertia.x": {
            "distribution": "truncated_normal",
            "mean": 1.0,
            "std": 0.05,
            "low": 0.85,
            "high": 1.15,
            "relative": True,
        },
        "panels.bending_stiffness": {
            "distribution": "uniform",
            "low": 0.8,
            "high": 1.2,
            "relative": True,
        },
        "panels.damping_ratio": {"distribution": "uniform", "low": 0.001, "high": 0.01},
    },
    "requirements": {"min_attitude_damping": 0.5, "min_panel_damping": 0.005},
}


@pytest.fixture(scope="module")
def minisat():
    return spacecraft.load(EXAMPLES / "minisat.toml")


def pd_gain(sc, bandwidth: float = 0.2) -> np.ndarray:
    """A collocated PD attitude loop, u = -J (w^2 angle + 2 w rate) per axis."""
    nq = sc.n_coordinates
    inertia = np.diag(sc.mass)[:3]
    gain = np.zeros((3, 2 * nq))
    gain[:, :3] = -np.diag(inertia * bandwidth**2)
    gain[:, nq : nq + 3] = -np.diag(2 * inertia * bandwidth)
    return gain


def test_parse_campaign_reads_the_section() -> None:
    settings = parse_campaign(SECTION)
    assert settings.samples == 50 and settings.seed == 11 and settings.compute == "eigenvalues"
    assert settings.parameters["hub.inertia.x"].relative
    assert settings.parameters["hub.inertia.x"].distribution == TruncatedNormal(
        1.0, 0.05, 0.85, 1.15
    )
    assert settings.requirements == Requirements(min_attitude_damping=0.5, min_panel_damping=0.005)


def test_report_samples_caps_the_study_not_the_campaign(tmp_path) -> None:
    # flexsat run's report runs min(samples, report_samples); default by what is computed
    assert parse_campaign(SECTION).study_samples == 50
    big = {**SECTION, "samples": 20_000}
    assert parse_campaign(big).study_samples == 10_000
    assert (
        parse_campaign({**big, "compute": "manoeuvre", "requirements": {}}).study_samples == 2_000
    )
    assert parse_campaign({**big, "report_samples": 300}).study_samples == 300
    assert parse_campaign({**SECTION, "report_samples": 300}).study_samples == 50
    # and it is not part of the campaign's identity: a folder stays resumable
    from flexsat.campaign import build_campaign

    text = (EXAMPLES / "minisat.toml").read_text()
    capped = tmp_path / "capped.toml"
    capped.write_text(text.replace("samples = 10000", "samples = 10000\nreport_samples = 7", 1))
    assert build_campaign(capped)[0].hash == build_campaign(EXAMPLES / "minisat.toml")[0].hash


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"compute": "fly"}, r"campaign\.compute = 'fly': must be one of"),
        ({"seed": -3}, r"campaign\.seed = -3: must be at least 0"),
        (
            {"parameters": {"hub.mass": {"distribution": "uniform", "low": 1, "high": 2}}},
            r'campaign\.parameters\."hub\.mass".*unknown parameter',
        ),
        (
            {"parameters": {"orbit.rate": {"distribution": "normal", "mean": 1.0}}},
            r'campaign\.parameters\."orbit\.rate"\.std: missing required key',
        ),
        (
            {"requirements": {"max_settling_time": 100.0}},
            r"campaign\.requirements\.max_settling_time = 100\.0: needs a manoeuvre",
        ),
        ({"requirements": {"min_attitude_damping": 2.0}}, r"must be at most 1"),
        ({"spread": 1}, r"campaign\.spread = 1: unknown key"),
        ({"report_samples": 0}, r"campaign\.report_samples = 0: must be at least 1"),
    ],
)
def test_parse_campaign_errors_name_key_and_value(change, message) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_campaign({**SECTION, **change}, source="x.toml")


def test_relative_spreads_scale_with_the_nominal(minisat) -> None:
    distributions = absolute_distributions(parse_campaign(SECTION), minisat.params)
    assert distributions["hub.inertia.x"] == TruncatedNormal(
        14.11, 0.05 * 14.11, 0.85 * 14.11, 1.15 * 14.11
    )
    assert distributions["panels.bending_stiffness"] == Uniform(0.8 * 1.3e3, 1.2 * 1.3e3)
    zero = {
        "panels.damping_ratio": {"distribution": "uniform", "low": 0.5, "high": 2, "relative": True}
    }
    with pytest.raises(ConfigError, match="nominal value is 0"):
        absolute_distributions(parse_campaign({**SECTION, "parameters": zero}), minisat.params)


def test_band_split_separates_attitude_from_panel_modes(minisat) -> None:
    a, b = minisat.state_matrices()
    split = band_split(a, b, pd_gain(minisat))
    # PD attitude modes near 0.2 rad/s; the slowest panel mode is the clamped 27.7 rad/s bending.
    assert 0.3 < split < 27.0


def test_eigenvalue_metrics_match_python_control_sample_by_sample(minisat) -> None:
    settings = parse_campaign(SECTION)
    sampler = Sampler(absolute_distributions(settings, minisat.params), seed=settings.seed)
    a, b = minisat.state_matrices()
    gain = pd_gain(minisat)
    context = SpacecraftContext(
        minisat.params, gain, "eigenvalues", settings.requirements, band_split(a, b, gain)
    )
    parameters = sampler.draw(np.arange(12))
    metrics = evaluate(parameters, context)
    for i in range(12):
        sc = spacecraft.build(
            spacecraft.perturb(minisat.params, {k: v[i] for k, v in parameters.items()})
        )
        a_i, b_i = sc.state_matrices()
        closed = control.ss(a_i + b_i @ gain, b_i, np.eye(a_i.shape[0]), 0)
        wn, zeta, poles = control.damp(closed, doprint=False)
        slow = wn < context.band_split
        assert metrics["stable"][i] == bool(np.all(poles.real < 0))
        assert metrics["max_real_part"][i] == pytest.approx(poles.real.max(), rel=1e-7)
        assert metrics["attitude_damping"][i] == pytest.approx(zeta[slow].min(), rel=1e-7)
        assert metrics["panel_damping"][i] == pytest.approx(zeta[~slow].min(), rel=1e-6)
        expected = bool(zeta[slow].min() >= 0.5 and zeta[~slow].min() >= 0.005)
        assert metrics["requirements_met"][i] == expected
    assert 0 < metrics["requirements_met"].sum() < 12, "the spread should straddle the limit"


def test_undamped_panels_are_marginally_stable_not_unstable(minisat) -> None:
    a, b = minisat.state_matrices()
    gain = pd_gain(minisat)
    split = band_split(a, b, gain)
    context = SpacecraftContext(minisat.params, gain, "eigenvalues", Requirements(), split)
    metrics = evaluate({"hub.inertia.x": np.array([14.11, 15.0])}, context)
    # Damping ratio 0 in minisat.toml: the antisymmetric panel modes have Re = 0 exactly.
    assert metrics["stable"].all()
    assert np.allclose(metrics["worst_damping"], 0.0, atol=1e-9)
    assert np.allclose(metrics["panel_damping"], 0.0, atol=1e-9)
    assert np.all(metrics["attitude_damping"] > 0.9)


def test_manoeuvre_metrics_match_single_simulations(tmp_path) -> None:
    from flexsat import sim
    from flexsat.campaign.spacecraft import build_campaign

    spec, settings = build_campaign(EXAMPLES / "paper.toml", samples=4, compute="manoeuvre")
    batch = evaluate(spec.sampler.draw(np.arange(2)), spec.context)
    manoeuvre = spec.context.manoeuvre
    for i, values in enumerate(zip(*spec.sampler.draw(np.arange(2)).values(), strict=True)):
        changes = dict(zip(spec.sampler.names, values, strict=True))
        sc = spacecraft.build(spacecraft.perturb(spec.context.params, changes))
        response = sim.simulate(
            sc,
            spec.context.gain,
            t_final=manoeuvre["t_final"],
            reference=manoeuvre["reference"],
            dt=settings.dt,
            rtol=settings.rtol,
            atol=settings.atol,
        )
        single = sim.step_metrics(response)
        assert batch["settling_time"][i] == single.settling_time[0]
        assert batch["overshoot"][i] == pytest.approx(single.overshoot[0], rel=1e-4)
        assert batch["peak_deflection"][i] == pytest.approx(single.peak_deflection, rel=1e-4)
        assert batch["coupling"][i] == pytest.approx(np.nanmax(single.coupling), rel=1e-4)
        assert batch["peak_momentum"][i] == pytest.approx(single.peak_momentum.max(), rel=1e-6)
