"""``flexsat run`` gives the numbers it gave before: results.json against stored references.

The references in ``tests/data/results/<example>.json`` are the ``results.json`` of ``flexsat
run examples/<example>.toml`` (without the run's date, timings and versions). Every number must
agree to 1e-12 relative, every string and flag exactly, with the same keys. A change that is
meant to move numbers (a tighter mu bound, a better fit) regenerates them with one command, and
its commit says which numbers moved and why::

    PYTHONPATH=src python tests/data/results/regenerate.py [paper minisat eosat]

This reuses the runs of ``tests/report/test_run.py`` (one per example per session); eosat's
(its 39-state observer-based loop) takes about 45 s on 2 idle cores (2026-12-24).

The numbers hold in the test environment that ``constraints.txt`` pins (the README's test
command), on the CPU code paths that ``tests/cpu_paths.py`` pins (the same OpenBLAS and numpy
kernels on every x86-64 machine with AVX2): another numpy, scipy or python-control, or another
CPU's kernels, moves them at rounding, orders eigenvalues differently or picks another of the
equally good YT gains. Update both together.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "data" / "results"
RTOL = 1e-12


def _stable_part():
    spec = importlib.util.spec_from_file_location("regenerate", DATA / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.stable_part


def differences(got, expected, path="results"):
    """Every place where ``got`` differs from ``expected``: keys, lengths, strings, numbers."""
    if isinstance(expected, dict):
        if not isinstance(got, dict):
            return [f"{path}: {type(got).__name__}, expected an object"]
        found = [f"{path}: keys {sorted(set(got) ^ set(expected))} differ"] * (
            set(got) != set(expected)
        )
        for key in set(got) & set(expected):
            found += differences(got[key], expected[key], f"{path}.{key}")
        return found
    if isinstance(expected, list):
        if not isinstance(got, list) or len(got) != len(expected):
            return [f"{path}: {got!r:.80} != {expected!r:.80}"]
        return [
            found
            for i, (a, b) in enumerate(zip(got, expected, strict=True))
            for found in differences(a, b, f"{path}[{i}]")
        ]
    number = (int, float)
    if isinstance(expected, number) and not isinstance(expected, bool):
        same_type = isinstance(got, number) and not isinstance(got, bool)
        if same_type and math.isclose(got, expected, rel_tol=RTOL, abs_tol=0.0):
            return []
        return [f"{path}: {got!r} != {expected!r}"]
    if got == expected and type(got) is type(expected):
        return []
    return [f"{path}: {got!r} != {expected!r}"]


def test_the_comparison_sees_a_change():
    expected = {"a": [1.0, "x", {"b": 2.5e-14}], "c": True}
    assert differences(json.loads(json.dumps(expected)), expected) == []
    assert differences({"a": [1.0, "x", {"b": 2.5e-14 * (1 + 1e-11)}], "c": True}, expected)
    assert differences({"a": [1.0, "x", {"b": 2.5e-14}], "c": 1}, expected)
    assert differences({"a": [1.0, "x", {"b": 2.5e-14}]}, expected)
    assert differences({"a": [1.0, "y", {"b": 2.5e-14}], "c": True}, expected)


@pytest.mark.parametrize("run", ["paper.toml", "minisat.toml", "eosat.toml"], indirect=True)
def test_results_are_unchanged(run):
    name = run["config"].stem
    expected = json.loads((DATA / f"{name}.json").read_text())
    found = differences(_stable_part()(run["results"]), expected)
    assert not found, (
        f"{len(found)} differences from tests/data/results/{name}.json (regenerate only for an "
        "intended change, see this module's docstring)"
        + "".join(f"; {pin}" for pin in unpinned())
        + ":\n"
        + "\n".join(found[:40])
    )


def unpinned() -> list[str]:
    """The packages installed at another version than ``constraints.txt`` pins."""
    from importlib.metadata import PackageNotFoundError, version

    found = []
    for line in (DATA.parents[2] / "constraints.txt").read_text().splitlines():
        if "==" not in line or line.lstrip().startswith("#"):
            continue
        package, pinned = line.strip().split("==")
        try:
            installed = version(package)
        except PackageNotFoundError:
            installed = "not installed"
        if installed != pinned:
            found.append(f"{package} {installed}, constraints.txt pins {pinned}")
    return found


def test_the_test_environment_is_the_pinned_one():
    # the stored results hold in this environment only (see the module docstring)
    assert unpinned() == [], "install with the README's test command (-c constraints.txt)"


def test_the_cpu_code_paths_are_the_pinned_ones(cpu_paths):
    # and on these kernels (tests/cpu_paths.py, pinned by tests/conftest.py before numpy loads):
    # OpenBLAS's Haswell ones, numpy's loops up to X86_V3, whatever the machine's CPU
    import os

    import numpy as np
    from threadpoolctl import threadpool_info

    if not cpu_paths.pin():
        pytest.skip("not an x86-64 machine with AVX2 and FMA: the stored numbers may differ")
    assert {key: os.environ.get(key) for key in cpu_paths.PINS} == cpu_paths.PINS
    openblas = [info for info in threadpool_info() if info["internal_api"] == "openblas"]
    assert {info["architecture"] for info in openblas} == {"Haswell"}
    features = np._core._multiarray_umath.__cpu_features__
    assert features["X86_V3"] and not features["X86_V4"]
