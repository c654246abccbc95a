"""flexsat campaign and flexsat run under real signals: Ctrl-C (SIGINT to the process group, as
a terminal sends it) and SIGKILL, with real worker processes.

Promises (docs/reliability.md): workers die with the command, nothing but one line is printed
on Ctrl-C (exit 130), and a killed run's temporary folder is removed by the next run into the
same folder, never a live run's.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from reliability_support import EXAMPLES, FLEXSAT, running, wait_for, worker_children

MINISAT = str(EXAMPLES / "minisat.toml")
# Long enough never to finish before the signal (about a minute on one core).
CAMPAIGN = [*FLEXSAT, "campaign", MINISAT, "--samples", "400000", "--chunk-size", "500"]


def _start(command: list[str]) -> subprocess.Popen:
    # Its own session: a SIGINT to its process group is then exactly a terminal's Ctrl-C.
    return subprocess.Popen(command, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _chunks_done(folder: Path) -> int:
    try:
        return len(json.loads((folder / "manifest.json").read_text())["chunks"])
    except (OSError, ValueError, KeyError):
        return 0


def _partials(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f".{out.name}.partial-*"))


def _owned_by(process: subprocess.Popen, out: Path) -> Path | None:
    return next((p for p in _partials(out) if f".partial-{process.pid}-" in p.name), None)


def _workers_of(process: subprocess.Popen, count: int = 2) -> list[int]:
    workers = wait_for(lambda: len(worker_children(process.pid)) >= count or None, 120)
    assert workers, "the workers never started"
    # Past the first milliseconds of a new Python, where SIGINT's default action would still
    # end it silently, and into its imports (seconds), where it would raise KeyboardInterrupt.
    time.sleep(0.5)
    return worker_children(process.pid)


def _killed(process: subprocess.Popen, workers: list[int]) -> str:
    os.kill(process.pid, signal.SIGKILL)
    assert process.wait(timeout=30) == -signal.SIGKILL
    assert wait_for(lambda: not any(map(running, workers)), 2), "workers outlived the command"
    # The workers' stderr is the command's: it is closed once the last of them is gone.
    return process.stderr.read()


def _interrupted(process: subprocess.Popen, workers: list[int]) -> list[str]:
    os.killpg(process.pid, signal.SIGINT)
    assert process.wait(timeout=60) == 130
    assert wait_for(lambda: not any(map(running, workers)), 2), "workers outlived the command"
    return process.stderr.read().splitlines()


def test_campaign_killed_takes_its_workers_with_it_silently(tmp_path, linux_proc) -> None:
    out = tmp_path / "mc"
    process = _start([*CAMPAIGN, "--workers", "2", "--out", str(out)])
    workers = _workers_of(process)
    assert wait_for(lambda: _chunks_done(out) >= 1, 120)
    lines = _killed(process, workers).splitlines()
    # Only the announcement and progress: no worker traceback, no "leaked semaphore" warning.
    # (the loop analysed, then the announcement)
    assert lines[0].startswith("campaign: loop: "), lines
    assert lines[1].startswith("campaign: 400,000 samples"), lines
    assert all(line.startswith("campaign: ") for line in lines), lines


@pytest.mark.parametrize("moment", ["workers starting", "workers computing"])
def test_campaign_ctrl_c_prints_one_line(tmp_path, linux_proc, moment) -> None:
    out = tmp_path / "mc"
    process = _start([*CAMPAIGN, "--workers", "2", "--out", str(out)])
    workers = _workers_of(process)
    if moment == "workers computing":
        assert wait_for(lambda: _chunks_done(out) >= 1, 120)
    lines = _interrupted(process, workers)
    assert lines[-1] == (
        f"flexsat campaign: interrupted; the chunks done are kept, continue with --resume "
        f"--out {out}"
    ), lines
    # Before it, the announcement and progress only.
    assert lines[0].startswith("campaign: loop: "), lines
    assert lines[1].startswith("campaign: 400,000 samples"), lines
    assert all(line.startswith("campaign: ") for line in lines[:-1]), lines


def test_run_killed_leaves_a_folder_that_the_next_run_removes(tmp_path, linux_proc) -> None:
    out = tmp_path / "report"
    command = [*FLEXSAT, "run", MINISAT, "--out", str(out)]
    first = _start(command)
    assert wait_for(lambda: _owned_by(first, out), 120)
    first.kill()
    first.wait()
    left = _partials(out)
    assert len(left) == 1, "the killed run's staging folder stays (nothing could remove it)"
    second = _start(command)
    assert wait_for(lambda: _owned_by(second, out), 120)
    assert not left[0].exists(), "the next run removes the dead run's folder"
    # A third run at the same time must not remove the second's folder: its owner is alive.
    third = _start(command)
    assert wait_for(lambda: _owned_by(third, out), 120)
    assert _owned_by(second, out) is not None
    for process in (second, third):
        os.killpg(process.pid, signal.SIGINT)
    for process in (second, third):
        assert process.wait(timeout=60) == 130
        assert process.stderr.read().splitlines()[-1] == "flexsat run: interrupted"
    assert _partials(out) == [] and not out.exists()


def test_run_killed_takes_its_workers_with_it_silently(tmp_path, linux_proc) -> None:
    process = _start([*FLEXSAT, "run", MINISAT, "--out", str(tmp_path / "report")])
    workers = _workers_of(process)
    stderr = _killed(process, workers)
    assert "Traceback" not in stderr and "leaked" not in stderr, stderr


def test_run_ctrl_c_prints_one_line(tmp_path, linux_proc) -> None:
    out = tmp_path / "report"
    process = _start([*FLEXSAT, "run", MINISAT, "--out", str(out)])
    workers = _workers_of(process)
    lines = _interrupted(process, workers)
    assert lines[-1] == "flexsat run: interrupted"
    # Before it, only the progress lines of the steps.
    assert all(line.startswith("flexsat run: ") for line in lines), lines
    assert _partials(out) == [] and not out.exists()
