"""check_requirements on hand-made results: each kind of requirement passes and fails."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from flexsat.campaign.summary import CampaignSummary, failure_probability
from flexsat.design.result import ModeResult
from flexsat.requirements import (
    NOT_CHECKED,
    ManoeuvreResult,
    check_requirements,
    requirements_from_config,
)
from flexsat.robust import MuResponse, StabilityMargin, block_structure
from flexsat.robustness import RobustnessStudy, analyse_margins
from flexsat.sim.metrics import StepMetrics

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

NAN = math.nan


def test_min_damping_keep_allows_rounding_of_an_undamped_mode():
    # paper.toml's antisymmetric bending mode: 8.5e-17 open loop, -5.8e-16 closed loop
    assert _only({"min_damping": "keep"}, design=_design(-5.8e-16, 8.5e-17)).passed is True
    assert _only({"min_damping": "keep"}, design=_design(-1e-6, 0.0)).passed is False


def _roll_step() -> ManoeuvreResult:
    # A 0.1 rad roll step: settles at 40 s with 3 % overshoot, ends 2e-5 rad off; pitch peaks
    # at 1e-3 rad (coupling 0.01), yaw at 5e-4; four wheels of 0.2 N m and 12 N m s.
    metrics = StepMetrics(
        stable=True,
        settled=np.array([True, False, False]),
        settling_time=np.array([40.0, NAN, NAN]),
        overshoot=np.array([3.0, NAN, NAN]),
        steady_state_error=np.zeros(3),
        final_error=np.array([-2e-5, 1e-7, 0.0]),
        coupling=np.array([NAN, 0.01, 0.005]),
        peak_deflection=1.5e-3,
        rms_deflection=4e-4,
        peak_twist=2e-4,
        peak_torque=np.array([0.18, 0.01, 0.09, 0.01]),
        peak_momentum=np.array([1.2, 0.1, 6.0, 0.1]),
        wheels=("rw1", "rw2", "rw3", "rw4"),
    )
    return ManoeuvreResult(
        "roll", metrics, "nonlinear saturated roll step", (0.2,) * 4, (12.0,) * 4
    )


def _check(section, **results):
    return check_requirements(requirements_from_config(section), **results)


def _only(section, **results):
    (row,) = _check(section, **results).requirements
    return row


@pytest.mark.parametrize(
    ("key", "target", "achieved", "passed"),
    [
        ("settling_time", 45.0, 40.0, True),
        ("settling_time", 12.0, 40.0, False),
        ("overshoot", 0.05, 0.03, True),  # 3 % of the step is 0.03
        ("overshoot", 0.02, 0.03, False),
        ("steady_state_error", 1e-4, 2e-5, True),
        ("steady_state_error", 1e-5, 2e-5, False),
        ("coupling", 0.02, 0.01, True),  # the larger of pitch's 0.01 and yaw's 0.005
        ("coupling", 0.008, 0.01, False),
    ],
)
def test_step_requirements_on_the_commanded_axis(key, target, achieved, passed):
    row = _only({"roll": {key: target}}, manoeuvres=[_roll_step()])
    assert row.name == f"roll.{key}"
    assert row.achieved == pytest.approx(achieved)
    assert row.margin == pytest.approx(target - achieved)
    assert row.passed is passed
    assert row.checked_on.startswith("nonlinear saturated roll step")


def test_an_axis_that_does_not_settle_fails():
    step = _roll_step()
    metrics = StepMetrics(**{**vars(step.metrics), "settling_time": np.array([NAN] * 3)})
    row = _only(
        {"roll": {"settling_time": 100.0}},
        manoeuvres=[
            ManoeuvreResult("roll", metrics, step.description, step.max_torque, step.max_momentum)
        ],
    )
    assert row.passed is False and row.achieved is None
    assert "not settled" in row.checked_on


def test_axes_the_manoeuvre_does_not_command_are_not_checked():
    verdict = _check(
        {"roll": {"overshoot": 0.05}, "pitch": {"settling_time": 15.0}},
        manoeuvres=[_roll_step()],
    )
    roll, pitch = verdict.requirements
    assert roll.passed is True
    assert pitch.passed is None and pitch.achieved is None
    assert pitch.checked_on == f"{NOT_CHECKED} (its manoeuvre commands roll, not pitch)"
    assert verdict.passed is True


@pytest.mark.parametrize(
    ("key", "target", "achieved", "passed"),
    [
        ("max_tip_deflection", 2e-3, 1.5e-3, True),
        ("max_tip_deflection", 1e-3, 1.5e-3, False),
        ("max_tip_twist", 1e-3, 2e-4, True),
        ("max_tip_twist", 1e-4, 2e-4, False),
    ],
)
def test_panel_tips_on_the_manoeuvre(key, target, achieved, passed):
    row = _only({key: target}, manoeuvres=[_roll_step()])
    assert (row.achieved, row.passed) == (pytest.approx(achieved), passed)


@pytest.mark.parametrize(("margin", "passed"), [(0.95, True), (0.8, False)])
def test_wheel_margin_is_the_worst_wheel_against_its_limits(margin, passed):
    torque, momentum = _check({"wheel_margin": margin}, manoeuvres=[_roll_step()]).requirements
    # rw1 uses 0.18 / 0.2 = 90 % of its torque; rw3 6 / 12 = 50 % of its momentum
    assert torque.name == "wheel_margin.torque"
    assert (torque.achieved, torque.passed) == (pytest.approx(0.9), passed)
    assert "rw1" in torque.checked_on
    assert (momentum.achieved, momentum.passed) == (0.5, True)
    assert "rw3" in momentum.checked_on


def test_wheels_without_limits_are_not_checked():
    step = _roll_step()
    free = ManoeuvreResult(
        "roll", step.metrics, "linear roll step", (math.inf,) * 4, (math.inf,) * 4
    )
    torque, _ = _check({"wheel_margin": 0.9}, manoeuvres=[free]).requirements
    assert torque.passed is None and "no [wheels] limits" in torque.checked_on


def _mode(name: str, kind: str, damping: float) -> ModeResult:
    return ModeResult(name, kind, 0j, 0j, damping, 1.0)


def _design(closed: float, opened: float) -> SimpleNamespace:
    # roll at 0.69 (not a panel mode: never the worst), one panel mode
    return SimpleNamespace(
        modes=(_mode("roll", "orbital", 0.69), _mode("bending 1", "bending", closed)),
        open_loop=(_mode("roll", "orbital", -0.7), _mode("bending 1", "bending", opened)),
    )


@pytest.mark.parametrize(("target", "passed"), [(0.005, True), (0.05, False)])
def test_min_damping_on_the_closed_loop_panel_modes(target, passed):
    row = _only({"min_damping": target}, design=_design(0.0075, 0.005))
    assert (row.achieved, row.passed) == (0.0075, passed)
    assert row.margin == pytest.approx(0.0075 - target)
    assert "bending 1" in row.checked_on


@pytest.mark.parametrize(
    ("closed", "passed"), [(0.005 * (1 - 1e-9), True), (0.0075, True), (0.004, False)]
)
def test_min_damping_keep_is_against_the_open_loop_damping(closed, passed):
    row = _only({"min_damping": "keep"}, design=_design(closed, 0.005))
    assert row.target == "keep"
    assert row.achieved == pytest.approx(closed)
    assert row.margin == pytest.approx(closed - 0.005)
    assert row.passed is passed


def _robustness(margin_lower: float, rp_peak: float) -> RobustnessStudy:
    rs = MuResponse(
        omega=np.array([0.1, 1.0]),
        upper=np.array([0.5, 1 / margin_lower]),
        lower=np.array([0.5, 1 / margin_lower]),
        perturbations=np.zeros((2, 1, 1)),
        structure=None,
    )
    rp = MuResponse(
        np.array([0.1, 1.0]),
        np.array([0.1, rp_peak]),
        np.array([0.1, rp_peak]),
        np.zeros((2, 1, 1)),
        None,
    )
    size = margin_lower / 0.999
    margin = StabilityMargin(
        margin_bounds=(margin_lower, size),
        critical_frequency=1.0,
        real_parameters=np.zeros(0),
        complex_blocks=(size * np.eye(1),),
        perturbation=size * np.eye(1),
        pole=1j,
        pole_distance=0.0,
        destabilised=True,
        omega=np.array([1.0]),
        mu_upper=np.array([1 / size]),
        mu_lower=np.array([1 / size]),
        mu_peak_bound=1 / margin_lower,
        omega_limits=(0.0, np.inf),
        structure=block_structure([[1, 1]]),
    )
    return RobustnessStudy("test", (), rs, rs, rp, margin, None)


@pytest.mark.parametrize(
    ("section", "achieved", "passed"),
    [
        ({"max_mu_rs": 1.0}, 0.8, True),  # margin >= 1.25: mu <= 0.8
        ({"max_mu_rs": 0.5}, 0.8, False),
        ({"min_stability_margin": 1.2}, 1.25, True),
        ({"min_stability_margin": 1.5}, 1.25, False),
        ({"max_mu_rp": 1.0}, 0.9, True),
        ({"max_mu_rp": 0.8}, 0.9, False),
    ],
)
def test_mu_requirements_on_the_robustness_study(section, achieved, passed):
    row = _only(section, robustness=_robustness(1.25, 0.9))
    assert (row.achieved, row.passed) == (pytest.approx(achieved), passed)
    assert row.checked_on.startswith("mu-analysis")


@pytest.fixture(scope="module")
def paper_margins():
    # paper.toml's loop: smallest multiloop disk margin 0.632 (at the states), gain margin
    # 16.9 dB and phase margin 69.2 deg at Tx
    return analyse_margins(EXAMPLES / "paper.toml")


@pytest.mark.parametrize(
    ("key", "target", "achieved", "passed"),
    [
        ("min_disk_margin", 0.5, 0.6324, True),
        ("min_disk_margin", 0.7, 0.6324, False),
        ("min_gain_margin_db", 6.0, 16.88, True),
        ("min_gain_margin_db", 20.0, 16.88, False),
        ("min_phase_margin_deg", 45.0, 69.24, True),
        ("min_phase_margin_deg", 75.0, 69.24, False),
    ],
)
def test_margin_requirements_on_the_loop_margins(paper_margins, key, target, achieved, passed):
    row = _only({key: target}, margins=paper_margins)
    assert row.achieved == pytest.approx(achieved, rel=1e-3)
    assert row.margin == pytest.approx(row.achieved - target)
    assert row.passed is passed
    assert row.checked_on.startswith("margins (continuous loop)")


def test_a_loop_without_margins_fails_them():
    unstable = SimpleNamespace(
        stable=False, implementation=None, margins=SimpleNamespace(reason="the loop is unstable")
    )
    row = _only({"min_disk_margin": 0.5}, margins=unstable)
    assert row.passed is False and row.achieved is None
    assert "the loop is unstable" in row.checked_on


def _campaign(failures: int, samples: int) -> CampaignSummary:
    return CampaignSummary(samples, failure_probability(failures, samples), [], "x", {})


@pytest.mark.parametrize(
    ("failures", "target", "high", "passed"),
    [
        (0, 0.05, 0.03622, True),  # no failure in 100: the "rule of three", 1 - 0.025^(1/100)
        (3, 0.05, 0.08518, False),  # 3 %, but the interval reaches 8.5 %
    ],
)
def test_failure_probability_on_the_upper_end_of_the_interval(failures, target, high, passed):
    row = _only({"max_failure_probability": target}, campaign=_campaign(failures, 100))
    assert row.achieved == pytest.approx(high, rel=1e-3)
    assert row.passed is passed
    assert "clopper-pearson" in row.checked_on


def test_without_the_results_every_requirement_is_listed_not_checked():
    verdict = _check(
        {
            "roll": {"settling_time": 12.0},
            "max_tip_deflection": 0.01,
            "wheel_margin": 0.9,
            "min_damping": 0.01,
            "max_mu_rs": 1.0,
            "min_disk_margin": 0.5,
            "max_failure_probability": 0.01,
        }
    )
    assert verdict.passed is None
    assert len(verdict.requirements) == 8  # wheel_margin: torque and momentum
    assert all(r.checked_on.startswith(NOT_CHECKED) for r in verdict.requirements)
    assert verdict.as_dict()["pass"] is None


def test_the_verdict_fails_when_one_checked_requirement_fails():
    verdict = _check(
        {"roll": {"settling_time": 12.0, "overshoot": 0.05}, "max_mu_rs": 1.0},
        manoeuvres=[_roll_step()],
    )
    assert verdict.passed is False
    assert [r.name for r in verdict.failed] == ["roll.settling_time"]
    document = verdict.as_dict()
    assert document["pass"] is False
    assert document["requirements"][0] == {
        "name": "roll.settling_time",
        "target": 12.0,
        "achieved": 40.0,
        "margin": -28.0,
        "pass": False,
        "checked_on": "nonlinear saturated roll step",
        "unit": "s",
    }
    table = verdict.table()
    # max_mu_rs is not checked without a mu-analysis: the headline counts what was
    assert table.splitlines()[0] == "requirements: FAIL (2 of 3 checked)"
    assert "roll.settling_time" in table and "-28 s" in table and "FAIL" in table
    assert verdict.summary() == "1 requirement not met: roll.settling_time 40 s (target 12 s)"
