"""The runtime's interfaces: per-stream decoders and stages, ready-made stations, stage
insertion and survey revisions, sinks closed whatever happens."""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from estimators.core.stations import StationReading
from estimators.core.survey import compute_surveys
from pipeline.runtime import (
    CollectSink,
    McapSink,
    RunContext,
    Runtime,
    Stage,
    StreamBatch,
    StreamState,
    Survey,
    SurveyCsvSink,
    coalesce,
    default_stages,
    insert_before,
)
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.run import SimulatedRun
from transports.base import FrameBlock, Item, RawFrame, Transport
from transports.decode import Decoded, ToolIdentity, register_decoder
from transports.errors import TransportError
from transports.mcap.source import McapTransport
from transports.testing.memory import MemoryTransport


@functools.cache
def sim(seed: int = 1) -> SimulatedRun:
    return simulate_run(Scenario(seed=seed, n_stations=3, station_s=30.0, drill_s=30.0))


def ctx_for(run: SimulatedRun) -> RunContext:
    return RunContext(calibration=run.tool.calibration(), reference=run.reference)


class ReadyMadeDecoder:
    """A decoder whose frames are whole stations (as mud-pulse SURVEY frames are)."""

    def __init__(self, stream: str, *, t0_s: float) -> None:
        self.stream = stream
        self.t0_s = t0_s

    def decode(self, frames: Sequence[RawFrame]) -> Decoded:
        out = Decoded()
        for f in frames:
            doc = json.loads(f.data)
            t = f.t_s - self.t0_s
            out.stations.append(
                StationReading(
                    self.stream,
                    t - 10.0,
                    t,
                    np.array(doc["v"]),
                    doc["temp_c"],
                    source="ready",
                    seq=doc["seq"],
                )
            )
        return out

    def flush(self) -> Decoded:
        return Decoded()


register_decoder("test-ready/")(ReadyMadeDecoder)


def test_stations_from_a_decoder_are_surveyed_like_detected_ones() -> None:
    run = sim()
    v, temp = run.station_means()
    t0 = 1000.0
    frames = [
        RawFrame(
            t0 + st.t_end_s,
            "test-ready/survey",
            json.dumps({"v": v[k].tolist(), "temp_c": float(temp[k]), "seq": k}).encode(),
            -1,
            "rig/t1",
        )
        for k, st in enumerate(run.stations)
    ]
    got = CollectSink()
    Runtime(ctx_for(run), sinks=[got]).run(MemoryTransport(frames))
    surveys = got.survey_list("rig/t1")
    assert [s.station for s in surveys] == [0, 1, 2]
    assert [s.reading.source for s in surveys] == ["ready"] * 3
    # on the recording's time base: the first frame is time 0
    assert surveys[0].reading.t_end_s == pytest.approx(0.0)
    cal = run.tool.calibration()
    for k, s in enumerate(surveys):  # each station on its own (see the batching test below)
        one = slice(k, k + 1)
        G, H = cal.gravity(v[one, :3], temp[one]), cal.field(v[one, 3:], temp[one])
        want = compute_surveys(G, H, 0.05)
        assert (s.inc_bench_deg, s.azi_bench_deg) == (want.inc_deg[0], want.azi_deg[0])
    assert [s.qc for s in surveys] == ["pass"] * 3


def _interleave(a: FrameBlock, b: FrameBlock) -> list[Item]:
    step = 700
    out: list[Item] = []
    for i in range(0, max(len(a), len(b)), step):
        out += [x for x in (a.select(slice(i, i + step)), b.select(slice(i, i + step))) if len(x)]
    return out


def test_many_tools_at_once_each_with_its_own_state() -> None:
    one, two = sim(1), sim(2)
    items = _interleave(run_frames(one, "tool-a"), run_frames(two, "tool-b"))
    got = CollectSink()
    ctx = ctx_for(one)
    rt = Runtime(ctx, sinks=[got])
    rt.feed(items)
    summary = rt.finish()
    assert set(summary.streams) == {"tool-a", "tool-b"}
    assert [s.station for s in got.survey_list("tool-a")] == [0, 1, 2]
    assert [s.station for s in got.survey_list("tool-b")] == [0, 1, 2]
    assert summary.streams["tool-a"].tool == ToolIdentity(serial=4242, fw_version=1, rate_hz=10)
    # each stream's samples are its own tool's
    alone = CollectSink()
    Runtime(ctx_for(one), sinks=[alone]).run(MemoryTransport(run_frames(one, "tool-a").frames()))
    np.testing.assert_array_equal(got.all_samples("tool-a").v, alone.all_samples("tool-a").v)


def _nudged(s: Survey, inc_deg: float) -> Survey:
    return dataclasses.replace(
        s, best=dataclasses.replace(s.bench, inc_deg=s.bench.inc_deg + inc_deg)
    )


class Nudge(Stage):
    """Corrects every survey's best estimate, and revises them all at the end."""

    name = "nudge"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        self.seen: list[Survey] = []

    def process(self, batch: StreamBatch) -> None:
        for k, s in enumerate(batch.surveys):
            batch.surveys[k] = _nudged(s, 0.5)
            self.seen.append(batch.surveys[k])

    def finish(self, batch: StreamBatch) -> None:
        self.process(batch)  # the final batch may hold the last station's survey
        batch.surveys += [dataclasses.replace(_nudged(s, 0.25), revision=1) for s in self.seen]


def test_a_stage_inserted_before_qc_and_its_revisions(tmp_path: Path) -> None:
    run = sim()
    stages = insert_before(default_stages(), "qc", Nudge)
    assert [getattr(s, "name", "") for s in stages] == [
        "stations",
        "survey",
        "depth",
        "nudge",
        "qc",
    ]
    out = tmp_path / "s.csv"
    got = CollectSink()
    Runtime(ctx_for(run), stages=stages, sinks=[SurveyCsvSink(out), got]).run(
        MemoryTransport(run_frames(run, "").frames())
    )
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    for r in rows:
        assert float(r["inc_deg"]) == pytest.approx(float(r["inc_bench_deg"]) + 0.25, abs=2e-5)
        assert r["qc"] == "pass"
    assert all(s.revision == 1 for s in got.survey_list())


def test_frames_nothing_decodes_are_counted() -> None:
    run = sim()
    frames: list[Item] = [
        RawFrame(0.0, "nobody/home", b"{}", -1, "x"),
        *run_frames(run).frames()[:300],
    ]
    rt = Runtime(ctx_for(run))
    rt.feed(frames)
    s = rt.finish()
    assert s.streams["x"].counters["no_decoder[nobody/home]"] == 1
    assert s.frames == 301


def test_coalesce_makes_blocks_of_can_frames_per_stream() -> None:
    f = [RawFrame(float(i), "can", b"\x00" * 8, 0x110, "a" if i < 3 else "b") for i in range(5)]
    other = RawFrame(9.0, "mudpulse/survey", b"{}")
    out = coalesce([*f[:2], other, *f[2:]])
    assert [type(i).__name__ for i in out] == ["FrameBlock", "RawFrame", "FrameBlock", "FrameBlock"]
    assert [len(i) for i in out if isinstance(i, FrameBlock)] == [2, 1, 2]


class Breaks(Transport):
    """A bus that delivers some frames and then fails."""

    def __init__(self, frames: list[RawFrame]) -> None:
        self.frames = frames

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        if not self.frames:
            raise TransportError("the cable was pulled")
        return self.frames.pop(0)


def test_a_failing_source_still_leaves_a_readable_recording(tmp_path: Path) -> None:
    run = sim()
    frames = run_frames(run).frames()
    path = tmp_path / "r.mcap"
    sink = McapSink(path)
    with pytest.raises(TransportError, match="cable"):
        Runtime(ctx_for(run), sinks=[sink], taps=[sink]).run(Breaks(list(frames)))
    t = McapTransport(path)
    n = 0
    while not t.at_end:
        n += sum(len(i) for i in t.receive_batch() if isinstance(i, FrameBlock))
    assert t.status.complete
    assert n == len(frames)


def test_a_calibration_for_another_tool_is_a_warning() -> None:
    run = sim()
    cal = dataclasses.replace(run.tool.calibration(), extra={"serial": "1111"})
    rt = Runtime(RunContext(calibration=cal, reference=run.reference))
    rt.feed(run_frames(run).frames()[:100])
    summary = rt.finish()
    warnings = [e.text for e in summary.events if e.kind == "warning"]
    assert warnings == ["the calibration is for serial 1111, but the tool on can0 says serial 4242"]


@pytest.mark.parametrize("seed", [1, 4, 7])
def test_a_survey_does_not_depend_on_how_the_frames_were_batched(seed: int) -> None:
    """A file gives the survey stage several stations at once, a live bus one at a time (the
    flaky live virtual-bus test of test_can_bus): every survey bit for bit the same."""
    run = simulate_run(Scenario(seed=seed, n_stations=6, station_s=30.0, drill_s=30.0))
    frames = run_frames(run, "").frames()

    def surveys(step: int) -> list[tuple[float, ...]]:
        got = CollectSink()
        rt = Runtime(ctx_for(run), sinks=[got])
        for i in range(0, len(frames), step):
            rt.feed(frames[i : i + step])
        rt.finish()
        return [
            (s.inc_deg, s.azi_deg, s.gtf_deg, s.gl_g, s.hl_nt, s.dip_deg) for s in got.survey_list()
        ]

    whole, bits = surveys(len(frames)), surveys(50)
    assert len(whole) == 6
    assert bits == whole
