"""``flexsat design`` says which loop flies, and measures Table 3 on it.

On the small observer case of ``tests/conftest.py`` ([sensors]: the observer-based controller;
[implementation]: 10 Hz, 20 ms), as a subprocess. The other commands' ``"loop"``:
``flexsat margins`` on eosat's observer loop in tests/robust/test_digital_margins.py,
``flexsat robust`` in tests/cli/test_robust.py and ``flexsat campaign`` in
tests/campaign/test_cli.py (state feedback: minisat has no [sensors]); a campaign's samples
under the observer in tests/campaign/test_loop_campaign.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"
OBSERVER = "observer-based (steady-state Kalman filter)"


def _flexsat(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(SRC))
    return subprocess.run(
        [sys.executable, "-m", "flexsat", *args],
        capture_output=True, text=True, env=env, timeout=900, check=False,
    )  # fmt: skip


def _json(*args: str) -> tuple[dict, str]:
    done = _flexsat(*args, "--json")
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), done.stderr


def test_design_names_the_observer_loop(observer_config):
    document, stderr = _json("design", str(observer_config))
    loop = document["loop"]
    assert loop["feedback"] == "observer" and loop["loop"].startswith(OBSERVER)
    assert "digital (T = 0.1 s, torque 0.02 s later" in loop["loop"]
    assert loop["controller_states"] == 14 + 3 and len(loop["observer_eigenvalues"]) == 14
    assert f"loop: {OBSERVER}" in stderr
    pairs = [(c["mode"], c["from"]) for c in document["loop_decoupling"]]
    assert pairs == [(c["mode"], c["from"]) for c in document["decoupling"]]
