"""Simulated tools publishing mud-pulse telemetry on one Zenoh router (the many-tools test).

``simulate_fleet(n)`` gives every tool's telemetry: a seeded simulated run each (its own serial,
calibration and drift), its standpipe pressure, and what the surface decoder makes of it
(``decode_pressure``: byte for byte what ``pipeline mudpulse-decode --connect`` publishes), as
messages at the keys of mudpulse.md with the tool time they leave the rig: raw pressure in 1 s
blocks, each decoded frame once the block holding its last pulse is in.

``python -m tests.zenoh_fleet ENDPOINT MESSAGES.jsonl SPEED`` publishes them, one Zenoh client
session per tool (as one decoder per rig would), at SPEED times real time, once every tool's
publisher sees a subscriber; it prints ``ready`` when all sessions are open and, at the end, one
JSON line: ``{"published": N, "surveys": [[stream, wall_time_s], ...]}`` (the survey frames).
With ``--linger`` last, the sessions stay open after the run, serving their history, until
stdin closes (a surface decoder stays up after its tool's run).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from pipeline.sim import Scenario, SimulatedRun, simulate_run
from pipeline.sim.mudpulse import simulate_mudpulse
from transports.mudpulse import decode_pressure
from transports.mudpulse.frames import frame_json
from transports.zenoh.transport import ZenohTransport, frames_key, pressure_block, pressure_key

RIG = "rig1"
BLOCK_S = 1.0


@dataclass
class ToolTelemetry:
    stream: str
    run: SimulatedRun
    frames: list[dict[str, object]]  # decoded, in order
    messages: list[tuple[float, str, bytes]]  # (tool time it is published, key, payload)


def fleet_scenario(k: int) -> Scenario:
    """Tool k: four stations 3.5 min apart (eleven minutes of drilling and surveying), its own
    seed and serial."""
    return Scenario(seed=100 + k, serial=5100 + k, n_stations=4, station_s=30.0, drill_s=180.0)


def simulate_fleet(n_tools: int) -> list[ToolTelemetry]:
    out = []
    for k in range(n_tools):
        run = simulate_run(fleet_scenario(k))
        mp = simulate_mudpulse(run)
        tool = str(run.tool.serial)
        stream = f"{RIG}/{tool}"
        frames = decode_pressure(mp.pressure_psi, mp.rate_hz, mp.t_start_s)
        n = max(1, round(BLOCK_S * mp.rate_hz))
        msgs: list[tuple[float, str, bytes]] = []
        p = mp.pressure_psi
        for i0 in range(0, p.size, n):
            t0 = mp.t_start_s + i0 / mp.rate_hz
            block = pressure_block(t0, mp.rate_hz, np.asarray(p[i0 : i0 + n]))
            msgs.append((t0 + BLOCK_S, pressure_key(RIG, tool), block))
        for f in frames:
            t_pub = math.ceil((float(f["time_s"]) + 0.5) / BLOCK_S) * BLOCK_S
            msgs.append((t_pub, frames_key(RIG, tool, str(f["type"])), frame_json(f)))
        msgs.sort(key=lambda m: m[0])
        out.append(ToolTelemetry(stream, run, frames, msgs))
    return out


class Telemetry(Protocol):
    """What a publisher process needs of a tool: its stream and its timed messages."""

    @property
    def stream(self) -> str: ...
    @property
    def messages(self) -> list[tuple[float, str, bytes]]: ...


def write_messages(fleet: Sequence[Telemetry], path: Path, stagger_s: float = 3.7) -> int:
    """All tools' messages in one time order, tool k starting ``k * stagger_s`` later."""
    rows = [
        (t + k * stagger_s, tool.stream, key, payload.decode())
        for k, tool in enumerate(fleet)
        for t, key, payload in tool.messages
    ]
    rows.sort(key=lambda r: r[0])
    with path.open("w", encoding="utf-8") as f:
        for t, stream, key, text in rows:
            f.write(json.dumps({"t": t, "stream": stream, "key": key, "data": text}) + "\n")
    return len(rows)


def main(endpoint: str, path: str, speed: float, linger: bool = False) -> int:
    rows = [json.loads(line) for line in Path(path).read_text().splitlines()]
    streams = sorted({r["stream"] for r in rows})
    sessions = {s: ZenohTransport([endpoint], subscribe=False) for s in streams}
    for t in sessions.values():
        t.open()
    print("ready", flush=True)
    deadline = time.monotonic() + 60
    first_key = {s: next(r["key"] for r in rows if r["stream"] == s) for s in streams}
    while not all(sessions[s].matched(first_key[s]) for s in streams):
        if time.monotonic() > deadline:
            print("no subscriber", file=sys.stderr)
            return 1
        time.sleep(0.05)
    surveys = []
    wall0, t_first = time.monotonic(), rows[0]["t"]
    for r in rows:
        wait = (r["t"] - t_first) / speed - (time.monotonic() - wall0)
        if wait > 0:
            time.sleep(wait)
        sessions[r["stream"]].publish(r["key"], r["data"].encode())
        if r["key"].endswith("/frames/survey"):
            surveys.append([r["stream"], time.time()])
    time.sleep(1.0)  # let the last samples leave before the sessions close
    if linger:
        sys.stdin.read()
    for t in sessions.values():
        t.close()
    print(json.dumps({"published": len(rows), "surveys": surveys}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4:] == ["--linger"]))
