"""A fleet across processes on a Zenoh mesh (issue 15), for the test and the benchmark.

Two routers linked to each other (``tests/zenoh_router.py``), the tools' publishers on the
first (``tests/zenoh_fleet.py``, several processes, one Zenoh session per tool), ``pipeline
monitor`` processes on the second, each with ``--key`` for a quarter of the key space: tool k is
on rig ``rig-<k mod 4><k>``, monitor m follows ``mwd/rig-<m>*/**``. A few tools are simulated
and their telemetry given to many (each under its own serial and with its own calibration file):
the work per tool is a real tool's, the set-up stays cheap.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from pipeline.commands.monitor import monitor_stages
from pipeline.files.calibration_file import save_calibration
from pipeline.runtime import RunContext, Runtime, SurveyCsvSink
from pipeline.runtime.tool_chains import CalibrationBook, ToolChains
from pipeline.sim.run import scenario_reference
from tests.conftest import ROOT
from tests.zenoh_fleet import ToolTelemetry, simulate_fleet, write_messages
from transports.base import RawFrame
from transports.testing.memory import MemoryTransport
from transports.zenoh.transport import key_to_channel

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
QUARTERS = 4
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def rig_of(k: int) -> str:
    return f"rig-{k % QUARTERS}{k:02d}"


def quarter_key(m: int) -> str:
    return f"mwd/rig-{m}*/**"


@dataclass(frozen=True)
class MeshTool:
    """One tool of the fleet: its stream, serial, calibration and what it publishes."""

    stream: str
    serial: str
    calibration: Calibration
    reference: Reference
    messages: list[tuple[float, str, bytes]]  # (tool time, key, payload)


def _rekeyed(base: ToolTelemetry, rig: str, serial: str) -> list[tuple[float, str, bytes]]:
    old = base.stream.split("/")
    out = []
    for t, key, data in base.messages:
        parts = key.split("/")
        assert parts[1:3] == old
        out.append((t, "/".join(["mwd", rig, serial, *parts[3:]]), data))
    return out


def mesh_fleet(n_tools: int, n_simulated: int) -> list[MeshTool]:
    """``n_tools`` tools, the telemetry of ``n_simulated`` simulated ones in turn."""
    base = simulate_fleet(n_simulated)
    tools = []
    for k in range(n_tools):
        b = base[k % n_simulated]
        serial = str(7000 + k)
        cal = b.run.tool.calibration()
        cal = dataclasses.replace(cal, extra={**cal.extra, "serial": serial})
        rig = rig_of(k)
        tools.append(
            MeshTool(
                f"{rig}/{serial}",
                serial,
                cal,
                scenario_reference(b.run.scenario),
                _rekeyed(b, rig, serial),
            )
        )
    return tools


def write_calibrations(tools: list[MeshTool], folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for tool in tools:
        save_calibration(tool.calibration, folder / f"cal_{tool.serial}.json")
    return folder


def alone_rows(tool: MeshTool, csv_path: Path) -> list[dict[str, str]]:
    """The tool's survey CSV rows with the monitor's chain, the tool alone, from memory."""
    ctx = RunContext(calibration=tool.calibration, reference=tool.reference)
    frames = []
    for t, key, data in tool.messages:
        channel, stream = key_to_channel(key)
        frames.append(RawFrame(t, channel, data, stream=stream))
    book = CalibrationBook([("alone", tool.calibration)])
    Runtime(
        ctx, stages=[ToolChains(book, monitor_stages(True))], sinks=[SurveyCsvSink(csv_path)]
    ).run(MemoryTransport(frames))
    return read_rows(csv_path)


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def write_publisher_files(tools: list[MeshTool], folder: Path, n_processes: int) -> list[Path]:
    """One messages file per publisher process, the tools dealt out in turn."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for p in range(n_processes):
        mine = tools[p::n_processes]
        path = folder / f"publisher{p}.jsonl"
        write_messages(mine, path)
        paths.append(path)
    return paths


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@contextmanager
def router(endpoint: str, *peers: str) -> Iterator[subprocess.Popen[str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.zenoh_router", endpoint, *peers],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        yield proc
    finally:
        assert proc.stdin is not None
        assert proc.stdout is not None
        proc.stdin.close()
        proc.wait(timeout=20)
        proc.stdout.close()


@dataclass(frozen=True)
class Routers:
    """The publishers' router and the monitors' router, linked to each other."""

    publishers: str  # endpoints
    monitors: str
    processes: tuple[subprocess.Popen[str], ...]

    def cpu_s(self) -> float:
        """The routers' user + system CPU so far (``/proc``)."""
        tick = os.sysconf("SC_CLK_TCK")
        total = 0.0
        for p in self.processes:
            fields = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
        return total


@contextmanager
def two_routers() -> Iterator[Routers]:
    a, b = free_endpoint(), free_endpoint()
    with router(a) as pa, router(b, a) as pb:
        yield Routers(a, b, (pa, pb))


def start_monitor(
    endpoint: str, key: str, cals: Path, out: Path, idle_timeout_s: float
) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            *(sys.executable, "-m", "pipeline", "monitor", "--source", f"zenoh:{endpoint}"),
            *("--key", key, "--cal", str(cals), *SITE, "--out", str(out)),
            *("--idle-timeout", f"{idle_timeout_s:g}", "--quiet"),
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )


def start_publisher(
    endpoint: str, path: Path, speed: float, *, linger: bool = False
) -> subprocess.Popen[str]:
    """A publisher process; ``linger``: it serves its history after the run until
    :func:`publisher_result` closes its stdin."""
    return subprocess.Popen(
        [
            *(sys.executable, "-m", "tests.zenoh_fleet", endpoint, str(path), f"{speed:g}"),
            *(["--linger"] if linger else []),
        ],
        stdin=subprocess.PIPE if linger else subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )


@contextmanager
def reaped(procs: list[subprocess.Popen[str]]) -> Iterator[list[subprocess.Popen[str]]]:
    """The processes started into ``procs``, killed if still running when the block ends."""
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()


def publisher_result(proc: subprocess.Popen[str], timeout_s: float) -> dict[str, object]:
    out, err = proc.communicate(timeout=timeout_s)
    assert proc.returncode == 0, err
    result: dict[str, object] = json.loads(out.strip().splitlines()[-1])
    return result
