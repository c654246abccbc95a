"""The verdict in the commands, run as subprocesses on examples/eosat.toml's [requirements]."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
EOSAT = EXAMPLES / "eosat.toml"


def _flexsat(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.run(
        [sys.executable, "-m", "flexsat", *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=env,
    )


def _rows(document: dict) -> dict[str, dict]:
    return {row["name"]: row for row in document["verdict"]["requirements"]}


@pytest.fixture(scope="module")
def simulated() -> subprocess.CompletedProcess:
    return _flexsat("simulate", str(EOSAT), "--json")


def test_simulate_json_has_the_verdict_of_the_configured_step(simulated):
    assert simulated.returncode == 0, simulated.stderr
    document = json.loads(simulated.stdout)
    assert document["verdict"]["pass"] is False
    rows = _rows(document)
    settling = rows["roll.settling_time"]
    # the nonlinear saturated 2 mrad roll step settles at 62.3 s with 9.6 % overshoot, not the
    # 12 s and 5 % asked: the roll mode is mixed with panel motion (issue 15)
    assert settling["achieved"] == pytest.approx(62.3, abs=0.1)
    assert settling["margin"] == pytest.approx(12.0 - settling["achieved"])
    assert settling["pass"] is False
    assert settling["checked_on"] == "nonlinear saturated roll step"
    assert settling["achieved"] == document["metrics"]["settling_time"]["roll"]
    assert rows["roll.overshoot"]["pass"] is False
    assert rows["roll.overshoot"]["achieved"] == pytest.approx(0.0961, abs=1e-3)
    assert rows["roll.steady_state_error"]["achieved"] < 1e-6
    assert rows["roll.steady_state_error"]["pass"] is True
    for name in ("pitch.settling_time", "yaw.overshoot", "max_mu_rs", "min_disk_margin"):
        assert rows[name]["pass"] is None
        assert rows[name]["checked_on"].startswith("not checked by this command")


def test_simulate_strict_exits_3_naming_the_failed_requirement():
    done = _flexsat("simulate", str(EOSAT), "--strict")
    assert done.returncode == 3, done.stderr
    assert "requirements: FAIL" in done.stdout
    assert "roll.settling_time" in done.stdout
    strict = [line for line in done.stderr.splitlines() if "--strict" in line]
    assert len(strict) == 1
    assert strict[0].startswith("flexsat simulate: --strict: 2 requirements not met: ")
    assert "roll.settling_time 62.3 s (target 12 s)" in strict[0]


def test_simulate_strict_exits_0_when_every_checked_requirement_passes(tmp_path):
    loose = tmp_path / "loose.toml"
    text = EOSAT.read_text()
    roll = "roll = { settling_time = 12.0, overshoot = 0.05, steady_state_error = 1e-4 }"
    assert roll in text
    text = text.replace(roll, "roll = { settling_time = 70.0, overshoot = 0.1, coupling = 1e-3 }")
    text = text.replace("min_disk_margin = 0.5", "min_disk_margin = 0.5\nwheel_margin = 0.9")
    loose.write_text(text)
    done = _flexsat("simulate", str(loose), "--strict", "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert document["verdict"]["pass"] is True
    rows = _rows(document)
    assert rows["roll.settling_time"]["pass"] is True
    # the largest other axis: yaw, 4.35e-4 rad per rad of roll
    assert rows["roll.coupling"]["achieved"] == pytest.approx(4.35e-4, rel=0.05)
    # the 2 mrad step stays inside the wheels: rw1 peaks near 0.116 of 0.2 N m
    assert rows["wheel_margin.torque"]["achieved"] == pytest.approx(0.581, abs=0.01)
    assert rows["wheel_margin.torque"]["pass"] is True
    assert "--strict" not in done.stderr


def test_strict_without_requirements_is_bad_input():
    done = _flexsat("design", str(EXAMPLES / "paper.toml"), "--strict")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "paper.toml: requirements: --strict needs a [requirements] section" in lines[0]


def test_a_bad_requirement_is_one_line_naming_file_key_and_value(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(EOSAT.read_text().replace("max_mu_rs = 1.0", "max_mu_rs = -1.0"))
    done = _flexsat("design", str(bad), "--json")
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.strip() == (
        f"flexsat design: error: {bad}: requirements.max_mu_rs = -1.0: must not be negative"
    )


def test_design_checks_only_the_panel_damping(tmp_path):
    config = tmp_path / "keep.toml"
    config.write_text(
        EOSAT.read_text().replace(
            "min_disk_margin = 0.5", 'min_disk_margin = 0.5\nmin_damping = "keep"'
        )
    )
    done = _flexsat("design", str(config), "--json", "--strict")
    # keep_bending = true keeps every panel mode's damping: the one checked requirement passes
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert document["verdict"]["pass"] is True
    rows = _rows(document)
    assert rows["min_damping"]["pass"] is True
    assert rows["min_damping"]["margin"] == pytest.approx(0.0, abs=1e-9)
    assert rows["roll.settling_time"]["checked_on"] == "not checked by this command (no manoeuvre)"


def test_margins_check_the_disk_margin_where_asked(tmp_path):
    # eosat's loop is the observer-based controller's ([sensors]); it signs off the disk margin
    # at the plant input: met on both loops
    done = _flexsat("margins", str(EOSAT), "--json", "--strict")
    assert done.returncode == 0, done.stderr
    disk = [r for r in _rows_all(json.loads(done.stdout)) if r["name"] == "min_disk_margin"]
    assert [r["checked_on"] for r in disk] == [
        "margins (continuous loop), input multiloop",
        "margins (sampled loop, T = 0.1 s), input multiloop",
    ]
    assert [r["achieved"] for r in disk] == pytest.approx([0.9142, 0.8935], rel=1e-3)
    assert all(r["pass"] is True for r in disk)
    # anywhere (the default): the smallest multiloop disk margin is at the measured outputs,
    # 0.642 continuous, 0.637 sampled (the full-state gain's was 0.017 at the states, which no
    # sensor measures)
    anywhere = tmp_path / "any.toml"
    anywhere.write_text(EOSAT.read_text().replace('disk_margin_location = "input"', ""))
    done = _flexsat("margins", str(anywhere), "--json", "--strict")
    assert done.returncode == 0, done.stderr
    disk = [r for r in _rows_all(json.loads(done.stdout)) if r["name"] == "min_disk_margin"]
    assert [r["checked_on"].split(",")[0] for r in disk] == [
        "margins (continuous loop)",
        "margins (sampled loop",
    ]
    assert all("output multiloop" in r["checked_on"] for r in disk)
    assert [r["achieved"] for r in disk] == pytest.approx([0.6417, 0.6372], rel=1e-3)
    assert all(r["pass"] is True for r in disk)


def _rows_all(document: dict) -> list[dict]:
    return document["verdict"]["requirements"]


def test_run_checks_its_own_results():
    # flexsat run's results (2 min on paper.toml) as the parts the study's verdict reads: eosat's
    # roll manoeuvre as the study flies it (its 2 mrad step), its design, no mu-analysis, a loop
    # without margins, no comparison design, no campaign
    from types import SimpleNamespace

    from flexsat.design import design
    from flexsat.report.results import NotComputed
    from flexsat.report.verdict import study_verdict
    from flexsat.sim import simulate
    from flexsat.study import load

    study = load(EOSAT)
    found = design(study.spacecraft, study.design)
    options = study.simulation
    target = options.manoeuvre(study.spacecraft)
    response = simulate(
        study.spacecraft, found, reference=target, nonlinear=True, **options.integration
    )
    unstable = SimpleNamespace(
        stable=False, implementation=None, margins=SimpleNamespace(reason="no loop")
    )
    results = SimpleNamespace(
        study=study,
        design=found,
        simulation=SimpleNamespace(
            options=options, ea=SimpleNamespace(responses={"roll": (None, response)})
        ),
        margins=unstable,
        implementation=None,
        robustness=NotComputed("skipped", "the config has no [robustness] section"),
        comparison=SimpleNamespace(designs={}),
        robustness_comparison={},
        campaign=None,
    )
    rows = {r.name: r for r in study_verdict(results).ea.requirements}
    assert rows["roll.settling_time"].achieved == pytest.approx(62.3, abs=0.1)
    assert rows["roll.settling_time"].checked_on == "nonlinear saturated roll step"
    assert rows["pitch.settling_time"].passed is None
    assert rows["max_mu_rs"].checked_on == (
        "not checked by this command (mu-analysis skipped: the config has no [robustness] section)"
    )
    assert rows["min_disk_margin"].passed is False


def test_campaign_checks_the_failure_probability(tmp_path):
    config = tmp_path / "campaign.toml"
    config.write_text(
        EOSAT.read_text().replace(
            "min_disk_margin = 0.5", "min_disk_margin = 0.5\nmax_failure_probability = 0.05"
        )
    )
    out = tmp_path / "out"
    args = ("campaign", str(config), "--out", str(out), "--samples", "100", "--workers", "1")
    done = _flexsat(*args, "--json", "--strict")
    assert done.returncode == 3, done.stderr
    document = json.loads(done.stdout)
    # under the observer-based controller ([sensors]: the whole loop's eigenvalues, the
    # filter's among them) 16 of 100 samples miss min_attitude_damping: 16 %, [9.4 %, 24.7 %]
    assert document["failure"]["failures"] == 16
    row = _rows(document)["max_failure_probability"]
    assert row["achieved"] == pytest.approx(0.24679, rel=1e-4)
    assert row["achieved"] == document["failure"]["high"]
    assert row["pass"] is False
    assert _rows(document)["max_mu_rs"]["pass"] is None
    assert json.loads((out / "summary.json").read_text())["verdict"] == document["verdict"]
    assert done.stderr.strip().splitlines()[-1] == (
        "flexsat campaign: --strict: 1 requirement not met: max_failure_probability 0.2468 "
        "(target 0.05)"
    )


def test_robust_checks_mu_margins_and_damping_on_paper(tmp_path):
    # paper.toml (30 s; eosat's mu-analysis takes minutes): RS margin certified >= 6.508
    config = tmp_path / "paper.toml"
    config.write_text(
        (EXAMPLES / "paper.toml").read_text()
        + '\n[requirements]\nmax_mu_rs = 0.1\nmin_disk_margin = 0.5\nmin_damping = "keep"\n'
    )
    done = _flexsat("robust", str(config), "--json", "--strict")
    assert done.returncode == 3, done.stderr
    document = json.loads(done.stdout)
    rows = _rows(document)
    lower = document["robust_stability"]["margin_bounds"][0]
    assert lower == pytest.approx(6.508, rel=1e-3)
    assert rows["max_mu_rs"]["achieved"] == pytest.approx(1 / lower)
    assert rows["max_mu_rs"]["pass"] is False  # 0.1537 > 0.1
    assert rows["min_disk_margin"]["achieved"] == pytest.approx(0.6324, rel=1e-3)
    assert rows["min_disk_margin"]["pass"] is True
    assert rows["min_damping"]["pass"] is True  # its undamped panel modes stay undamped
    assert document["verdict"]["pass"] is False
    assert done.stderr.strip().splitlines()[-1] == (
        "flexsat robust: --strict: 1 requirement not met: max_mu_rs 0.1537 (target 0.1)"
    )
