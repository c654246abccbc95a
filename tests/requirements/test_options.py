"""The [requirements] section: parsed values, and every bad value an error naming its key."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexsat.errors import ConfigError
from flexsat.requirements import Requirements, requirements_from_config
from flexsat.study import load

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_axes_and_keys_are_read_with_their_values():
    r = requirements_from_config(
        {
            "roll": {"settling_time": 12.0, "overshoot": 0.05, "coupling": 0.01},
            "yaw": {"steady_state_error": 1e-4},
            "max_tip_deflection": 0.002,
            "min_damping": "keep",
            "wheel_margin": 0.9,
            "min_stability_margin": 1.2,
            "max_failure_probability": 0.01,
        }
    )
    assert set(r.axes) == {"roll", "yaw"}
    assert r.axes["roll"].settling_time == 12.0
    assert r.axes["roll"].overshoot == 0.05
    assert r.axes["roll"].steady_state_error is None
    assert r.axes["yaw"].steady_state_error == 1e-4
    assert r.min_damping == "keep"
    assert r.wheel_margin == 0.9
    assert r.min_stability_margin == 1.2
    assert r.max_mu_rs is None
    assert r.max_failure_probability == 0.01


def test_an_empty_section_requires_nothing():
    assert requirements_from_config({}) == Requirements()


def test_eosat_has_the_requirements_of_its_design():
    r = load(EXAMPLES / "eosat.toml").requirements
    assert r is not None
    assert [r.axes[a].settling_time for a in ("roll", "pitch", "yaw")] == [12.0, 15.0, 15.0]
    assert {r.axes[a].overshoot for a in r.axes} == {0.05}
    assert {r.axes[a].steady_state_error for a in r.axes} == {1e-4}
    assert (r.max_mu_rs, r.min_disk_margin, r.disk_margin_location) == (1.0, 0.5, "input")


@pytest.mark.parametrize(
    ("section", "key", "reason"),
    [
        ({"max_tip_defection": 0.1}, "requirements.max_tip_defection", "unknown key"),
        ({"roll": {"settling": 12.0}}, "requirements.roll.settling", "unknown key"),
        ({"roll": 12.0}, "requirements.roll", "must be a table"),
        ({"roll": {"settling_time": "12 s"}}, "requirements.roll.settling_time", "a number"),
        ({"roll": {"settling_time": 0.0}}, "requirements.roll.settling_time", "positive"),
        ({"pitch": {"overshoot": -0.05}}, "requirements.pitch.overshoot", "not be negative"),
        ({"yaw": {"coupling": True}}, "requirements.yaw.coupling", "a number"),
        ({"max_tip_twist": -1e-3}, "requirements.max_tip_twist", "not be negative"),
        ({"min_damping": "kept"}, "requirements.min_damping", '"keep"'),
        ({"min_damping": 1.5}, "requirements.min_damping", "at most 1"),
        ({"wheel_margin": 0.0}, "requirements.wheel_margin", "positive"),
        ({"wheel_margin": 1.1}, "requirements.wheel_margin", "at most 1"),
        ({"max_mu_rs": -1.0}, "requirements.max_mu_rs", "not be negative"),
        ({"min_disk_margin": [0.5]}, "requirements.min_disk_margin", "a number"),
        ({"min_phase_margin_deg": 200.0}, "requirements.min_phase_margin_deg", "at most 180"),
        ({"max_failure_probability": 2.0}, "requirements.max_failure_probability", "at most 1"),
        ({"disk_margin_location": "plant"}, "requirements.disk_margin_location", "input"),
        (
            {"max_mu_rs": 1.0, "min_stability_margin": 1.0},
            "requirements.min_stability_margin",
            "not both",
        ),
    ],
)
def test_bad_values_name_their_key(section, key, reason):
    with pytest.raises(ConfigError, match=reason) as caught:
        requirements_from_config(section, "x.toml")
    assert caught.value.key == key
    assert str(caught.value).startswith(f"x.toml: {key}")


def test_the_loader_validates_the_section(tmp_path):
    config = tmp_path / "bad.toml"
    text = (EXAMPLES / "eosat.toml").read_text()
    config.write_text(text.replace("min_disk_margin = 0.5", "min_disk_margin = -0.5"))
    with pytest.raises(ConfigError) as caught:
        load(config)
    assert (
        str(caught.value) == f"{config}: requirements.min_disk_margin = -0.5: must not be negative"
    )
