"""Across processes over real parts: the simulated tool sends on slcan over a pseudo-terminal
pair, `pipeline record` receives in another process; the surveys are the in-memory path's."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipeline.files.calibration_file import save_calibration
from pipeline.runtime import RunContext, Runtime, SurveyCsvSink
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.run import scenario_reference
from tests.conftest import ROOT
from transports.testing.memory import MemoryTransport
from transports.testing.null_modem import null_modem

SC = Scenario(n_stations=3, station_s=30.0, drill_s=30.0).at_default_drift_rate()  # as the CLI
SIM_ARGS = ("--stations", "3", "--station-s", "30", "--drill-s", "30")


@pytest.fixture
def pty_pair() -> Iterator[tuple[str, str]]:
    with null_modem(poll_s=0.1) as ends:
        yield ends


def test_slcan_across_processes_gives_the_in_memory_surveys(
    pty_pair: tuple[str, str], tmp_path: Path
) -> None:
    tool_side, pipeline_side = pty_pair
    run = simulate_run(SC)
    cal = tmp_path / "cal.json"
    save_calibration(run.tool.calibration(), cal)
    site = ("--site", "31.32,48.68", "--date", "2026-12-01")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    record = ["record", f"can:slcan:{pipeline_side}?sleep_after_open=0", "-o"]
    record += [str(tmp_path / "live.mcap"), "--cal", str(cal)]
    record += ["--surveys", str(tmp_path / "live.csv"), "--idle-timeout", "20", "--quiet", *site]
    receiver = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *record], stderr=subprocess.PIPE, text=True, env=env
    )
    assert receiver.stderr is not None
    first = receiver.stderr.readline()
    assert "listening on can:slcan:" in first, first
    simulate = ["simulate", "-o", str(tmp_path / "sim"), *SIM_ARGS, "--outputs", "cal"]
    simulate += ["--send", f"can:slcan:{tool_side}?sleep_after_open=0"]
    sender = subprocess.run(
        [sys.executable, "-m", "pipeline", *simulate],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    assert sender.returncode == 0, sender.stderr
    assert f"sent {len(run_frames(run))} frames" in sender.stderr
    _, err = receiver.communicate(timeout=300)
    receiver.stderr.close()
    assert receiver.returncode == 0, err
    assert f"{len(run_frames(run))} frames, {len(run.samples)} samples, 3 surveys" in err

    memory_csv = tmp_path / "memory.csv"
    ctx = RunContext(calibration=run.tool.calibration(), reference=scenario_reference(SC))
    Runtime(ctx, sinks=[SurveyCsvSink(memory_csv)]).run(
        MemoryTransport(run_frames(run, "").frames())
    )
    assert (tmp_path / "live.csv").read_bytes() == memory_csv.read_bytes()
