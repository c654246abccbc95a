"""The appendages on the command line: flexsat modal (and --sweep) and flexsat design on
examples/modal_antenna.toml, as subprocesses."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "modal_antenna.toml"


def _flexsat(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "flexsat", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_modal_names_the_antenna_modes_and_their_effective_mass():
    done = _flexsat("modal", str(EXAMPLE), "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    names = [m["name"] for m in document["modes"]]
    assert {f"antenna mode {k}" for k in range(1, 7)} <= set(names)
    assert "bending 1 antisymmetric" in names  # the panels keep their names
    retained = document["retained_effective_mass"]
    assert retained["directions"] == ["Tx", "Ty", "Tz", "Rx", "Ry", "Rz"]
    shares = retained["appendages"]["antenna"]
    # No axial modes (Tx); two bending modes a plane carry 86 % of the mass, 99.6 % of the
    # inertia about the interface; two torsion modes 99.9 %.
    np.testing.assert_allclose(shares, [0.0, 0.8627, 0.8627, 0.9989, 0.9962, 0.9962], atol=1e-4)


def test_modal_sweep_of_the_drive_angle(tmp_path):
    figure = tmp_path / "sweep.png"
    done = _flexsat(
        "modal", str(EXAMPLE), "--sweep", "antenna.angle=0:180:90", "--json", "--plot", str(figure)
    )
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert document["parameter"] == "antenna.angle" and document["unit"] == "deg"
    assert document["values"] == [0.0, 90.0, 180.0]
    frequencies = np.array(document["flexible_frequencies"])
    # The boom is symmetric: 180 degrees is 0 degrees; at 90 its bending planes swap and the
    # roll- and pitch-coupled modes move.
    np.testing.assert_allclose(frequencies[2], frequencies[0], rtol=1e-9)
    assert np.max(np.abs(frequencies[1] / frequencies[0] - 1)) > 0.05
    assert figure.stat().st_size > 1000


def test_modal_sweep_bad_input_exits_2(capsys):
    from flexsat.cli import main

    done = _flexsat("modal", str(EXAMPLE), "--sweep", "dish.angle=0:90:10")
    assert done.returncode == 2
    assert "no appendage 'dish' (appendages: antenna)" in done.stderr
    assert "Traceback" not in done.stderr
    for args, words in [
        (("--sweep", "antenna.angle=0:90"), "NAME=START:STOP:STEP"),
        (("--sweep", "antenna.angle=90:0:10"), "START <= STOP"),
        (("--plot", "x.png"), "only with --sweep"),
    ]:
        assert main(["modal", str(EXAMPLE), *args]) == 2
        assert words in capsys.readouterr().err


def test_design_decouples_from_the_antenna_by_name(tmp_path):
    from flexsat.design import design
    from flexsat.errors import ConfigError
    from flexsat.study import load

    done = _flexsat("design", str(EXAMPLE), "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    pairs = {(c["mode"], c["from"]): c["ea"] for c in document["decoupling"]}
    assert pairs[("roll", "antenna")] < 1e-4 and pairs[("yaw", "antenna")] < 1e-4
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE.read_text().replace('"torsion", "antenna"]', '"torsion", "dish"]', 1))
    (tmp_path / "antenna_modes.csv").write_bytes(
        (EXAMPLE.parent / "antenna_modes.csv").read_bytes()
    )
    with pytest.raises(ConfigError, match="one of pitch, yaw, bending, torsion, antenna") as info:
        load(bad)
    assert info.value.key == "design.decoupling.roll" and info.value.value == "dish"
    # Options made in Python are checked against the spacecraft by the design.
    study = load(EXAMPLE)
    options = dataclasses.replace(study.design, decoupling={"roll": ("dish",)})
    with pytest.raises(ConfigError, match="neither a coordinate kind nor an appendage") as info:
        design(study.spacecraft, options)
    assert info.value.key == "design.decoupling.roll" and info.value.value == "dish"
