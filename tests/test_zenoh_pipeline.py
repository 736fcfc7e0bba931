"""Mud-pulse over Zenoh into the pipeline runtime, across processes (issue 4 acceptance).

A router process stands in for zenohd; `pipeline mudpulse-decode` in a second process decodes a
simulated standpipe-pressure record and publishes the frames; `pipeline record` in a third
subscribes, runs the frames through the runtime (mud-pulse stage, surveys, QC) and records them.
Its surveys equal those of the in-memory path (the same frames through a MemoryTransport), and
the recording replays to the same surveys.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from estimators.core.reference import Reference
from pipeline.files.calibration_file import load_calibration
from pipeline.runtime import RunContext, Runtime, SurveyCsvSink
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.outputs import write_outputs
from tests.conftest import ROOT, run_cli
from tests.test_zenoh_mudpulse import _free_port
from transports.base import RawFrame
from transports.mudpulse import decode_pressure
from transports.mudpulse.frames import frame_json
from transports.testing.memory import MemoryTransport

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
VALUE_COLUMNS = (
    "station",
    "inc_deg",
    "azi_deg",
    "gtf_deg",
    "gl_g",
    "hl_nt",
    "dip_deg",
    "temp_c",
    "inc_bench_deg",
    "azi_bench_deg",
    "qc",
    "stream",
    "source",
)
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("zenoh-pipeline")
    run = simulate_run(Scenario(seed=8, n_stations=4, drill_s=240.0).without_drift())
    write_outputs(run, out, ("mudpulse", "cal", "truth"))
    return out


@pytest.fixture
def router() -> Iterator[str]:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.zenoh_router", endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    assert proc.stdout is not None
    assert proc.stdin is not None
    try:
        assert proc.stdout.readline().strip() == "ready"
        yield endpoint
    finally:
        proc.stdin.close()
        proc.wait(timeout=10)
        proc.stdout.close()


def _values(path: Path) -> list[list[str]]:
    with path.open() as f:
        return [[r[c] for c in VALUE_COLUMNS] for r in csv.DictReader(f)]


def _in_memory(folder: Path, stream: str) -> Path:
    data = np.load(folder / "mudpulse.npz")
    frames = decode_pressure(data["pressure_psi"], float(data["rate_hz"]), float(data["t_start_s"]))
    raw = [
        RawFrame(f["time_s"], f"mudpulse/{f['type']}", frame_json(f), stream=stream) for f in frames
    ]
    out = folder / "memory.csv"
    ctx = RunContext(
        calibration=load_calibration(folder / "cal_true.json"),
        reference=_reference(folder),
        source="memory",
    )
    with MemoryTransport(raw) as source:
        Runtime(ctx, sinks=[SurveyCsvSink(out)]).run(source)
    return out


def _reference(folder: Path) -> Reference:
    ref = json.loads((folder / "truth.json").read_text())["reference"]
    return Reference(1.0, ref["field_nt"], ref["dip_deg"], ref["declination_deg"])


def test_decoder_process_to_pipeline_process_through_the_runtime(folder: Path, router: str) -> None:
    live_csv, live_mcap = folder / "live.csv", folder / "live.mcap"
    ref = json.loads((folder / "truth.json").read_text())["reference"]
    explicit = (
        "--ref-field",
        str(ref["field_nt"]),
        "--ref-dip",
        str(ref["dip_deg"]),
        "--declination",
        str(ref["declination_deg"]),
    )
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pipeline",
            "record",
            f"zenoh:{router}",
            "-o",
            str(live_mcap),
            "--cal",
            str(folder / "cal_true.json"),
            "--surveys",
            str(live_csv),
            "--idle-timeout",
            "20",  # counted from the start: the sender's start-up included
            "--quiet",
            *explicit,
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    assert recorder.stderr is not None
    try:
        assert "listening on" in recorder.stderr.readline()
        time.sleep(1.0)  # the subscription reaches the router
        r = run_cli(
            "mudpulse-decode",
            folder / "mudpulse.npz",
            "--connect",
            router,
            "--rig",
            "rig7",
            "--speed",
            "400",
            "--quiet",
            timeout=180,
        )
        assert r.returncode == 0, r.stderr
        recorder.wait(timeout=60)
        err = recorder.stderr.read()
    finally:
        if recorder.poll() is None:
            recorder.kill()
        recorder.stderr.close()
    assert recorder.returncode == 0, err
    live = _values(live_csv)
    streams = {row[VALUE_COLUMNS.index("stream")] for row in live}
    assert len(streams) == 1
    memory = _values(_in_memory(folder, streams.pop()))
    assert len(live) == 4
    assert live == memory
    truth = json.loads((folder / "truth.json").read_text())["stations"]
    for row, st in zip(live, truth, strict=True):
        assert row[VALUE_COLUMNS.index("source")] == "mudpulse"
        # mud-pulse carries the voltages at 0.4 mV a bit: 133 ug, 0.008 deg at most
        assert abs(float(row[VALUE_COLUMNS.index("inc_bench_deg")]) - st["inc_deg"]) < 0.02
    # the recording replays to the same surveys, times included
    replayed = folder / "replayed.csv"
    r = run_cli(
        "replay",
        live_mcap,
        "--cal",
        folder / "cal_true.json",
        *explicit,
        "--surveys",
        replayed,
        "--no-track",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    assert replayed.read_text() == live_csv.read_text()
