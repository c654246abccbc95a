"""Seeded fuzzer of the command line on mutated configs: a result or a clear error, never a crash.

Each case is an example config (``examples/*.toml``, and a small ``[structure]`` model) with one
to three keys changed, drawn from its own seed (:func:`draw`, reproduced by ``python -c "from
tests.fuzz.test_config_fuzz import draw; print(draw(SEED))"``): a key set to an extreme or
wrong-typed value (1e308, 1e-300, 0, -0.0, NaN, inf, a huge integer, a string, a bool, an
array, a table), a number scaled (x 1e3, x 1e-3, x -1), an array entry changed, a key removed
or an unknown one added. ``flexsat modal``, ``design`` and ``simulate`` (``--json``) then run on
it, in this process through :func:`flexsat.cli.main` (a subprocess per case would cost 1 s of
imports each; ``test_config_fuzz_subprocess`` runs some as subprocesses too). Each run must
either

- exit 0 with exactly one JSON document on stdout, strict JSON (no NaN, no Infinity), whose
  nulls are only those documented with their reason (step metrics of axes not stepped or not
  settled, the coupling of the stepped axis, the note of a physical model, a requirement the
  command does not check or could not measure, see :func:`_verdict_null`), and ``simulate``
  and ``design`` say on stderr when the closed loop is unstable; or
- exit 2 with nothing on stdout and one error line on stderr, ``flexsat CMD: error: FILE:
  KEY ...``, naming the file and a key;

and never raise (any exception out of ``main`` is a traceback: the test fails with it). A
manoeuvre is shortened to 10 s unless the mutation sets ``simulation.t_final``.

    python -m pytest tests/fuzz/test_config_fuzz.py             # 40 configs, < 60 s
    python -m pytest tests/fuzz/test_config_fuzz.py --fuzz-long # 1,000 configs
"""

from __future__ import annotations

import collections
import copy
import io
import json
import math
import os
import pickle
import random
import re
import signal
import subprocess
import sys
import tomllib
import traceback
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reliability"))
from toml_writer import dumps

import flexsat.design
from flexsat.cli import main

_DESIGN = flexsat.design.design

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
COMMANDS = ("modal", "design", "simulate")
SHORT_RUNS = 40
LONG_RUNS = 1000
SEED = 20261223

STRUCTURE = {
    "name": "fe",
    "orbit": {"rate": 1e-3},
    "structure": {
        "coordinates": ["phi", "theta", "psi", "q"],
        "M": [[20.0, 0, 0, 1.0], [0, 12.0, 0, 0], [0, 0, 18.0, 0], [1.0, 0, 0, 1.0]],
        "K": [[0.0, 0, 0, 0], [0, 1e-5, 0, 0], [0, 0, 1e-5, 0], [0, 0, 0, 500.0]],
    },
    "wheels": {"max_torque": 0.1, "max_momentum": 1.0},
    "design": {"eigenvalues": {"roll": [-0.1, 0.1], "pitch": [-0.1, 0.1], "yaw": [-0.1, 0.1]}},
    "simulation": {"t_final": 10.0},
}  # fmt: skip


def _bases() -> dict[str, dict]:
    found = {p.name: tomllib.loads(p.read_text()) for p in sorted(EXAMPLES.glob("*.toml"))}
    found["structure"] = STRUCTURE
    return found


BASES = _bases()

EXTREMES: tuple[Any, ...] = (
    1e308, -1e308, 1e-300, -1e-300, 0.0, -0.0, math.nan, math.inf, -math.inf, 1e6, 1e-6, 1e12,
    -1.0, 2**63 - 1, -(2**63), 0, 1, 3,
)  # fmt: skip
WRONG_TYPES: tuple[Any, ...] = (
    "", "x", "minisat v1.2", "<script>alert(1)</script>", True, False, [], [1.0],
    [1.0, 2.0, 3.0, 4.0], {}, {"unknown": 1},
)  # fmt: skip
SCALES = (1e3, 1e-3, -1.0, 10.0, 0.1)


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a document (tables, arrays and their entries, leaves)."""
    found = [prefix] if prefix else []
    if isinstance(value, dict):
        for key, item in value.items():
            found += _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            found += _paths(item, (*prefix, i))
    return found


def _parent(document: dict, path: tuple) -> Any:
    target = document
    for key in path[:-1]:
        target = target[key]
    return target


def _scaled(value: Any, factor: float) -> Any:
    if isinstance(value, bool):
        return not value
    if isinstance(value, int | float):
        return value * factor
    if isinstance(value, list):
        return [_scaled(v, factor) for v in value]
    return value


def draw(case_seed: int) -> tuple[str, dict, list[str]]:
    """One fuzz case: the example's name, the mutated document, the changes (for messages)."""
    rng = random.Random(case_seed)
    name = rng.choice(sorted(BASES))
    document = copy.deepcopy(BASES[name])
    document.setdefault("simulation", {}).setdefault("t_final", 10.0)
    document["simulation"]["t_final"] = min(document["simulation"]["t_final"], 10.0)
    changes = []
    for _ in range(rng.choice((1, 1, 2, 3))):
        paths = _paths(document)
        path = rng.choice(paths)
        parent, key = _parent(document, path), path[-1]
        kind = rng.random()
        if kind < 0.45:
            value = rng.choice(EXTREMES)
        elif kind < 0.65:
            value = copy.deepcopy(rng.choice(WRONG_TYPES))
        elif kind < 0.85:
            value = _scaled(parent[key], rng.choice(SCALES))
        elif kind < 0.93 and isinstance(parent, dict):
            del parent[key]
            changes.append(f"del {path}")
            continue
        else:
            target = parent[key] if isinstance(parent[key], dict) else parent
            if isinstance(target, dict):
                target["unknown_key"] = 1.0
                changes.append(f"{path}.unknown_key = 1.0")
                continue
            value = rng.choice(EXTREMES)
        parent[key] = value
        changes.append(f"{path} = {value!r}")
    return name, document, changes


_ERROR = re.compile(r"^flexsat (\w+): error: (.+?)(?: or the command line)?: (\S+)")
_STEPPED_NULLS = ("coupling",)
_UNSTEPPED_NULLS = ("settling_time", "overshoot")


def _nulls(value: Any, prefix: str = "") -> list[str]:
    if value is None:
        return [prefix]
    if isinstance(value, dict):
        return [n for k, v in value.items() for n in _nulls(v, f"{prefix}.{k}" if prefix else k)]
    if isinstance(value, list):
        return [n for i, v in enumerate(value) for n in _nulls(v, f"{prefix}[{i}]")]
    return []


def _verdict_null(doc: dict, path: str) -> bool:
    """A null of ``"verdict"`` that docs/config.md#requirements explains."""
    verdict = doc["verdict"]
    if path == "verdict.pass":
        return all(row["pass"] is None for row in verdict["requirements"])
    found = re.fullmatch(r"verdict\.requirements\[(\d+)\]\.(achieved|margin|pass)", path)
    if found is None:
        return False
    row = verdict["requirements"][int(found[1])]
    if row["checked_on"].startswith("not checked by this command"):
        return True  # achieved, margin and pass all null
    # not measurable (an axis not settled: a failure), or an infinite lower-bounded margin
    explained = row["pass"] is False or (row["pass"] and row["name"].startswith("min_"))
    return found[2] != "pass" and row["achieved"] is None and explained


def _unexplained_nulls(command: str, doc: dict) -> list[str]:
    """Nulls of a document that the documented reasons do not explain."""
    left = []
    for path in _nulls(doc):
        if path == "note":
            continue  # a physical model has no note
        if path.startswith("verdict.") and _verdict_null(doc, path):
            continue
        found = re.fullmatch(r"modes\[(\d+)\]\.damping", path)
        if command == "modal" and found and "damping_undefined" in doc["modes"][int(found[1])]:
            continue  # a zero eigenvalue has no damping ratio, and the document says so
        if command == "simulate" and path.startswith("metrics."):
            _, metric, axis = path.split(".")
            stepped = abs(doc["reference"][("roll", "pitch", "yaw").index(axis)]) > 0
            if metric == "settling_time" and not (stepped and doc["metrics"]["settled"][axis]):
                continue  # NaN on unstepped or unsettled axes (flexsat.sim.StepMetrics)
            if metric == "overshoot" and not stepped:
                continue
            if metric == "coupling" and stepped:
                continue
        left.append(path)
    return left


def _strict(text: str) -> Any:
    def refuse(token: str) -> Any:
        raise ValueError(f"non-standard JSON number {token}")

    return json.loads(text, parse_constant=refuse)


def check_run(command: str, config: Path, code: int, out: str, err: str, case: str) -> str:
    """Assert the contract of one run (see the module docstring); return its outcome."""
    where = f"{command} {case}\nstderr:\n{err}"
    assert "Traceback" not in err, where
    if code == 0:
        doc = _strict(out)  # exactly one document: json.loads refuses trailing text
        assert isinstance(doc, dict), where
        assert not _unexplained_nulls(command, doc), (_unexplained_nulls(command, doc), where)
        if command == "design":
            assert doc["stable"] is (not doc["unstable_modes"]), where
            assert doc["stable"] or "closed loop is UNSTABLE" in err, where
        if command == "simulate" and not doc["stable"]:
            assert "closed loop is unstable" in err, where
        return "exit 0"
    assert code == 2, f"exit {code}: {where}"
    assert out == "", where
    errors = [line for line in err.splitlines() if line.startswith(f"flexsat {command}: error:")]
    assert len(errors) == 1 and err.rstrip("\n").endswith(errors[0]), where
    found = _ERROR.match(errors[0])
    assert found and found.group(2) == str(config), where  # names the file, then a key
    return "exit 2"


_DESIGNS: dict[bytes, Any] = {}


def _design_once(spacecraft: Any, options: Any) -> Any:
    """:func:`flexsat.design.design`, computed once per spacecraft and options.

    ``design`` and ``simulate`` of a config, and the many configs whose mutation is in another
    section, ask for the same design (1 s each): a pure function's result is reused.
    """
    key = pickle.dumps((spacecraft.params, options))
    if key not in _DESIGNS:
        _DESIGNS[key] = _DESIGN(spacecraft, options)
    return _DESIGNS[key]


class TooSlow(Exception):
    """A run took more than :data:`BUDGET` seconds (issue 12, item 11: slow failures)."""


BUDGET = 120
"""Seconds a run may take (in process; most take well under one)."""


def _too_slow(signum: int, frame: Any) -> None:
    raise TooSlow(f"more than {BUDGET} s")


def run_in_process(command: str, config: Path) -> tuple[int, str, str]:
    """``flexsat COMMAND CONFIG --json`` through :func:`flexsat.cli.main`: code, out, err.

    Raises :class:`TooSlow` after :data:`BUDGET` seconds.
    """
    out, err = io.StringIO(), io.StringIO()
    flexsat.design.design = _design_once
    previous = signal.signal(signal.SIGALRM, _too_slow)
    signal.alarm(BUDGET)
    try:
        with redirect_stdout(out), redirect_stderr(err):
            code = main([command, str(config), "--json"])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        flexsat.design.design = _DESIGN
    return code, out.getvalue(), err.getvalue()


def _write(tmp: Path, case_seed: int) -> tuple[Path, str]:
    name, document, changes = draw(case_seed)
    # The examples' modal data files (examples/modal_antenna.toml reads one beside it).
    for data in EXAMPLES.glob("*.csv"):
        if not (tmp / data.name).exists():
            (tmp / data.name).write_bytes(data.read_bytes())
    config = tmp / f"case-{case_seed}.toml"
    config.write_text(dumps(document))
    return config, f"seed {case_seed}, {name}: {'; '.join(changes)}"


def test_config_fuzz(fuzz_long, tmp_path_factory):
    runs = LONG_RUNS if fuzz_long else SHORT_RUNS
    tmp = tmp_path_factory.mktemp("configs")
    tally: collections.Counter = collections.Counter()
    cases: list[int] = []
    failures: list[str] = []

    @seed(SEED)
    @settings(
        max_examples=runs,
        deadline=None,
        database=None,
        derandomize=False,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.integers(0, 2**32 - 1))
    def one_config(case_seed: int) -> None:
        config, case = _write(tmp, case_seed)
        cases.append(case_seed)
        for command in COMMANDS:
            # Every failure is kept (with its traceback) and the fuzzer goes on, so that one
            # run gives the whole count; the test fails at the end if there is any.
            try:
                code, out, err = run_in_process(command, config)
                outcome = check_run(command, config, code, out, err, case)
            except TooSlow:
                outcome = "too slow"
                failures.append(f"{command} {case}: more than {BUDGET} s")
            except Exception:
                outcome = "traceback" if sys.exc_info()[0] is not AssertionError else "contract"
                failures.append(f"{command} {case}:\n{traceback.format_exc()}")
            tally[command, outcome] += 1
        config.unlink()

    one_config()
    configs = len(set(cases))
    print(f"\nconfig fuzz: {configs} configs, {sum(tally.values())} runs: "
          + ", ".join(f"{c} {o}: {n}" for (c, o), n in sorted(tally.items())))  # fmt: skip
    assert not failures, f"{len(failures)} failures:\n" + "\n".join(failures)
    assert configs >= min(runs, LONG_RUNS) * 0.95
    # Both outcomes are exercised: the fuzzer reaches the computations, not only the checks.
    assert tally["simulate", "exit 0"] > 0 and tally["design", "exit 2"] > 0


SUBPROCESS_SEEDS = (58, 23)  # paper with another roll eigenvalue runs; minisat refused (inertia)


def test_config_fuzz_subprocess(tmp_path):
    """A few of the cases as a user runs them: ``python -m flexsat`` in a fresh process."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    for case_seed in SUBPROCESS_SEEDS:
        config, case = _write(tmp_path, case_seed)
        for command in COMMANDS:
            done = subprocess.run(
                [sys.executable, "-m", "flexsat", command, str(config), "--json"],
                capture_output=True,
                text=True,
                timeout=300,
                check=False,
                env=env,
            )
            check_run(command, config, done.returncode, done.stdout, done.stderr, case)
