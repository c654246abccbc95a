"""flexsat campaign: the command end to end, its JSON, bad input, and a SIGKILLed run resumed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import dask
import distributed  # noqa: F401 (its config defaults must exist before dask.config.set)
import numpy as np
import pytest
from campaign_oscillator import chunks_done

from flexsat.campaign import read_dataset
from flexsat.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
PAPER = EXAMPLES / "paper.toml"
MINISAT = EXAMPLES / "minisat.toml"


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("cli") / "run"
    code = main(
        ["campaign", str(MINISAT), "--samples", "3000", "--chunk-size", "1000", "--out",
         str(folder), "--workers", "1", "--json"]
    )  # fmt: skip
    assert code == 0
    return folder, json.loads((folder / "summary.json").read_text())


def test_json_summary_agrees_with_the_dataset(finished, capsys) -> None:
    folder, document = finished
    table = read_dataset(folder)
    met = table.column("requirements_met").to_numpy()
    assert document["loop"] == "state feedback u = K x, continuous"  # minisat: no [sensors]
    assert document["samples"] == table.num_rows == 3000
    assert document["failure"]["failures"] == int((~met).sum())
    assert (
        document["failure"]["low"] <= document["failure"]["estimate"] <= document["failure"]["high"]
    )
    damping = table.column("attitude_damping").to_numpy()
    # The worst sample listed is the least damped failing one.
    assert document["worst"][0]["attitude_damping"] == pytest.approx(damping[~met].min())
    assert (folder / "histograms.png").stat().st_size > 10_000


def test_requirement_check_is_the_threshold_on_the_metric(finished) -> None:
    folder, _ = finished
    table = read_dataset(folder)
    damping = table.column("attitude_damping").to_numpy()
    stable = table.column("stable").to_numpy()
    assert np.array_equal(table.column("requirements_met").to_numpy(), stable & (damping >= 0.65))


def test_resume_of_a_finished_folder_prints_the_summary_again(finished, capsys) -> None:
    folder, _ = finished
    code = main(["campaign", str(MINISAT), "--samples", "3000", "--chunk-size", "1000", "--out",
                 str(folder), "--resume", "--json"])  # fmt: skip
    assert code == 0
    document = json.loads(capsys.readouterr().out)
    assert document["run"]["computed"] == 0 and document["run"]["resumed_from"] == 3000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--samples", "0"], "--samples = 0: must be at least 1"),
        (["--resume"], "holds a campaign of 3000 samples, not 10000"),
        (["--samples", "3000", "--chunk-size", "1000"], "holds a finished campaign"),
        (
            ["--samples", "3000", "--chunk-size", "500", "--resume"],
            "chunks of 1000 samples, not 500",
        ),
        (["--scheduler", "tcp://127.0.0.1:9"], "cannot connect to a Dask scheduler"),
    ],
)
def test_bad_input_is_one_message_and_exit_2(finished, capsys, args, message) -> None:
    folder, _ = finished
    before = sorted(p.name for p in folder.iterdir())
    if "--scheduler" in args:
        folder = folder.parent / "never"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(["campaign", str(MINISAT), "--out", str(folder), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert sorted(p.name for p in finished[0].iterdir()) == before
    assert not (finished[0].parent / "never").exists()


def test_config_without_a_campaign_section_is_refused(tmp_path, capsys) -> None:
    config = tmp_path / "plain.toml"
    text = MINISAT.read_text()
    config.write_text(text[: text.index("\n[campaign]\n")])
    assert main(["campaign", str(config), "--out", str(tmp_path / "out")]) == 2
    assert "campaign: missing section [campaign]" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_sigkill_mid_campaign_then_resume_gives_the_uninterrupted_dataset(tmp_path, capsys) -> None:
    killed, uninterrupted = tmp_path / "killed", tmp_path / "uninterrupted"
    campaign = ["campaign", str(MINISAT), "--samples", "16000", "--chunk-size", "500"]
    script = "import sys; from flexsat.cli import main; sys.exit(main())"
    process = subprocess.Popen(
        [sys.executable, "-c", script, *campaign, "--workers", "2", "--out", str(killed)],
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while chunks_done(killed) < 4 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert 4 <= chunks_done(killed) < 32, "the kill must land mid-campaign"
    assert main([*campaign, "--workers", "1", "--out", str(killed), "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["run"]["resumed_from"] >= 2000
    assert main([*campaign, "--workers", "1", "--out", str(uninterrupted), "--json"]) == 0
    assert read_dataset(killed).equals(read_dataset(uninterrupted))


def test_manoeuvre_campaign_of_the_paper_example(tmp_path, capsys) -> None:
    folder = tmp_path / "manoeuvre"
    code = main(["campaign", str(PAPER), "--samples", "60", "--chunk-size", "30", "--workers",
                 "1", "--out", str(folder), "--json"])  # fmt: skip
    assert code == 0
    document = json.loads(capsys.readouterr().out)
    table = read_dataset(folder)
    assert document["compute"] == "manoeuvre" and document["worst_by"] == "settling_time"
    settling = table.column("settling_time").to_numpy()
    overshoot = table.column("overshoot").to_numpy()
    damping = table.column("attitude_damping").to_numpy()
    # paper.toml: attitude damping >= 0.79, settling <= 65 s, overshoot <= 1 %.
    expected = (damping >= 0.79) & (settling <= 65.0) & (overshoot <= 1.0)
    assert np.array_equal(table.column("requirements_met").to_numpy(), expected)
    ranked = settling[~expected] if (~expected).any() else settling
    assert document["worst"][0]["settling_time"] == pytest.approx(np.nanmax(ranked))


def test_only_the_sections_a_campaign_uses_enter_its_identity(tmp_path) -> None:
    from flexsat.campaign import build_campaign

    edited = tmp_path / "edited.toml"
    text = MINISAT.read_text()
    edited.write_text(text.replace("t_final = 200.0", "t_final = 150.0"))
    assert "t_final = 150.0" in edited.read_text()
    # minisat.toml computes eigenvalues: its [simulation] does not matter, its seed does.
    assert build_campaign(edited)[0].hash == build_campaign(MINISAT)[0].hash
    edited.write_text(text.replace("seed = 20261213", "seed = 20261214"))
    assert build_campaign(edited)[0].hash != build_campaign(MINISAT)[0].hash


def test_a_chunk_copied_over_another_is_computed_again_by_resume(tmp_path) -> None:
    # The reproduction: cp chunk-000003.parquet chunk-000002.parquet, then --resume.
    out = tmp_path / "mc"
    campaign = [sys.executable, "-m", "flexsat", "campaign", str(MINISAT), "--samples", "2000",
                "--chunk-size", "500", "--workers", "1", "--out", str(out), "--json"]  # fmt: skip
    first = subprocess.run(campaign, capture_output=True, text=True, check=True)
    (out / "chunk-000002.parquet").write_bytes((out / "chunk-000003.parquet").read_bytes())
    resumed = subprocess.run([*campaign, "--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    message = (
        f"campaign: {out / 'chunk-000002.parquet'}: holds chunk 3 (samples 1500..1999), not "
        "chunk 2; computing chunk 2 (samples 1000..1499) again"
    )
    assert message in resumed.stderr.splitlines()
    before, after = json.loads(first.stdout), json.loads(resumed.stdout)
    assert after["run"]["computed"] == 500 and after["run"]["recomputed_chunks"] == [message[10:]]
    assert after["failure"] == before["failure"]
    assert read_dataset(out).column("index").to_pylist() == list(range(2000))
