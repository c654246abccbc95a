"""Regenerate the stored ``flexsat run`` results that ``tests/report/test_results.py`` reads.

Run from the repository root, with the code whose results are to become the reference::

    PYTHONPATH=src python tests/data/results/regenerate.py            # paper, minisat, eosat
    PYTHONPATH=src python tests/data/results/regenerate.py minisat    # one example

Each example's ``flexsat run examples/<name>.toml --json`` is run in a fresh interpreter and its
``results.json`` stored here as ``<name>.json``, without what changes from run to run (the
``run`` block: date, timings, versions, paths; and the table of step timings), on the CPU code
paths the tests pin (``tests/cpu_paths.py``). Regenerate only for an intended change of the
numbers, and say in the commit message which numbers moved and why.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
EXAMPLES = ("paper", "minisat", "eosat")

# What differs between two runs of the same code: the run's metadata and its timings.
VOLATILE_KEYS = ("run",)
VOLATILE_TABLES = ("steps",)


def stable_part(results: dict[str, Any]) -> dict[str, Any]:
    """``results.json`` without the run's metadata and timings (equal between identical runs)."""
    kept = {key: value for key, value in results.items() if key not in VOLATILE_KEYS}
    kept["tables"] = {
        key: value for key, value in results["tables"].items() if key not in VOLATILE_TABLES
    }
    return kept


def pin_cpu_paths() -> dict[str, str]:
    """The test environment's OpenBLAS and numpy kernels (``tests/cpu_paths.py``) for the runs
    started from here, as the tests have them; returns what was set."""
    spec = importlib.util.spec_from_file_location("cpu_paths", ROOT / "tests" / "cpu_paths.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.pin()


def regenerate(name: str) -> Path:
    """Run ``flexsat run`` on ``examples/<name>.toml`` (on the tests' CPU code paths) and store
    its results here."""
    pin_cpu_paths()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "report"
        command = [
            sys.executable,
            "-c",
            "import sys; from flexsat.cli import main; sys.exit(main())",
            "run",
            str(ROOT / "examples" / f"{name}.toml"),
            "--out",
            str(out),
            "--json",
        ]
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        results = json.loads((out / "results.json").read_text())
    path = HERE / f"{name}.json"
    path.write_text(json.dumps(stable_part(results), indent=1) + "\n")
    return path


if __name__ == "__main__":
    for example in sys.argv[1:] or EXAMPLES:
        print(f"wrote {regenerate(example)}", file=sys.stderr)
