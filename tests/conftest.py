"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def examples_dir() -> Path:
    """The bundled example configs."""
    return EXAMPLES


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--fuzz-long",
        action="store_true",
        default=False,
        help="run the fuzzers of tests/fuzz at full length (>= 1,000 cases each)",
    )
    parser.addoption(
        "--long-examples",
        action="store_true",
        default=False,
        help="also run `flexsat run` on examples/eosat.toml (up to an hour) in tests/report",
    )


@pytest.fixture
def fuzz_long(request: pytest.FixtureRequest) -> bool:
    """True under ``--fuzz-long``: fuzzers run their full number of cases."""
    return bool(request.config.getoption("--fuzz-long"))


def observer_config_text() -> str:
    """examples/paper.toml made small for the observer loop's tests: damped panels (a Kalman
    filter needs them), [sensors] (star tracker and gyros) and [implementation] (10 Hz, 20 ms),
    an eigenvalue campaign, and a [robustness] section of two real parameters (the panels'
    damping +-99 %, the yaw inertia +-20 %) on 20 frequencies, no unmodelled dynamics."""
    import re

    text = (EXAMPLES / "paper.toml").read_text()
    text = re.sub(r"(?m)^damping_ratio = 0\.0\b.*$", "damping_ratio = 0.005", text)
    text = re.sub(r'(?m)^compute = "manoeuvre".*$', 'compute = "eigenvalues"', text)
    text = re.sub(r"(?m)^max_(settling_time|overshoot) = .*\n", "", text)
    text = text.replace("points = 200 }", "points = 20 }")
    text = re.sub(r"(?ms)^\[robustness\.unmodelled\]\n.*?\n\n", "", text)
    text = re.sub(
        r"(?ms)^\[robustness\.parameters\]\n.*?\n\n",
        '[robustness.parameters]\n"panels.damping_ratio" = { nominal = 0.005, percentage = 99 }\n'
        '"hub.inertia.z" = { percentage = 20 }\n\n',
        text,
    )
    return text + (
        "\n[sensors]\nstar_tracker = { noise = 5.0, rate = 10.0 }\n"
        "gyro = { angle_random_walk = 1e-6, bias_instability = 1e-7 }\n"
        "\n[implementation]\nsample_time = 0.1\ndelay = 0.02\n"
    )


@pytest.fixture(scope="session")
def observer_config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:func:`observer_config_text` written to a file."""
    path = tmp_path_factory.mktemp("observer") / "observer.toml"
    path.write_text(observer_config_text())
    return path
