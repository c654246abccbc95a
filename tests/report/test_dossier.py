"""The report of a spacecraft that does not reproduce the paper is its own design dossier.

Only a config with ``reproduces = "paper"`` (examples/paper.toml) gets the paper's columns,
comparisons and notes; minisat.toml's report has none of them, and its opening paragraph says
what holds and what does not, from the results it has. The runs are those of test_run.py (one
``flexsat run`` per example per session).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from flexsat.report.document import format_cell


def _text(run) -> tuple[str, str]:
    out = run["out"]
    return (out / "report.md").read_text(encoding="utf-8"), (out / "report.html").read_text(
        encoding="utf-8"
    )


@pytest.mark.parametrize("run", ["minisat.toml"], indirect=True)
def test_minisat_report_has_nothing_of_the_paper(run):
    markdown, page = _text(run)
    # No paper word anywhere: not in the tables, notes, captions, summary or about section.
    assert re.search(r"paper", markdown, re.IGNORECASE) is None
    assert re.search(r"paper", page, re.IGNORECASE) is None
    tables = run["results"]["tables"]
    for key, table in tables.items():
        assert "paper" not in table["caption"].lower(), key
        assert not any("paper" in column.lower() for column in table["columns"]), key
    # No Table 1 / Table 4 beside the paper, no numbered figure of the paper.
    assert not {"table-1-open-loop", "table-3-decoupling-rules", "table-4-eigenvalues"} & set(
        tables
    )
    assert not any(p.name.startswith("figure-") for p in (run["out"] / "figures").iterdir())
    assert "Table 3" not in markdown and "Figure 7" not in markdown
    # Nor the note on the paper's diverging roll pair, true only of the calibrated model.
    assert "diverging roll pair shows -1" not in markdown
    # Its own modes: name, kind, eigenvalue, damping, natural frequency, as in results.modal.
    modes = tables["open-loop-modes"]
    assert modes["columns"] == [
        "mode",
        "kind",
        "eigenvalue (rad/s)",
        "damping ratio",
        "natural frequency (rad/s)",
    ]
    by_name = {row[0]: row for row in modes["rows"]}
    for mode in run["results"]["modal"]["modes"]:
        row = by_name[mode["name"]]
        assert row[1] == mode["kind"]
        assert row[3] == pytest.approx(mode["damping"])
        assert row[4] == pytest.approx(mode["natural_frequency"])


@pytest.mark.parametrize("run", ["minisat.toml"], indirect=True)
def test_minisat_design_requested_against_obtained(run):
    tables = run["results"]["tables"]
    design = {m["name"]: m for m in run["results"]["design"]["modes"]}
    rows = tables["closed-loop-eigenvalues"]["rows"]
    assert {row[0] for row in rows} == set(design)
    for name, kind, requested, obtained, miss, damping, frequency in rows:
        assert (kind, requested, obtained) == (
            design[name]["kind"],
            design[name]["desired"],
            design[name]["obtained"],
        )
        assert (damping, frequency) == pytest.approx(
            (design[name]["damping"], design[name]["natural_frequency"])
        )
        difference = abs(complex(*obtained) - complex(*requested)) / abs(complex(*requested))
        assert miss == pytest.approx(difference, abs=1e-15)
        # The requirements give the attitude modes second-order eigenvalues met to 1e-6.
        assert miss < 1e-6
    # minisat's Table-3 rules tie two roll-mode entries to the panels: fitted, not forced.
    fitted = tables["fitted-entries"]["rows"]
    assert len(fitted) == 2
    assert {row[1] for row in fitted} == {"q1", "q2"}
    for _, _, _, desired, achieved, miss in fitted:
        assert miss == pytest.approx(abs(achieved - desired))
        assert 1e-7 < miss < 1e-3


@pytest.mark.parametrize("run", ["minisat.toml"], indirect=True)
def test_minisat_opening_paragraph_states_the_facts(run):
    markdown, _ = _text(run)
    results = run["results"]
    # The first paragraph after the metadata list: no [requirements], no verdict (said so);
    # the facts follow.
    first, opening = markdown.split("\n\n")[2:4]
    assert first.startswith("No requirements were given")
    assert results["verdict"] is None
    assert opening.startswith("What holds for 'minisat' and what does not")
    assert results["designs"]["ea"]["stable"] is True
    assert "The EA closed loop is stable" in opening
    lower, upper = results["robustness"]["robust_stability"]["margin_bounds"]
    assert lower >= 1 and results["robustness"]["robust_stability"]["robust_stable"] is True
    assert f"robust stability margin is ≥ 1 (certified lower bound {format_cell(lower)}" in (
        opening
    )
    assert f"bounds {format_cell(lower)} to {format_cell(upper)}" in opening
    fitted = results["tables"]["fitted-entries"]["rows"]
    largest = max(row[5] for row in fitted)
    assert (
        f"{len(fitted)} specified eigenvector entries could only be fitted, not forced "
        f"(largest miss {largest:.3g})" in opening
    )
    steps = results["simulation"]["ea"]
    for axis in ("roll", "pitch", "yaw"):
        nonlinear = steps[axis]["nonlinear"]
        assert nonlinear["settled"][axis] is True
        assert f"{axis} in {format_cell(nonlinear['settling_time'][axis])} s" in opening
    assert "each 0.1 rad nonlinear step reaches its reference within 2 %" in opening
    assert "NOT" not in opening


@pytest.mark.parametrize("run", ["paper.toml"], indirect=True)
def test_paper_report_still_beside_the_paper(run):
    markdown, _ = _text(run)
    tables = run["results"]["tables"]
    assert "paper eigenvalue (rad/s)" in tables["table-1-open-loop"]["columns"]
    assert "paper damping" in tables["table-4-eigenvalues"]["columns"]
    assert "diverging roll pair shows -1" in markdown
    assert "paper (Figure 7, text)" in tables["mu-peaks"]["columns"]
    assert (run["out"] / "figures" / "figure-7-mu.png").exists()
    assert "reruns the study of the paper" in markdown


def test_unknown_reproduces_is_exit_2_naming_the_key(flexsat, tmp_path):
    text = (Path(__file__).resolve().parents[2] / "examples" / "paper.toml").read_text()
    assert 'reproduces = "paper"' in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('reproduces = "paper"', 'reproduces = "nonsense"'))
    done = flexsat("run", str(bad), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1
    assert str(bad) in lines[0] and "reproduces = 'nonsense'" in lines[0]
    assert "known: 'paper'" in lines[0]
    assert not (tmp_path / "out").exists()
