"""``flexsat tune`` (issue 15 item 3) on minisat with requirements its one-pass design misses.

The search is bounded by ``max_candidates`` (not the clock) so that it is the same on any
machine; the winner is checked again by the ordinary tools (its design with YT, one
:func:`flexsat.sim.simulate` per axis, the margins at both locations, a mu sweep), not by the
search's own batch.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from flexsat import study as studies
from flexsat.design import design
from flexsat.design.options import options_from_config
from flexsat.errors import ConfigError
from flexsat.names import AXES
from flexsat.requirements import ManoeuvreResult, check_requirements
from flexsat.robustness import loop_margins
from flexsat.sim import step_manoeuvres
from flexsat.tune import design_toml, tune, tune_options_from_config
from flexsat.tune.result import tuned_config

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

# minisat's own [design] requirements, now required of the step as flown (nonlinear, saturated),
# with robust stability and the disk margin at the wheels: its one-pass design settles roll in
# 103 s, pitch in 124 s, yaw in 83 s
REQUIREMENTS = """
[requirements]
roll = { settling_time = 100.0, overshoot = 0.05 }
pitch = { settling_time = 120.0, overshoot = 0.05 }
yaw = { settling_time = 80.0, overshoot = 0.05 }
max_mu_rs = 1.0
min_disk_margin = 0.5
disk_margin_location = "input"
"""


def _config(directory: Path, extra: str = "", requirements: str = REQUIREMENTS) -> Path:
    path = directory / "minisat.toml"
    path.write_text((EXAMPLES / "minisat.toml").read_text() + requirements + extra)
    return path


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


@pytest.fixture(scope="module")
def minisat(tmp_path_factory):
    return studies.load(_config(tmp_path_factory.mktemp("tune")))


@pytest.fixture(scope="module")
def tuned(minisat):
    return tune(minisat, budget=600.0, seed=0, max_candidates=8, progress_mode="silent")


def test_the_search_meets_what_the_one_pass_design_misses(tuned):
    assert not tuned.one_pass.feasible
    failed = {r.name for r in tuned.one_pass.verdict.failed}
    assert {"roll.settling_time", "pitch.settling_time", "yaw.settling_time"} <= failed
    assert tuned.feasible
    assert tuned.verdict.passed is True
    assert tuned.blocking == ()
    assert tuned.seconds_to_feasible is not None
    assert 0 < tuned.seconds_to_feasible <= tuned.seconds
    # the winner is the feasible candidate with the smallest gain norm
    feasible = [c for c in tuned.candidates if c.feasible]
    assert tuned.best.objective == min(c.objective for c in feasible)
    assert tuned.best.objective == pytest.approx(np.linalg.norm(tuned.design.gain))


def test_the_winner_passes_when_checked_again_independently(minisat, tuned):
    sc = minisat.spacecraft
    found = design(sc, tuned.design_options)  # with YT, as flexsat design makes it
    np.testing.assert_allclose(found.gain, tuned.design.gain, rtol=1e-10, atol=1e-12)
    flown = step_manoeuvres(sc, found, minisat.simulation)
    manoeuvres = [
        ManoeuvreResult.from_response(pair[1], axis, minisat.simulation.profile)
        for axis, pair in flown.responses.items()
    ]
    # the full margins (both locations) and the RS sweep of flexsat robust on a coarse grid
    from dataclasses import replace

    from flexsat.robustness import study as robustness_study

    coarse = replace(minisat.robustness, omega=np.logspace(-3, 3, 40))
    robust = robustness_study(minisat.config.params, sc.coordinate_kinds, found.gain, coarse)
    verdict = check_requirements(
        minisat.requirements,
        design=found,
        manoeuvres=manoeuvres,
        margins=loop_margins(minisat.config.params, found, minisat.robustness),
        robustness=robust,
    )
    assert verdict.passed is True, verdict.table()
    assert robust.robust_stability.peak_upper < 1.0
    # the search's certified margin alone (its own grid) agrees with the full study's
    rs = next(r for r in tuned.verdict.requirements if r.name == "max_mu_rs")
    assert rs.checked_on.startswith("robust stability margin (certified")
    assert rs.achieved == pytest.approx(robust.stability_margin.mu_peak_bound, rel=1e-2)
    # the search's batch simulation gives the single runs' settling times
    mine = {r.name: r.achieved for r in tuned.verdict.requirements}
    again = {r.name: r.achieved for r in verdict.requirements}
    for axis in AXES:
        assert mine[f"{axis}.settling_time"] == pytest.approx(again[f"{axis}.settling_time"])
        assert mine[f"{axis}.overshoot"] == pytest.approx(again[f"{axis}.overshoot"], abs=1e-6)


def test_the_same_seed_draws_the_same_candidates(minisat, tuned):
    again = tune(minisat, budget=600.0, seed=0, max_candidates=3, progress_mode="silent")
    first = tuned.history().slice(0, 3).to_pydict()
    other = again.history().to_pydict()
    columns = ("roll_re", "pitch_im", "yaw_natural_frequency", "method", "keep_bending")
    columns += ("bending_damping", "roll_decoupling", "gain_norm", "roll.settling_time")
    for column in columns:
        assert other[column] == first[column], column
    different = tune(minisat, budget=600.0, seed=1, max_candidates=2, progress_mode="silent")
    assert different.candidates[1].choice != tuned.candidates[1].choice
    # candidate 0 is always the config's own design
    assert different.candidates[0].choice == tuned.candidates[0].choice


def test_impossible_requirements_name_the_one_that_blocks(tmp_path):
    # 0.1 rad of roll in 5 s: the wheels' torque cannot do it, whatever the gain
    impossible = REQUIREMENTS.replace(
        "roll = { settling_time = 100.0", "roll = { settling_time = 5.0"
    )
    loaded = studies.load(_config(tmp_path, requirements=impossible))
    result = tune(loaded, budget=600.0, max_candidates=2, progress_mode="silent")
    assert not result.feasible
    assert "roll.settling_time" in [r.name for r in result.blocking]
    document = result.as_dict()
    assert document["feasible"] is False
    assert "roll.settling_time" in [r["name"] for r in document["blocking"]]
    assert document["seconds_to_feasible"] is None


@pytest.mark.parametrize(
    ("section", "key", "reason"),
    [
        ({"objectiv": "gain_norm"}, "tune.objectiv", "unknown key"),
        ({"objective": "speed"}, "tune.objective", "gain_norm"),
        ({"seed": -1}, "tune.seed", "at least 0"),
        ({"finalists": 0}, "tune.finalists", "at least 1"),
        ({"max_speed": 0.5}, "tune.max_speed", "at least 1"),
        ({"methods": ["fast"]}, "tune.methods", "EA methods"),
    ],
)
def test_bad_tune_keys_name_their_key(section, key, reason):
    with pytest.raises(ConfigError, match=reason) as caught:
        tune_options_from_config(section, "x.toml")
    assert caught.value.key == key


def test_a_bad_tune_key_is_one_line_and_exit_2(tmp_path):
    config = _config(tmp_path, extra='\n[tune]\nobjectiv = "gain_norm"\n')
    done = _flexsat("tune", str(config), "--json", "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert done.stdout == ""
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"flexsat tune: error: {config}: tune.objectiv")
    assert not (tmp_path / "out").exists()


def test_the_command_writes_its_files(tmp_path):
    config = _config(tmp_path)
    out = tmp_path / "out"
    done = _flexsat(
        "tune", str(config), "--out", str(out), "--max-candidates", "1", "--no-report",
        "--json", "--strict",
    )  # fmt: skip
    # one candidate, the one-pass design: infeasible, so --strict exits 3 (the JSON stands)
    assert done.returncode == 3, done.stderr
    document = json.loads(done.stdout)
    assert document["feasible"] is False
    assert document["candidates"] == 1
    blocking = [r["name"] for r in document["blocking"]]
    assert "roll.settling_time" in blocking
    assert "blocking: roll.settling_time 103.4" in done.stderr
    names = {Path(f).name for f in document["files"]}
    assert names == {"design.toml", "config.toml", "history.parquet", "pareto.png"}
    assert all(Path(f).is_file() for f in document["files"])
    history = pq.read_table(out / "history.parquet")
    assert history.num_rows == 1
    columns = ("candidate", "stage", "feasible", "objective", "tightest_margin", "method")
    columns += ("roll_damping", "keep_bending", "roll.settling_time", "max_mu_rs:pass")
    for column in columns:
        assert column in history.column_names
    assert history.column("roll.settling_time").to_pylist() == [pytest.approx(103.45)]
    # the config copy runs as it is: its [design] is design.toml's, the rest the config's
    tuned = studies.load(out / "config.toml")
    pasted = tomllib.loads((out / "design.toml").read_text())["design"]
    assert tuned.design == options_from_config(pasted)
    assert tuned.requirements == studies.load(config).requirements
    assert document["design"]["method"] == tuned.design.method
    assert (out / "pareto.png").read_bytes()[:4] == b"\x89PNG"


def test_the_config_written_reads_the_modal_data_files_of_the_original(tmp_path):
    """A config whose appendage's modes are in a file beside it (examples/modal_antenna.toml's
    antenna_modes.csv): DIR, elsewhere, gets a config.toml that names that file from DIR (the
    copied text named it relative to the original's folder, so loading it failed after the
    whole search), and reads the same modes."""
    import shutil

    source = tmp_path / "spacecraft"
    source.mkdir()
    shutil.copy(EXAMPLES / "antenna_modes.csv", source)
    config = source / "modal_antenna.toml"
    config.write_text(
        (EXAMPLES / "modal_antenna.toml").read_text()
        + "\n[requirements]\nroll = { settling_time = 100.0, overshoot = 0.05 }\n"
    )
    out = tmp_path / "results" / "tuned"
    out.parent.mkdir()
    done = _flexsat(
        "tune", str(config), "--out", str(out), "--max-candidates", "1", "--no-report", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    written = (out / "config.toml").read_text()
    assert 'modal_data = "../../spacecraft/antenna_modes.csv"' in written
    original = studies.load(config).config.params.appendages
    moved = studies.load(out / "config.toml").config.params.appendages
    assert [a.name for a in moved] == [a.name for a in original]
    for a, b in zip(moved, original, strict=True):
        assert np.array_equal(a.frequencies, b.frequencies)
        assert np.array_equal(a.participation, b.participation)


def test_design_toml_gives_the_options_back():
    paper = studies.load(EXAMPLES / "paper.toml")
    text = design_toml(paper.design, "a comment")
    assert text.startswith("# a comment\n[design]\n")
    assert options_from_config(tomllib.loads(text)["design"]) == paper.design
    # the paper's config with its [design] and [design.decoupling] replaced
    replaced = tuned_config((EXAMPLES / "paper.toml").read_text(), text)
    document = tomllib.loads(replaced)
    assert options_from_config(document["design"]) == paper.design
    original = tomllib.loads((EXAMPLES / "paper.toml").read_text())
    assert document["robustness"] == original["robustness"]


def test_a_gain_asking_far_beyond_the_wheels_is_not_flown(minisat):
    # the linear screen before the nonlinear manoeuvre: the one-pass gain asks its linear step's
    # peak torque (computed here independently by sim.simulate, linear, unsaturated); the same
    # gain 100 times larger than the factor allows is screened out with the ratio named, the
    # original is not
    from types import SimpleNamespace

    from flexsat import sim
    from flexsat.tune.search import LINEAR_TORQUE_FACTOR, _Search

    sc, options = minisat.spacecraft, minisat.simulation
    base = design(sc, minisat.design)
    limit = np.asarray(sc.wheels.max_torque, dtype=float)
    ratio = 0.0
    for axis in AXES:
        angles = np.zeros(3)
        angles[AXES.index(axis)] = options.step
        response = sim.simulate(
            sc,
            base,
            reference=angles,
            nonlinear=False,
            **{**options.integration, "saturation": False},
        )
        ratio = max(
            ratio, float(np.max(np.asarray(sim.step_metrics(response).peak_torque) / limit))
        )
    assert ratio < LINEAR_TORQUE_FACTOR
    scale = 100.0 * LINEAR_TORQUE_FACTOR / ratio
    loud = SimpleNamespace(gain=base.gain * scale, integral_gain=None)
    search = _Search(minisat, minisat.tune or tune_options_from_config({}), 0, 600.0)
    works = [
        SimpleNamespace(index=k, design=d, error=None, seconds=None)
        for k, d in enumerate((base, loud))
    ]
    search._linear_screen(works)
    assert works[0].error is None
    assert "not flown, its linear unsaturated step" in works[1].error


def test_the_report_section_tuning_says_what_the_search_did(tuned):
    # the section flexsat tune adds to the winner's report (build_report(..., tuning=)):
    # its numbers are the search's own, its best candidate first
    from flexsat.report.sections import tuning_section

    section = tuning_section(tuned)
    summary, best, figure = section.items
    rows = dict(summary.rows)
    assert rows["candidates evaluated"] == str(len(tuned.candidates)) == "8"
    assert rows["candidates meeting every checked requirement"] == str(
        sum(c.feasible for c in tuned.candidates)
    )
    assert rows["one-pass design fails"].split(", ") == [
        r.name for r in tuned.one_pass.verdict.failed
    ]
    assert best.rows[0][0] == str(tuned.best.index) and best.rows[0][2] == "yes"
    assert best.rows[0][3] == pytest.approx(tuned.best.objective)
    assert figure.png.startswith(b"\x89PNG")
