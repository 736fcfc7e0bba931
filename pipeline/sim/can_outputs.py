"""The simulated tool on its CAN bus: log files, an MCAP recording, a live sender.

The run's samples become the frames the tool's firmware sends (transports.can.encoder),
stamped from midnight UTC of the scenario's date as a logger at the rig would stamp them.
Writers (``pipeline simulate --outputs``): ``can-log`` (candump ``run.log``), ``can-asc``,
``can-blf``, ``can-trc``, ``can-csv`` (python-can's formats), ``mcap`` (``run.mcap``: the raw
channel as ``pipeline record`` would have recorded it, a message per 2 s of frames, plus the
scenario as metadata). ``send_run`` plays the frames onto a live bus
(``--send can:slcan:/dev/pts/3``).
"""

from __future__ import annotations

import datetime as dt
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

from estimators.core.samples import Samples
from estimators.errors import InputError
from pipeline.files.outputs import replacing_path
from pipeline.sim.outputs import register
from pipeline.sim.run import RunPlan, RunTruth, SimulatedRun
from transports.base import FrameBlock, open_transport
from transports.can.encoder import encode_samples
from transports.can.logs import write_log
from transports.mcap.recorder import McapRecorder

STREAM = "can0"
FW_VERSION = 1
PLAY_CHUNK_S = 300.0  # tool time made at once when a run is played: 12,000 frames at 10 Hz


def run_epoch_s(run: RunTruth) -> float:
    """Midnight UTC of the scenario's date, as Unix seconds: the logger's clock at t = 0."""
    day = dt.date.fromisoformat(run.scenario.date)
    return dt.datetime(day.year, day.month, day.day, tzinfo=dt.UTC).timestamp()


def _frames(run: RunTruth, samples: Samples, stream: str, seq0: int = 0) -> FrameBlock:
    return encode_samples(
        samples,
        serial=run.tool.serial,
        fw_version=FW_VERSION,
        t0_s=run_epoch_s(run),
        stream=stream,
        seq0=seq0,
    )


def run_frames(run: SimulatedRun, stream: str = STREAM) -> FrameBlock:
    """Every frame the tool sends during the run, in bus order."""
    return _frames(run, run.samples, stream)


def chunk_frames(
    plan: RunPlan, chunk_s: float = PLAY_CHUNK_S, stream: str = STREAM
) -> Iterator[FrameBlock]:
    """The frames of :func:`run_frames` made ``chunk_s`` of tool time at a time, a whole number
    of seconds (the firmware sends TOOL_ID after the first sample of each second): the same
    frames, byte for byte, with one chunk's samples in memory at a time."""
    if chunk_s != math.floor(chunk_s) or not chunk_s >= 1:
        raise InputError(f"a chunk of {chunk_s} s: must be a whole number of seconds")
    n = 0
    for samples in plan.chunks(chunk_s):
        yield _frames(plan.truth, samples, stream, seq0=n % 16)
        n += len(samples)


def _log_writer(suffix: str) -> None:
    name = f"can-{suffix.lstrip('.')}" if suffix != ".log" else "can-log"

    @register(name)
    def write(run: SimulatedRun, folder: Path) -> list[Path]:
        path = folder / f"run{suffix}"
        with replacing_path(path) as tmp:
            write_log(tmp, run_frames(run))
        return [path]

    write.__doc__ = f"``run{suffix}``: every CAN frame of the run as a {suffix} log."


for _suffix in (".log", ".asc", ".blf", ".trc", ".csv"):
    _log_writer(_suffix)


@register("mcap")
def write_mcap(run: SimulatedRun, folder: Path) -> list[Path]:
    """``run.mcap``: the raw CAN channel of the run, with the scenario as metadata."""
    path = folder / "run.mcap"
    frames = run_frames(run)
    meta = {
        "mwd.run": {"command": "pipeline simulate", "source": "simulated tool"},
        "mwd.scenario": {"json": json.dumps(run.scenario.to_mapping(), sort_keys=True)},
    }
    with (
        replacing_path(path) as tmp,
        McapRecorder(tmp, flush_interval_s=None, metadata=meta) as rec,
    ):
        rec.record([frames])  # a message per 2 s of frames, as a live recording has them
    return [path]


def send_run(run: SimulatedRun, spec: str, speed: float = 0.0) -> int:
    """Send the run's frames on a live transport (``can:slcan:/dev/pts/3``, ``can:virtual:x``).

    ``speed``: 0 as fast as the medium takes them, else that many times real time.
    Returns the number of frames sent.
    """
    frames = run_frames(run, stream="").frames()
    transport = open_transport(spec)
    if speed < 0:
        raise InputError(f"--speed {speed} must be 0 (as fast as possible) or positive")
    with transport:
        start = time.monotonic()
        t_first = frames[0].t_s if frames else 0.0
        for f in frames:
            if speed > 0:
                wait = (f.t_s - t_first) / speed - (time.monotonic() - start)
                if wait > 0:
                    time.sleep(wait)
            transport.send(f)
    return len(frames)
