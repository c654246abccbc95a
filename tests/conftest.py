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
