"""The paper's design (Table 4, Figure 4) and the [design] config, end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import flexsat
from flexsat import modal
from flexsat.cli import main
from flexsat.design import (
    TABLE_3,
    DesignOptions,
    Requirement,
    design,
    options_from_config,
    read_options,
)
from flexsat.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "examples" / "paper.toml"
MINISAT = ROOT / "examples" / "minisat.toml"

# The paper's Table 4, desired column (rad/s): expectations, not inputs (the design reads them
# from examples/paper.toml).
TABLE_4 = {"roll": -6.2e-2 + 3.5e-2j, "pitch": -8.7e-2 + 3.2e-2j, "yaw": -2.9 + 2.0j}


@pytest.fixture(scope="module")
def paper_json() -> dict:
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["design", str(PAPER), "--json"]) == 0
    return json.loads(out.getvalue())


@pytest.fixture(scope="module")
def paper_design():
    return design(flexsat.load(PAPER), read_options(PAPER))


def test_json_has_exactly_the_documented_keys(paper_json):
    assert list(paper_json) == [
        "gain", "modes", "condition_number", "gain_norm", "decoupling",
        "stable", "unstable_modes",  # added by the command line (issue 12, item 2)
        "loop", "loop_decoupling",  # the loop that flies and Table 3 on it (issue 14)
    ]  # fmt: skip
    assert paper_json["loop"]["loop"] == "state feedback u = K x, continuous"
    assert (paper_json["stable"], paper_json["unstable_modes"]) == (True, [])
    assert set(paper_json["modes"][0]) == {
        "name", "kind", "desired", "obtained", "damping", "natural_frequency",
    }  # fmt: skip
    assert set(paper_json["decoupling"][0]) == {"mode", "from", "ea", "pole_placement"}
    assert np.array(paper_json["gain"]).shape == (3, 14)


def test_orbital_modes_obtained_equal_table_4(paper_json):
    modes = {m["name"]: m for m in paper_json["modes"]}
    for axis, want in TABLE_4.items():
        got = complex(*modes[axis]["obtained"])
        assert abs(got - want) <= 1e-6 * abs(want), axis
        assert modes[axis]["kind"] == "orbital"
        assert modes[axis]["natural_frequency"] == pytest.approx(abs(want), rel=1e-6)
        assert modes[axis]["damping"] == pytest.approx(-want.real / abs(want), rel=1e-6)
    # Table 4's damping and natural frequency columns for the desired roll, pitch and yaw
    # (published to three digits: 0.870, 0.937, 0.824 and 0.0706, 0.0926, 3.53 rad/s; the
    # paper's "obtained" values are within about 1 % of its desired ones).
    assert modes["roll"]["damping"] == pytest.approx(0.870, abs=2e-3)
    assert modes["pitch"]["damping"] == pytest.approx(0.937, abs=3e-3)
    assert modes["yaw"]["damping"] == pytest.approx(0.824, abs=2e-3)
    assert modes["yaw"]["natural_frequency"] == pytest.approx(3.53, abs=1e-2)


def test_bending_modes_stay_at_open_loop_values(paper_json):
    open_loop = {m.name: m.eigenvalue for m in modal.analyse(flexsat.load(PAPER)).modes}
    bending = [m for m in paper_json["modes"] if m["kind"] == "bending"]
    assert len(bending) == 4
    for m in bending:
        want = open_loop[m["name"]]
        assert abs(complex(*m["obtained"]) - want) <= 1e-6 * abs(want), m["name"]
    # The panel frequencies of the paper's Table 4 (27.7 and 400 rad/s), antisymmetric ones.
    names = {m["name"]: m["natural_frequency"] for m in bending}
    assert names["bending 1 antisymmetric"] == pytest.approx(27.7, rel=2e-3)
    assert names["torsion 1 antisymmetric"] == pytest.approx(400.0, rel=1e-3)


def test_every_table_3_pair_decoupled_at_least_as_well_as_pole_placement(paper_json):
    pairs = {(c["mode"], c["from"]): c for c in paper_json["decoupling"]}
    assert set(pairs) == {(axis, kind) for axis, kinds in TABLE_3.items() for kind in kinds}
    # Panel coordinates that follow their attitude angle through the uncontrolled structure
    # (bending in the roll mode, torsion in the pitch mode) are fixed by the physics: the
    # achievable subspace leaves one value whatever the gain, and YT gets it too (to within
    # the 0.2 % that YT buys with a roll mode that is 94 % yaw).
    physics = {("roll", "bending"), ("pitch", "torsion")}
    for key, c in pairs.items():
        if key in physics:
            assert c["ea"] <= 1.01 * c["pole_placement"], key
            assert c["ea"] == pytest.approx(c["pole_placement"], rel=0.01), key
        else:
            assert c["ea"] < 1e-2 * c["pole_placement"], key
    # Roll from yaw and yaw from roll: what the gain decides, EA makes exact.
    assert pairs[("roll", "yaw")]["ea"] < 1e-9
    assert pairs[("yaw", "roll")]["ea"] < 1e-5


def test_gain_norm_and_condition_number_below_pole_placement(paper_design, paper_json):
    d = paper_design
    assert d.gain_norm < d.pole_placement_gain_norm
    assert d.condition_number < d.pole_placement_condition_number
    # a well-posed fit keeps the gain of order 1e2 (a naive one would reach 1e9)
    assert 10 < paper_json["gain_norm"] < 1e3
    assert paper_json["gain_norm"] == pytest.approx(d.gain_norm)


def test_gain_assigns_the_closed_loop(paper_design):
    sc = flexsat.load(PAPER)
    sys = sc.linearize()
    closed = np.linalg.eigvals(sys.A + sys.B @ paper_design.gain)
    for axis, want in TABLE_4.items():
        assert np.min(np.abs(closed - want)) <= 1e-6 * abs(want), axis
    assert paper_design.gain.shape == (3, 14)
    assert np.all(closed.real < 1e-9)  # no unstable mode left (panel modes undamped)


def test_compared_closed_loop_eigenvalues_in_frequency_order(paper_design):
    """The comparison's eigenvalues are A + B K's (matched one to one against an independent
    eigvals), in an order that does not depend on LAPACK's: by |lambda|, pairs together with
    the upper one first."""
    from flexsat.design.compare import by_frequency, compare_designs

    sc = flexsat.load(PAPER)
    sys = sc.linearize()
    ea = compare_designs(sc, paper_design).designs["ea"]
    got = ea.closed_loop_eigenvalues
    expected = np.linalg.eigvals(sys.A + sys.B @ paper_design.gain)
    assert got.shape == expected.shape
    left = list(expected)
    for value in got:
        k = int(np.argmin(np.abs(np.array(left) - value)))
        assert abs(left[k] - value) <= 1e-9 * max(1.0, abs(value))
        left.pop(k)
    assert np.all(np.diff(np.abs(got)) >= -1e-9 * np.abs(got[1:]))
    pairs = np.flatnonzero(got.imag > 0)
    assert pairs.size and np.all(got[pairs + 1] == np.conj(got[pairs]))
    # reversed or shuffled, the same order
    rng = np.random.default_rng(0)
    assert np.array_equal(by_frequency(rng.permutation(got)), got)


def test_requirement_gives_second_order_mode():
    req = Requirement(settling_time=80.0, overshoot=0.05)
    lam = req.eigenvalue()
    # overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = exp(pi Re / Im); 2 % settling 4 / -Re
    assert math.exp(math.pi * lam.real / lam.imag) == pytest.approx(0.05, rel=1e-12)
    assert 4.0 / -lam.real == pytest.approx(80.0, rel=1e-12)
    assert req.damping == pytest.approx(0.6901067, rel=1e-6)


def test_requirements_config_design_meets_them():
    import control

    options = read_options(MINISAT)
    result = design(flexsat.load(MINISAT), options)
    for axis in ("roll", "pitch", "yaw"):
        lam = options.eigenvalues[axis]
        got = next(m.obtained for m in result.modes if m.name == axis)
        assert abs(got - lam) <= 1e-6 * abs(lam)
        # the second-order mode alone meets the requirement it was computed from
        wn, zeta = abs(lam), -lam.real / abs(lam)
        info = control.step_info(
            control.tf([wn**2], [1, 2 * zeta * wn, wn**2]), SettlingTimeThreshold=0.02
        )
        assert info["Overshoot"] == pytest.approx(5.0, abs=0.05)
    assert result.gain_norm < result.pole_placement_gain_norm


def test_damped_bending_option_keeps_only_uncontrollable_modes():
    options = DesignOptions(dict(TABLE_4), keep_bending=False, bending_damping=0.05)
    result = design(flexsat.load(PAPER), options)
    by_name = {m.name: m for m in result.modes}
    for name in ("bending 1 symmetric", "torsion 1 symmetric"):
        assert by_name[name].damping == pytest.approx(0.05, rel=1e-6)
    for name in ("bending 1 antisymmetric", "torsion 1 antisymmetric"):
        assert abs(by_name[name].damping) < 1e-9  # no torque reaches them: kept


def test_figure_returns_matplotlib_figure(paper_design):
    from matplotlib.figure import Figure

    fig = paper_design.plot()
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 2
    # every open- and closed-loop eigenvalue is drawn on each panel
    lines = [line for line in fig.axes[0].lines if len(line.get_xdata()) == 1]
    assert len(lines) == 28


def test_cli_text_and_plot(tmp_path, capsys):
    plot = tmp_path / "figure4.png"
    assert main(["design", str(PAPER), "--plot", str(plot)]) == 0
    out, err = capsys.readouterr()
    assert "Table 4" in out and "Decoupling" in out and "pole placement" in out
    assert "Figure 4 written" in err
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["figure4.png"]


VALID = "[design]\neigenvalues = { roll = [-1.0, 1.0], pitch = [-1.0, 1.0], yaw = [-2.0, 1.0] }\n"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (VALID + "method = 'fast'\n", "design.method = 'fast'"),
        (VALID + "colour = 1\n", "design.colour"),
        ("[design]\neigenvalues = { roll = [1.0, 1.0] }\n", "design.eigenvalues.roll"),
        ("[design]\neigenvalues = { roll = [-1.0, 0.0] }\n", "imaginary part must be positive"),
        ("[design]\neigenvalues = { roll = [-1.0] }\n", "must have 2 entries"),
        (
            "[design]\neigenvalues = { roll = [-1.0, 1.0], pitch = [-1.0, 1.0] }\n",
            "design.eigenvalues.yaw: missing",
        ),
        (
            "[design]\neigenvalues = { roll = [-1.0, 1.0], pitch = [-1.0, 1.0], yaw = [-1, 2] }\n"
            "requirements = { roll = { settling_time = 10.0, overshoot = 0.1 } }\n",
            "not both",
        ),
        (
            "[design]\nrequirements = { roll = { settling_time = 10.0, overshoot = 1.5 } }\n",
            "design.requirements.roll.overshoot = 1.5",
        ),
        (
            "[design]\nrequirements = { roll = { settling_time = -1.0, overshoot = 0.1 } }\n",
            "settling_time = -1.0: must be positive",
        ),
        (VALID + "decoupling = { roll = ['spin'] }\n", "design.decoupling.roll = 'spin'"),
        (VALID + "decoupling = { roll = 'yaw' }\n", "must be an array"),
        (VALID + "keep_bending = 'yes'\n", "design.keep_bending = 'yes'"),
        (VALID + "fit_tolerance = 0.5\n", "design.fit_tolerance = 0.5"),
    ],
)
def test_bad_design_config(text, words):
    import tomllib

    with pytest.raises(ConfigError) as info:
        options_from_config(tomllib.loads(text)["design"], "x.toml")
    assert words in str(info.value)


def test_cli_bad_config_exits_2_without_partial_output(tmp_path, capsys):
    body = PAPER.read_text().split("\n[design]\n")[0] + "\n"
    config = tmp_path / "bad.toml"
    config.write_text(body + "[design]\neigenvalues = { roll = [1.0, 1.0] }\n")
    plot = tmp_path / "figure.png"
    assert main(["design", str(config), "--plot", str(plot), "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "design.eigenvalues.roll" in err and "Traceback" not in err
    assert not plot.exists()
    missing = tmp_path / "nodesign.toml"
    missing.write_text(body)
    assert main(["design", str(missing)]) == 2
    assert "missing section [design]" in capsys.readouterr().err


def test_rigid_spacecraft_design(tmp_path):
    import re

    text = re.sub(r"\[\[panels\]\].*?(?=\n\[wheels\])", "", MINISAT.read_text(), flags=re.S)
    # Every section is validated against the model: without panels, no panel damping to fix.
    text = re.sub(r'^"panels\.damping_ratio" = \{ nominal = .*$', "", text, flags=re.M)
    config = tmp_path / "rigid.toml"
    config.write_text(text)
    result = design(flexsat.load(config), read_options(config))
    assert result.gain.shape == (3, 6)
    assert [m.kind for m in result.modes] == ["orbital"] * 3
    pairs = {(c.mode, c.source): c.ea for c in result.decoupling}
    assert pairs[("roll", "yaw")] < 1e-12 and pairs[("yaw", "roll")] < 1e-12
    assert pairs[("roll", "bending")] == 0.0  # no panel coordinates to move


def test_cli_refuses_unknown_plot_format(tmp_path, capsys):
    assert main(["design", str(PAPER), "--plot", str(tmp_path / "figure.xyz")]) == 2
    assert "unknown image format 'xyz'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
