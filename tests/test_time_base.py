"""One time base per type: raw frames on the source's clock, everything decoded in seconds since
the run's first message from the moment a decoder makes it (transports.decode)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from pipeline.runtime import (
    CollectSink,
    RunContext,
    Runtime,
    Stage,
    StreamBatch,
    insert_after,
    tracking_stages,
)
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.run import SimulatedRun
from transports.base import RawFrame
from transports.decode import decoder_for
from transports.mudpulse.frames import encode_frame, frame_json
from transports.mudpulse.timing import decode_pulse_times, pulse_train
from transports.testing.memory import MemoryTransport
from transports.unparsed import problem_frame

# a source clock at a Unix time holds 2.4e-7 s steps (the spacing of doubles near 1.7e9): the
# run's times from it are that close to a clock starting at 0, not closer
SOURCE_CLOCK_RESOLUTION_S = 1e-6
UNIX_2023_S = 1.7e9


@functools.cache
def _run() -> SimulatedRun:
    return simulate_run(Scenario(seed=3, n_stations=4, station_s=30.0, drill_s=30.0))


def _mudpulse_frames(t_s: float) -> list[RawFrame]:
    """A mud-pulse tool's SHOCK, TOOLFACE and SURVEY frames, published from ``t_s`` on."""
    nib = [
        encode_frame("shock", 0, {"peak_g": 640.0, "count": 2}),
        encode_frame("toolface", 0, {"tf_deg": 45.0, "tf_kind": "gravity"}),
        encode_frame("survey", 9, {"v_a": 0.12, "v_b": -0.3, "v_c": -2.9, "v_x": 1.2,
                                   "v_y": -0.4, "v_z": 3.1, "temp_c": 71.35, "status": 0}),
    ]  # fmt: skip
    times, _ = pulse_train(nib, 500.0)
    return [
        RawFrame(t_s + f["time_s"], f"mudpulse/{f['type']}", frame_json(f), stream="rig1/77")
        for f in decode_pulse_times(times)
    ]


def _source(t0_s: float) -> list[RawFrame]:
    """A CAN tool, a mud-pulse tool, a garbage line and an unknown CAN id, the first message at
    ``t0_s`` on the source's clock."""
    frames = run_frames(_run(), "can0").frames()
    first = frames[0].t_s
    can = [dataclasses.replace(f, t_s=f.t_s - first + t0_s) for f in frames]
    bad = [
        problem_frame(t0_s + 5.0, "run.log", "garbage", "run.log:12: not a frame", line=12),
        RawFrame(t0_s + 7.0, "can", b"\x00" * 8, 0x7AB, "can0"),
    ]
    return sorted([*can, *bad, *_mudpulse_frames(t0_s + 20.0)], key=lambda f: f.t_s)


def _probe(seen: dict[str, list[float]]) -> type[Stage]:
    class TimeProbe(Stage):
        """Every decoded time a stage sees, by kind."""

        name = "probe"

        def process(self, batch: StreamBatch) -> None:
            seen.setdefault("samples", []).extend(batch.samples.t_s.tolist())
            seen.setdefault("stations", []).extend(
                t for s in batch.stations for t in (s.t_start_s, s.t_end_s)
            )
            seen.setdefault("events", []).extend(e.t_s for e in batch.events)
            seen.setdefault("problems", []).extend(p.t_s for p in batch.problems)

    return TimeProbe


def _replay(t0_s: float) -> tuple[CollectSink, dict[str, list[float]]]:
    run = _run()
    seen: dict[str, list[float]] = {}
    stages = insert_after(tracking_stages(True), "stations", _probe(seen))
    sink = CollectSink()
    ctx = RunContext(calibration=run.tool.calibration(), reference=run.reference)
    Runtime(ctx, stages=stages, sinks=[sink]).run(MemoryTransport(_source(t0_s)))
    assert ctx.t0_s == t0_s
    return sink, seen


def test_every_decoded_time_a_stage_sees_is_on_the_run_time_base() -> None:
    sink, seen = _replay(UNIX_2023_S)
    last_message_s = max(f.t_s for f in _source(UNIX_2023_S)) - UNIX_2023_S
    assert set(seen) == {"samples", "stations", "events", "problems"}
    for kind, times in seen.items():
        assert times, kind
        assert min(times) >= 0.0, kind
        assert max(times) <= last_message_s + 1.0, kind  # nothing after the last message
    assert min(seen["samples"]) < 1.0  # the CAN tool starts with the run
    assert {s.stream for s in sink.survey_list()} == {"can0", "rig1/77"}


def test_a_source_clock_at_a_unix_time_gives_the_surveys_and_times_of_one_at_zero() -> None:
    at_zero, seen_zero = _replay(0.0)
    at_unix, seen_unix = _replay(UNIX_2023_S)
    a, b = at_zero.survey_list(), at_unix.survey_list()
    assert len(a) == len(b) == 5  # four CAN stations and a mud-pulse one
    for s, t in zip(a, b, strict=True):
        # the same samples in every station: the same surveys, bit for bit
        assert (s.stream, s.station, s.reading.n_samples) == (
            t.stream,
            t.station,
            t.reading.n_samples,
        )
        np.testing.assert_array_equal(s.reading.v, t.reading.v)
        assert (s.inc_bench_deg, s.azi_bench_deg) == (t.inc_bench_deg, t.azi_bench_deg)
        assert s.qc == t.qc
        assert s.time_s == pytest.approx(t.time_s, abs=SOURCE_CLOCK_RESOLUTION_S)
        assert f"{s.time_s:.3f}" == f"{t.time_s:.3f}"  # the survey CSV's time_s
    for kind, times in seen_zero.items():
        np.testing.assert_allclose(seen_unix[kind], times, rtol=0, atol=SOURCE_CLOCK_RESOLUTION_S)


@pytest.mark.parametrize("channel", ["can", "mudpulse/", "unparsed"])
def test_each_decoder_makes_run_times_from_the_moment_it_decodes(channel: str) -> None:
    """Not shifted afterwards by the runtime: what comes out of a decoder is already seconds
    since the run's first message, whatever the source's clock."""
    items = [
        f for f in _source(UNIX_2023_S) if isinstance(f, RawFrame) and f.channel.startswith(channel)
    ]
    dec = decoder_for(items[0].channel, items[0].stream, t0_s=UNIX_2023_S)
    assert dec is not None
    out = [dec.decode(items), dec.flush()]
    times = [t for d in out for t in d.samples.t_s.tolist()]
    times += [t for d in out for s in d.stations for t in (s.t_start_s, s.t_end_s)]
    times += [e.t_s for d in out for e in d.events] + [p.t_s for d in out for p in d.problems]
    assert times
    on_source = [f.t_s - UNIX_2023_S for f in items]
    assert min(times) >= 0.0
    assert max(times) <= max(on_source) + SOURCE_CLOCK_RESOLUTION_S
