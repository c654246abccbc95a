"""Two processes on one campaign folder: the second is refused while the first holds it, from
opening the folder to writing its summary (issue 12 item 14)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from campaign_oscillator import make_spec

from flexsat.campaign import CampaignStore, StoreError, read_dataset, run_campaign

MINISAT = Path(__file__).resolve().parents[2] / "examples" / "minisat.toml"
CAMPAIGN = [sys.executable, "-m", "flexsat", "campaign", str(MINISAT), "--workers", "1"]


def test_the_folder_stays_locked_while_the_summary_is_written(tmp_path) -> None:
    seen = []

    def finish(table, outcome) -> None:
        seen.append(table.num_rows)
        spec = make_spec()
        with pytest.raises(StoreError, match=f"is being written by process {os.getpid()}"):
            CampaignStore.open(
                tmp_path, config_hash=spec.hash, samples=200, chunk_size=20, resume=True
            )

    run_campaign(make_spec(), tmp_path, progress_mode="silent", finish=finish)
    assert seen == [200]
    # Released afterwards.
    run_campaign(make_spec(), tmp_path, resume=True, progress_mode="silent")


def _stopped_in_its_summary(out: Path, args: list[str]) -> subprocess.Popen | None:
    """A first ``flexsat campaign`` frozen (SIGSTOP) while it writes its summary figure, or None
    where it got past the figure before the signal (then it is let finish)."""
    first = subprocess.Popen([*CAMPAIGN, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    figure = out / f".tmp-{first.pid}-histograms.png"
    deadline = time.monotonic() + 120
    while not figure.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    first.send_signal(signal.SIGSTOP)
    # Frozen inside the summary, under the folder's lock, only if its temporary figure is still
    # there: on a loaded machine this process can be descheduled between its look and the
    # signal while the first one renames the figure, releases the lock and prints its JSON (a
    # clean-clone suite once saw the second resume succeed so).
    if first.poll() is None and figure.exists():
        return first
    first.send_signal(signal.SIGCONT)
    first.communicate(timeout=120)
    return None


def test_a_second_resume_during_the_first_ones_summary_is_refused(tmp_path) -> None:
    for attempt in range(5):
        out = tmp_path / f"mc-{attempt}"
        args = ["--samples", "20000", "--chunk-size", "1000", "--out", str(out), "--json"]
        first = _stopped_in_its_summary(out, args)
        if first is not None:
            break
    else:
        pytest.skip("the first process could not be stopped inside its summary in 5 attempts")
    try:
        second = subprocess.run(
            [*CAMPAIGN, *args, "--resume"], capture_output=True, text=True, timeout=120
        )
    finally:
        first.send_signal(signal.SIGCONT)
    assert second.returncode == 2, second.stderr
    assert second.stderr == (
        f"flexsat campaign: error: {out}: is being written by process {first.pid}; wait for it "
        "to finish (or stop it) and run the command again\n"
    )
    assert second.stdout == ""
    stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr.decode()
    document = json.loads(stdout)
    assert document == json.loads((out / "summary.json").read_text())
    assert document["samples"] == read_dataset(out).num_rows == 20000
    assert not list(out.glob(".tmp-*"))
