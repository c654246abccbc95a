"""The report's section Implementation, built from the study's own steps on the examples.

eosat (``[implementation]`` and ``[sensors]``) gets the section with its sampled loop, observer,
margins beside the continuous ones and the configured slew flown digitally; paper.toml (neither
section) gets none: the study leaves ``implementation`` None, results.json has no key for it,
and the report has no such section. The whole ``flexsat run`` of eosat takes up to an hour (its
mu-analysis), so the steps that feed the section are run here one by one.
"""

from __future__ import annotations

import json
import types
from pathlib import Path

import numpy as np
import pytest

from flexsat import sim
from flexsat import study as studies
from flexsat.design import design
from flexsat.design.loop import study_controller
from flexsat.report.document import Figure, Report, Table
from flexsat.report.markdown import render_markdown
from flexsat.report.results import ImplementationResults, SimulationResults
from flexsat.report.sections import implementation_section, margins_section
from flexsat.report.sections.implementation import notable_eigenvalues
from flexsat.report.study import _implementation
from flexsat.robustness import loop_margins

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def eosat(eosat_slew):
    loaded = studies.load(eosat_slew)
    sc = loaded.spacecraft
    found = {"design": design(sc, loaded.design)}
    _implementation(loaded, found)
    # the loop that flies, continuous: the observer-based controller ([sensors])
    controller = study_controller(loaded, found["design"])
    continuous = loop_margins(loaded.config.params, controller, loaded.robustness)
    options = loaded.simulation
    run = sim.simulate(sc, found["design"], reference=options.manoeuvre(sc), **options.integration)
    # the continuous manoeuvre of the configured axis, as the study's step manoeuvres hold it
    ea = types.SimpleNamespace(metrics={options.axis: {"nonlinear": sim.step_metrics(run)}})
    simulation = SimulationResults(options=options, ea=ea, comparison={})
    section = implementation_section(found["implementation"], continuous, simulation)
    return {
        "study": loaded,
        "results": found["implementation"],
        "continuous": continuous,
        "section": section,
        "run": run,
    }


def _table(section, key: str) -> Table:
    (table,) = [item for item in section.items if item.key == key]
    return table


def test_eosat_has_the_section(eosat):
    results: ImplementationResults = eosat["results"]
    section = eosat["section"]
    assert section.key == "implementation" and section.title == "Implementation"
    keys = [item.key for item in section.items]
    assert keys == [
        "implementation-settings",
        "implementation-eigenvalues",
        "implementation-attitude-modes",
        "implementation-margins",
        "implementation-manoeuvre-figure",
        "implementation-manoeuvre",
    ]
    assert isinstance(section.items[-2], Figure) and isinstance(section.items[-1], Table)
    settings = {row[0]: row[1] for row in _table(section, "implementation-settings").rows}
    assert settings["sample rate 1 / T"] == pytest.approx(10.0)
    assert settings["computational delay"] == 0.02
    assert settings["star tracker noise (1 sigma)"] == pytest.approx(5.0)
    assert results.loop.stable and results.observer.stable
    assert "observer-based" in results.flown_by
    text = render_markdown(
        Report(title="t", summary=(), metadata=(), sections=(section,)), figure_dir="figures"
    )
    assert "Implementation" in text and "spectral radius" in text


def test_the_eigenvalues_are_the_loops(eosat):
    results = eosat["results"]
    period = results.implementation.sample_time
    rows = _table(eosat["section"], "implementation-eigenvalues").rows
    loops = {row[0] for row in rows}
    assert loops == {"state feedback", "observer (Phi - L C)", "plant + observer + gain"}
    z = results.loop.eigenvalues
    slowest = [row for row in rows if row[0] == "state feedback" and row[1] == "slowest"]
    # the slowest is the spectral radius, and s = ln z / T maps back onto it
    assert slowest[0][3] == pytest.approx(results.loop.spectral_radius, rel=1e-12)
    for row in rows:
        assert np.exp(row[4] * period) == pytest.approx(row[2], rel=1e-12)
        assert row[3] < 1
    assert all(np.min(np.abs(z - row[2])) < 1e-12 for row in slowest)
    # least damped: no other eigenvalue of the loop has a smaller damping ratio
    s = np.log(z[(z != 0)]) / period
    least = min(-s.real / np.abs(s))
    damped = [row[5] for row in rows if row[0] == "state feedback"]
    assert min(damped) == pytest.approx(least, rel=1e-9)


def test_notable_eigenvalues_by_hand():
    z = np.array([0.5, 0.9, 0.0, 0.99 * np.exp(0.5j), 0.99 * np.exp(-0.5j), 0.3 + 0.6j])
    rows = notable_eigenvalues(z, 0.1, count=2)
    kinds = [(k, round(abs(v), 6)) for k, v, _ in rows]
    # |z| 0.99 and 0.9 are the slowest; of the rest 0.3+0.6j is less damped than 0.5
    assert kinds == [("slowest", 0.99), ("slowest", 0.9), ("least damped", 0.67082),
                     ("least damped", 0.5)]  # fmt: skip
    s = rows[0][2]
    assert s == pytest.approx(np.log(0.99) / 0.1 + 5j)


def test_margins_beside_the_continuous_ones(eosat):
    results, continuous = eosat["results"], eosat["continuous"]
    rows = _table(eosat["section"], "implementation-margins").rows
    by = {(row[0], row[1]): row[2:] for row in rows}
    for c, d in zip(
        continuous.margins.classical["input"].channels,
        results.margins.margins.classical["input"].channels,
        strict=True,
    ):
        assert by[(c.name, "phase margin (deg)")] == (c.phase_margin_deg, d.phase_margin_deg)
        assert by[(c.name, "delay margin (s)")] == (c.delay_margin_s, d.delay_margin_s)
        # the sampled observer loop loses phase (ZOH and 20 ms): 0.3 to 1 degree at the
        # 0.17-0.3 rad/s crossovers of the observer loop
        assert 0.3 < c.phase_margin_deg - d.phase_margin_deg < 1.0
    text = " ".join(eosat["section"].explanation)
    assert "Sampled loop: observer-based (steady-state Kalman filter)" in text
    assert "Continuous loop: observer-based" in text
    assert by[("wheel torques", "disk margin alpha, multiloop")][1] == pytest.approx(
        results.margins.margins.disk["input"].multiloop.alpha
    )
    # and the Margins section gains the sampled loop's tables and figure
    section = margins_section(continuous, results.margins)
    keys = [item.key for item in section.items]
    assert "margins-digital-classical" in keys and "margins-digital-figure" in keys
    digital = _table(section, "margins-digital-classical")
    assert digital.columns[-1].title == "delay margin (whole samples)"


def test_the_digital_slew(eosat):
    results, run = eosat["results"], eosat["run"]
    manoeuvre, metrics = results.manoeuvre, results.metrics
    options = eosat["study"].simulation
    assert options.profile == "slew" and manoeuvre.saturation
    assert manoeuvre.time[1] - manoeuvre.time[0] == pytest.approx(0.1)
    # the digital slew tracks the continuous one: same settling to 2 % within a few seconds,
    # small overshoot, peak torque within the wheels' 0.2 N m
    continuous = sim.step_metrics(run)
    assert metrics.settling_time[0] == pytest.approx(continuous.settling_time[0], abs=3.0)
    assert metrics.overshoot[0] < 1.0
    assert np.max(metrics.peak_torque) <= 0.2 + 1e-12
    rows = {row[0]: row[1:] for row in _table(eosat["section"], "implementation-manoeuvre").rows}
    assert rows["settling time 2 % (s)"] == (
        continuous.settling_time[0],
        metrics.settling_time[0],
    )
    assert rows["peak torque, rw1 (N m)"][1] == metrics.peak_torque[0]
    assert results.as_dict()["manoeuvre"]["flown_by"] == results.flown_by


def test_paper_has_no_implementation():
    paper = studies.load(studies.bundled_example("paper.toml"))
    assert paper.implementation is None and paper.sensors is None
    found = {"design": design(paper.spacecraft, paper.design)}
    _implementation(paper, found)
    assert found["implementation"] is None


def test_flexsat_run_on_eosat_without_the_mu_analysis(tmp_path, flexsat):
    # the whole report, but without [robustness] (its mu-analysis is the hour of the eosat run)
    # and without [campaign] (10,000 samples of the observer loop; the study's campaign is
    # tested on minisat and paper, tests/report/test_verdict.py)
    text = (EXAMPLES / "eosat.toml").read_text()
    start = text.index("# Robustness (flexsat robust)")
    config = tmp_path / "eosat.toml"
    config.write_text(text[:start])
    out = tmp_path / "report"
    done = flexsat("run", str(config), "--out", str(out), "--json", timeout=1500)
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    implementation = results["implementation"]
    assert implementation["options"]["sample_time"] == 0.1
    assert implementation["digital_loop"]["stable"] and implementation["observer"]["stable"]
    assert implementation["manoeuvre"]["flown_by"].startswith("the observer-based")
    digital = results["margins"]["digital"]
    assert digital["dt"] == 0.1 and digital["stable"]
    for key in ("implementation-settings", "implementation-margins", "margins-digital-disk"):
        assert key in results["tables"]
    page = (out / "report.html").read_text(encoding="utf-8")
    assert '<section id="implementation">' in page and "Digital controller (T = 0.1 s" in page
    summary = json.loads(done.stdout)["digital"]
    assert summary["stable"] and summary["spectral_radius"] < 1
    assert summary["worst_margins"]["phase_margin_deg"] == pytest.approx(
        min(abs(ch["phase_margin_deg"]) for ch in digital["input"]["classical"]["channels"])
    )
    assert (out / "figures" / "implementation-manoeuvre-figure.png").stat().st_size > 10_000
    assert (out / "figures" / "margins-digital-figure.png").stat().st_size > 10_000
