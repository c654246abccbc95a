"""Fixtures of the spacecraft tests: the bundled examples and small config writers."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pytest

import flexsat
from flexsat.spacecraft import Spacecraft

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

# The finite-element beam (fe_beam.py, here) and the stored models' builder
# (tests/data/models/regenerate.py) are helpers the tests import by module name.
for _folder in (
    Path(__file__).resolve().parent,
    Path(__file__).resolve().parents[1] / "data" / "models",
):
    if str(_folder) not in sys.path:
        sys.path.insert(0, str(_folder))


@pytest.fixture(scope="session")
def paper() -> Spacecraft:
    """The calibrated paper model."""
    return flexsat.load(EXAMPLES / "paper.toml")


@pytest.fixture(scope="session")
def minisat() -> Spacecraft:
    """The physical minisat."""
    return flexsat.load(EXAMPLES / "minisat.toml")


@pytest.fixture
def write_config(tmp_path: Path) -> Callable[[str], Path]:
    """Write a TOML text to a file and return its path."""
    counter = iter(range(1_000_000))

    def write(text: str) -> Path:
        path = tmp_path / f"config{next(counter)}.toml"
        path.write_text(text)
        return path

    return write


def toml_value(value: object) -> str:
    """A Python value as TOML (numbers, strings, booleans, nested arrays)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def to_toml(document: dict) -> str:
    """A two-level document (tables and arrays of tables) as TOML text."""
    lines = [
        f"{k} = {toml_value(v)}"
        for k, v in document.items()
        if not isinstance(v, dict | list)
        or (isinstance(v, list) and not (v and isinstance(v[0], dict)))
    ]
    for key, value in document.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in value.items()]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for table in value:
                lines.append(f"[[{key}]]")
                lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def panel(side: str = "+y", **changes: object) -> dict:
    """One minisat panel as a config table."""
    table = {
        "side": side,
        "length": 2.0,
        "width": 0.266,
        "mass": 2.618,
        "bending_stiffness": 1.3e3,
        "torsional_stiffness": 2.0e3,
    }
    table.update(changes)
    return table


def minisat_document() -> dict:
    """The minisat config as a dict, to mutate in tests."""
    return {
        "name": "test",
        "hub": {"inertia": [14.11, 12.072, 12.60], "size": [0.6, 0.6, 0.6]},
        "orbit": {"altitude": 700e3},
        "panels": [panel("+y"), panel("-y")],
        "wheels": {"max_torque": 0.1, "max_momentum": 1.0},
    }
