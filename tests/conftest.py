"""Shared fixtures, and the CPU code paths of every test process (``tests/cpu_paths.py``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest


def _pin_cpu_paths():
    """The same OpenBLAS and numpy kernels on every machine (``tests/cpu_paths.py``): set
    before numpy loads, in this process and so in the ones it starts; returns the module."""
    if "numpy" in sys.modules:
        raise RuntimeError(
            "numpy was imported before tests/conftest.py could pin its CPU code paths "
            "(tests/cpu_paths.py); a plugin that imports numpy must come after it"
        )
    path = Path(__file__).resolve().parent / "cpu_paths.py"
    spec = importlib.util.spec_from_file_location("cpu_paths", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.pin()
    return module


_CPU_PATHS = _pin_cpu_paths()

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def cpu_paths():
    """``tests/cpu_paths.py`` as this process pinned it."""
    return _CPU_PATHS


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


@pytest.fixture
def fuzz_long(request: pytest.FixtureRequest) -> bool:
    """True under ``--fuzz-long``: fuzzers run their full number of cases."""
    return bool(request.config.getoption("--fuzz-long"))


EOSAT_STEP = ("step = 0.002                       # rad", 'profile = "step"')
"""examples/eosat.toml's [simulation] lines: its 2 mrad step (the step requirements')."""


@pytest.fixture(scope="session")
def eosat_slew(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """examples/eosat.toml flying the 0.1 rad roll slew sized to half the wheels' limits (its
    [simulation] flies the 2 mrad step of its requirements), for the tests of slews."""
    text = (EXAMPLES / "eosat.toml").read_text()
    for line in EOSAT_STEP:
        assert line in text
    text = text.replace(EOSAT_STEP[0], "step = 0.1").replace(EOSAT_STEP[1], 'profile = "slew"')
    path = tmp_path_factory.mktemp("eosat-slew") / "eosat.toml"
    path.write_text(text)
    return path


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


@pytest.fixture(scope="session")
def sampled_plant():
    """``(a, b, c, period, delay) -> control.StateSpace``: the plant sampled with its delay,
    built from python-control's ``c2d`` (two zero-order holds, over ``period - delay`` and over
    ``delay``, composed), independently of :func:`flexsat.sim.sampled.delayed_zoh`: state
    ``[x_k, u_{k-1}]``, outputs ``C x_k``, ``dt = period``."""
    import control
    import numpy as np

    def build(a, b, c, period, delay):
        n, m = b.shape
        whole = control.ss(a, b, np.eye(n), np.zeros((n, m)))
        late = control.c2d(whole, period - delay, "zoh")
        early = control.c2d(whole, delay, "zoh")
        phi, gamma0, gamma1 = late.A @ early.A, late.B, late.A @ early.B
        return control.ss(
            np.block([[phi, gamma1], [np.zeros((m, n + m))]]), np.vstack([gamma0, np.eye(m)]),
            np.hstack([c, np.zeros((c.shape[0], m))]), 0, period,
        )  # fmt: skip

    return build
