"""Many tools, one monitor (issue 6 acceptance): ten simulated tools publish mud-pulse telemetry
over one Zenoh router for eleven simulated minutes (plus the last survey's transmission); one
`pipeline monitor` subscribed to ``mwd/**`` follows them all, each with the calibration of its
serial. Every station of every tool arrives, each tool's surveys are exactly those of the same
tool processed alone (no state crosses between tools), a bad stream beside them disturbs none,
and the end-to-end latency (frame published to survey logged) is reported.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from estimators.drift.tracker import TRACKED_COLUMNS
from pipeline.commands.monitor import monitor_stages
from pipeline.files.calibration_file import save_calibration
from pipeline.runtime import RunContext, Runtime, SurveyCsvSink
from pipeline.runtime.tool_chains import CalibrationBook, ToolChains
from pipeline.sim.run import scenario_reference
from tests.conftest import ROOT
from tests.test_zenoh_mudpulse import router  # noqa: F401 - the fixture
from tests.zenoh_fleet import RIG, ToolTelemetry, fleet_scenario, simulate_fleet, write_messages
from transports.base import RawFrame
from transports.testing.memory import MemoryTransport
from transports.zenoh.transport import frames_key, key_to_channel

N_TOOLS = 10
SPEED = 40.0
SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
NUMBERS = ("inc_deg", "azi_deg", "gtf_deg", "gl_g", "hl_nt", "dip_deg", "nis")
STATES = tuple(c for c in TRACKED_COLUMNS if c not in ("drift", "drift_reason", "nis"))


def _alone(tool: ToolTelemetry, csv_path: Path) -> list[dict[str, str]]:
    """The tool's surveys with the monitor's chain, the tool alone, frames from memory: the
    survey CSV rows, written as the monitor writes them."""
    cal = tool.run.tool.calibration()
    ctx = RunContext(
        calibration=cal,
        reference=scenario_reference(tool.run.scenario),
    )
    frames = []
    for t, key, data in tool.messages:
        channel, stream = key_to_channel(key)
        frames.append(RawFrame(t, channel, data, stream=stream))
    book = CalibrationBook([("alone", cal)])
    Runtime(
        ctx, stages=[ToolChains(book, monitor_stages(True))], sinks=[SurveyCsvSink(csv_path)]
    ).run(MemoryTransport(frames))
    with csv_path.open() as f:
        return list(csv.DictReader(f))


def _close(a: str, b: str) -> bool:
    """The same number as the CSV prints it, give or take its last digit or 1e-6 of it: the
    two runs' clocks differ by one offset (the publishers' stamps), which changes the filter's
    time steps by rounding only. Another tool's station in a filter would move it by far more.
    """
    if a == b:
        return True
    decimals = max(len(x.partition(".")[2]) for x in (a, b))
    x, y = float(a), float(b)
    return abs(x - y) <= max(2 * 10.0**-decimals, 1e-6 * abs(y))


def _bad_messages(fleet: list[ToolTelemetry], path: Path) -> None:
    """A tool that sends garbage, a frame that fails its CRC, and a tool nobody calibrated."""
    good = fleet[0]
    survey = next(d for _, k, d in good.messages if k.endswith("/frames/survey"))
    doc = json.loads(survey)
    broken = {**doc, "nibbles": "1" + doc["nibbles"][1:-1] + "0"}
    rows = [
        (40.0, f"{RIG}/bad", frames_key(RIG, "bad", "survey"), "{not json"),
        (80.0, f"{RIG}/bad", frames_key(RIG, "bad", "survey"), json.dumps(broken)),
        (120.0, f"{RIG}/bad", frames_key(RIG, "bad", "toolface"), '{"type": "toolface"}'),
        (160.0, f"{RIG}/9999", frames_key(RIG, "9999", "survey"), survey.decode()),
    ]
    with path.open("a", encoding="utf-8") as f:
        for t, stream, key, data in rows:
            f.write(json.dumps({"t": t, "stream": stream, "key": key, "data": data}) + "\n")
    lines = sorted(path.read_text().splitlines(), key=lambda ln: json.loads(ln)["t"])
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.slow
def test_ten_tools_over_one_router_to_one_monitor(
    router: str,  # noqa: F811
    tmp_path: Path,
    report: Callable[[str], None],
) -> None:
    fleet = simulate_fleet(N_TOOLS)
    cals = tmp_path / "cals"
    cals.mkdir()
    for tool in fleet:
        save_calibration(tool.run.tool.calibration(), cals / f"cal_{tool.run.tool.serial}.json")
    messages = tmp_path / "fleet.jsonl"
    n_messages = write_messages(fleet, messages)
    _bad_messages(fleet, messages)
    simulated_s = fleet[0].messages[-1][0]
    assert fleet_scenario(0).n_stations == 4
    assert all(sum(f["type"] == "survey" for f in t.frames) == 4 for t in fleet)

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "monitor"
    monitor = subprocess.Popen(
        [
            *(sys.executable, "-m", "pipeline", "monitor", "--source", f"zenoh:{router}"),
            *("--cal", str(cals), *SITE, "--out", str(out), "--idle-timeout", "20", "--quiet"),
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    publisher = subprocess.run(
        [sys.executable, "-m", "tests.zenoh_fleet", router, str(messages), str(SPEED)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    _, err = monitor.communicate(timeout=300)
    assert publisher.returncode == 0, publisher.stderr
    assert monitor.returncode == 0, err
    sent = json.loads(publisher.stdout.strip().splitlines()[-1])
    assert sent["published"] == n_messages + 4

    summary = json.loads((out / "summary.json").read_text())
    streams = summary["streams"]
    assert set(streams) == {t.stream for t in fleet} | {f"{RIG}/bad", f"{RIG}/9999"}
    with (out / "surveys.csv").open() as f:
        rows = list(csv.DictReader(f))
    for tool in fleet:
        serial = str(tool.run.tool.serial)
        mine = [r for r in rows if r["stream"] == tool.stream]
        assert len(mine) == 4, f"{tool.stream}: {len(mine)} of 4 stations arrived"
        assert streams[tool.stream]["calibration"] == str(cals / f"cal_{serial}.json")
        alone = _alone(tool, tmp_path / f"alone_{serial}.csv")
        assert [r["station"] for r in mine] == [r["station"] for r in alone]
        assert [r["drift"] for r in mine] == [r["drift"] for r in alone]
        assert [r["qc"] for r in mine] == [r["qc"] for r in alone]
        for key in NUMBERS + STATES:
            for got, want in zip(mine, alone, strict=True):
                assert _close(got[key], want[key]), (tool.stream, key, got[key], want[key])
    # the bad stream and the uncalibrated tool: counted and warned about, nothing surveyed
    assert streams[f"{RIG}/bad"]["surveys"] == 0
    assert streams[f"{RIG}/bad"]["counters"]["mudpulse_problems"] == 3
    assert streams[f"{RIG}/9999"]["surveys"] == 0
    assert "serial 9999: no calibration" in err
    assert len(rows) == 4 * N_TOOLS

    lat = summary["latency_ms"]["survey"]
    assert lat["n"] == 4 * N_TOOLS
    report(
        f"monitor, {N_TOOLS} tools over one Zenoh router, {simulated_s / 60:.1f} simulated min "
        f"at {SPEED:g}x: {len(rows)} of {4 * N_TOOLS} surveys, latency frame published to "
        f"survey logged p50 {lat['p50_ms']:.1f} ms, p99 {lat['p99_ms']:.1f} ms, "
        f"max {lat['max_ms']:.1f} ms"
    )
