"""Mud-pulse over Zenoh with real sessions on 127.0.0.1 (issue 4 acceptance, cross-process).

A router process stands in for zenohd; `pipeline mudpulse-decode` in another process publishes
the decoded frames and the raw pressure; the pipeline's Zenoh source in this process subscribes
and the mud-pulse stage turns the frames into station readings. The surveys equal those of the
in-memory path (the same frames handed over through a MemoryTransport), and the frames damaged
on purpose arrive as invalid and never become stations.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from estimators.core.stations import StationReading
from estimators.core.survey import compute_surveys
from pipeline.cli import main
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.mudpulse import simulate_mudpulse
from pipeline.sim.run import SimulatedRun
from tests.conftest import run_cli
from tests.zenoh_mesh import router as router_process
from transports.base import RawFrame, Transport, open_transport
from transports.decode import decoder_for
from transports.mudpulse import MudpulseStage, decode_pressure
from transports.mudpulse.frames import frame_json
from transports.mudpulse.waveform import synthesize_pressure
from transports.testing.memory import MemoryTransport
from transports.zenoh.transport import ZenohTransport, key_to_channel, open_session

STREAM = "rig7/4242"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def router() -> Iterator[str]:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with router_process(endpoint):
        yield endpoint


def _wait_until_subscribed(
    source: Transport, endpoint: str, key: str = "mwd/probe/probe/frames/probe"
) -> None:
    """Publish probes until the subscription has reached the router, then drop them."""
    probe = ZenohTransport([endpoint], subscribe=False)
    try:
        for _ in range(100):
            probe.publish(key, b"{}")
            got = source.receive(timeout_s=0.05)
            if got is not None:
                break
        else:
            pytest.fail("the subscriber never saw a probe through the router")
    finally:
        probe.close()
    time.sleep(0.2)
    while source.receive(timeout_s=0.05) is not None:
        pass


def _drain(source: Transport, idle_s: float = 1.0) -> list[RawFrame]:
    out = []
    while (f := source.receive(timeout_s=idle_s)) is not None:
        out.append(f)
    return out


def _stations(frames: list[RawFrame]) -> tuple[list[StationReading], int]:
    """The stations of the frames and their problems (the run starting at the first frame)."""
    stage = decoder_for("mudpulse/survey", STREAM, t0_s=frames[0].t_s)
    assert isinstance(stage, MudpulseStage)
    out = stage.decode([f for f in frames if f.channel.startswith("mudpulse/")])
    return out.stations, len(out.problems)


def test_keys_map_to_channels_and_streams() -> None:
    assert key_to_channel("mwd/rig1/t7/frames/survey") == ("mudpulse/survey", "rig1/t7")
    assert key_to_channel("mwd/rig1/t7/pressure") == ("mudpulse/pressure", "rig1/t7")
    assert key_to_channel("mwd/rig1/other") == ("zenoh/mwd/rig1/other", "")


def test_zenoh_source_through_a_router_session(router: str) -> None:
    with open_transport(f"zenoh:{router}@mwd/rig1/**") as source:
        _wait_until_subscribed(source, router, "mwd/rig1/probe/frames/probe")
        pub = ZenohTransport([router], subscribe=False)
        try:
            pub.send(RawFrame(0.0, "mudpulse/toolface", b'{"a":1}', stream="rig1/t7"))
            pub.send(RawFrame(0.0, "mudpulse/survey", b'{"a":2}', stream="rig2/t7"))  # filtered
            pub.send(RawFrame(0.0, "mudpulse/pressure", b'{"a":3}', stream="rig1/t7"))
        finally:
            pub.close()
        got = _drain(source, 0.5)
    assert source.at_end  # closed: a live source ends, iteration stops
    assert list(source) == []
    assert [(f.channel, f.stream, f.data) for f in got] == [
        ("mudpulse/toolface", "rig1/t7", b'{"a":1}'),
        ("mudpulse/pressure", "rig1/t7", b'{"a":3}'),
    ]


def test_a_quiet_moment_hands_over_nothing_at_once_unless_something_waits(router: str) -> None:
    """``quiet_s``: when due and nothing has come, ``receive_batch`` returns nothing at once
    (the runtime's quiet moment); what has come is never held back for one."""
    with open_transport(f"zenoh:{router}@mwd/rig1/**") as source:
        assert isinstance(source, ZenohTransport)
        _wait_until_subscribed(source, router, "mwd/rig1/probe/frames/probe")
        source.quiet_s = 0.2
        time.sleep(0.25)
        t0 = time.monotonic()
        assert source.receive_batch(timeout_s=5.0) == []
        quiet_s = time.monotonic() - t0
        pub = ZenohTransport([router], subscribe=False)
        try:
            pub.send(RawFrame(0.0, "mudpulse/toolface", b'{"a":1}', stream="rig1/t7"))
        finally:
            pub.close()
        time.sleep(0.3)  # due again, and the frame has come
        got = source.receive_batch(timeout_s=1.0)
    assert quiet_s < 0.05
    assert [(f.channel, f.data) for f in got if isinstance(f, RawFrame)] == [
        ("mudpulse/toolface", b'{"a":1}')
    ]


def test_a_router_session_routes_between_two_clients(router: str) -> None:
    # the stand-in for zenohd really is a router: two clients meet only through it
    session = open_session([router])
    try:
        assert len(session.info.routers_zid()) == 1
    finally:
        session.close()  # type: ignore[no-untyped-call]


def _damaged_pressure(folder: Path) -> tuple[Path, SimulatedRun, list[int]]:
    """A 4-station run; one SURVEY and one TOOLFACE frame lose or shift a pulse."""
    run = simulate_run(Scenario(seed=5, n_stations=4))
    mp = simulate_mudpulse(run)
    edges = mp.edges_s.copy()
    surveys = [f for f in mp.frames if f.type == "survey"]
    tfs = [f for f in mp.frames if f.type == "toolface"]
    i_drop = int(np.searchsorted(edges, surveys[1].t_first_s)) + 10  # inside the 2nd survey
    i_shift = int(np.searchsorted(edges, tfs[2].t_first_s)) + 3
    edges[i_shift] += 0.125
    edges = np.delete(edges, i_drop)
    rng = np.random.default_rng([5, 0x4D50])
    _, p = synthesize_pressure(edges, mp.pumping, mp.pressure_psi.size / mp.rate_hz, mp.spec, rng)
    path = folder / "mudpulse.npz"
    np.savez_compressed(path, pressure_psi=p, rate_hz=mp.rate_hz, t_start_s=0.0, tool="4242")
    return path, run, [s.seq for s in surveys if s is not surveys[1]]


def test_decoder_process_to_pipeline_process_same_surveys_as_in_memory(
    router: str, tmp_path: Path
) -> None:
    path, run, intact_seqs = _damaged_pressure(tmp_path)
    with open_transport(f"zenoh:{router}") as source:
        _wait_until_subscribed(source, router)
        r = run_cli(
            "mudpulse-decode",
            path,
            "--connect",
            router,
            "--rig",
            "rig7",
            "--tool",
            "4242",
            "--frames",
            tmp_path / "frames.jsonl",
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        got = _drain(source)
    assert "invalid: " in r.stderr
    assert "valid" in r.stderr

    # raw pressure arrived in full, in order, before anything could reject it
    blocks = [json.loads(f.data) for f in got if f.channel == "mudpulse/pressure"]
    p = np.load(path)["pressure_psi"]
    np.testing.assert_allclose(np.concatenate([b["pressure_psi"] for b in blocks]), p, atol=5e-4)
    assert all(f.stream == STREAM for f in got)

    # the same frames, byte for byte, as the decoder computes in memory
    frames = decode_pressure(p, 20.0)
    zenoh_frames = [f for f in got if f.channel != "mudpulse/pressure"]
    assert [f.data for f in zenoh_frames] == [frame_json(f) for f in frames]
    invalid = [f for f in frames if not f["valid"]]
    assert invalid
    assert {f["error"] for f in invalid} >= {"timing"}
    assert all(
        f.channel == f"mudpulse/{d['type']}" for f, d in zip(zenoh_frames, frames, strict=True)
    )

    memory = MemoryTransport(
        RawFrame(f["time_s"], f"mudpulse/{f['type']}", frame_json(f), stream=STREAM) for f in frames
    )
    mem_stations, mem_problems = _stations(list(memory))
    zen_stations, zen_problems = _stations(got)
    # stamped by the publisher on the wall clock, when the decoder ran: nothing of it is in
    # the stations' times
    assert abs(got[0].t_s - time.time()) < 600
    assert [s.seq for s in zen_stations] == intact_seqs  # the damaged survey never arrives
    assert zen_problems == mem_problems == len(invalid)

    cal = run.tool.calibration()

    def surveys(stations: list[StationReading]) -> np.ndarray:
        v = np.array([s.v for s in stations])
        temp = np.array([s.temp_c for s in stations])
        sv = compute_surveys(cal.gravity(v[:, :3], temp), cal.field(v[:, 3:], temp))
        return np.column_stack([sv.inc_deg, sv.azi_deg, sv.gtf_deg, sv.gl_g, sv.hl_nt])

    assert np.array_equal(surveys(zen_stations), surveys(mem_stations))
    assert [(s.status, s.shock_max_g) for s in zen_stations] == [
        (s.status, s.shock_max_g) for s in mem_stations
    ]
    # the same times, exactly: the decoder's, from the stream's first frame
    assert [(z.t_start_s, z.t_end_s) for z in zen_stations] == [
        (m.t_start_s, m.t_end_s) for m in mem_stations
    ]
    assert mem_stations[0].t_start_s == 0.0  # the record's start: the first station's window
    lines = (tmp_path / "frames.jsonl").read_text().splitlines()
    assert [ln.encode() for ln in lines] == [frame_json(f) for f in frames]


def test_bad_inputs_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    r = run_cli("mudpulse-decode", tmp_path / "nosuch.npz")  # as a user's script sees it
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert "nosuch.npz" in r.stderr
    assert "Traceback" not in r.stderr

    def fails(*args: object) -> str:
        assert main(["mudpulse-decode", *map(str, args)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1
        assert err.startswith("pipeline mudpulse-decode: error: ")
        return err

    bad = tmp_path / "pulses.txt"
    bad.write_text("1.0\n7.0\nseven\n")
    assert f"{bad}:3:" in fails(bad, "--pulses")
    csv = tmp_path / "p.csv"
    csv.write_text("time_s,pressure_psi\n0,1\n0.5,1\n")
    assert "needs at least 8 Hz" in fails(csv)
    csv.write_text("time_s,pressure_psi\n0,1\n0.05,x\n")
    assert f"{csv}:3:" in fails(csv)
    npz = tmp_path / "junk.npz"
    npz.write_bytes(b"not a zip")
    assert "not a readable .npz" in fails(npz)
    good = tmp_path / "ok.txt"
    good.write_text("0\n6\n")
    err = fails(good, "--pulses", "--connect", f"tcp/127.0.0.1:{_free_port()}")
    assert "cannot open a Zenoh client session" in err
