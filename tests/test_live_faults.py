"""Live CAN faults (issue 12, item 8): ``--idle-timeout`` counts from the start, so a bus on
which nothing ever arrives does not record forever; "no frames for N s" is said while waiting;
an adapter unplugged mid-run (slcan over a pseudo-terminal whose other end is closed) ends the
run with the recording closed and readable, one error line, exit 1 and no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import can

from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from tests.conftest import ROOT, run_cli
from tests.test_mcap_chunking import _frames_read
from transports.can.logs import to_message
from transports.testing.null_modem import null_modem

ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def test_idle_timeout_fires_when_no_frame_ever_comes(tmp_path: Path) -> None:
    out = tmp_path / "quiet.mcap"
    t0 = time.monotonic()
    r = run_cli(
        "record",
        "can:virtual:nobody-sends-here",
        "-o",
        out,
        "--idle-timeout",
        "2.5",
        "--warn-idle",
        "1",
        "--quiet",
        timeout=60,
    )
    took_s = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    assert took_s < 30
    waits = [line for line in r.stderr.splitlines() if "no frames for" in line]
    assert waits == [f"pipeline record: warning: no frames for {n} s" for n in (1, 2)], r.stderr
    assert "0 frames" in r.stderr
    assert _frames_read(out)[0] == 0  # a whole, empty recording


def test_an_adapter_unplugged_mid_run_closes_the_recording(tmp_path: Path) -> None:
    frames = run_frames(simulate_run(Scenario(n_stations=2, station_s=10.0, drill_s=10.0)))
    sent = list(frames.frames())[:300]
    out = tmp_path / "live.mcap"
    with null_modem(poll_s=0.05) as (tool_side, pipeline_side):
        receiver = subprocess.Popen(
            [
                *(sys.executable, "-m", "pipeline", "record"),
                *(f"can:slcan:{pipeline_side}?sleep_after_open=0", "-o", str(out), "--quiet"),
            ],
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        assert receiver.stderr is not None
        assert "listening on can:slcan:" in receiver.stderr.readline()
        with can.Bus(interface="slcan", channel=tool_side, sleep_after_open=0) as tool:
            for frame in sent:
                tool.send(to_message(frame))
            time.sleep(3.0)  # everything sent has been read
    # leaving null_modem closed both pseudo-terminals' masters: the adapter is gone
    try:
        _, err = receiver.communicate(timeout=60)
    finally:
        if receiver.poll() is None:
            receiver.kill()
        receiver.stderr.close()
    assert receiver.returncode == 1, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert [line for line in lines if "error" in line] == lines[-1:], err
    assert lines[-1].startswith(f"pipeline record: error: can:slcan:{pipeline_side}")
    assert f"{len(sent)} frames" in lines[-1]
    assert _frames_read(out)[0] == len(sent)
