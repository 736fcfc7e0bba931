"""A live station frame's survey goes out before the live view's rows (issue 15): the
intervals the frame completes come with the next batch, the same rows as a replay's."""

from __future__ import annotations

import itertools

import numpy as np

from pipeline.commands.monitor import monitor_stages
from pipeline.runtime import RunContext, Runtime, StreamBatch
from pipeline.runtime.records import LiveRows
from pipeline.runtime.sinks.base import Sink
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.run import scenario_reference
from transports.base import FrameBlock

SCENARIO = Scenario(n_stations=3, station_s=20.0, drill_s=10.0, rate_hz=100.0)
FIELDS = ("inc_deg", "azi_deg", "gtf_deg", "mtf_deg", "gl_g", "hl_nt", "dip_deg")


class _Batches(Sink):
    """Per batch written: whether it had a new survey, and its live rows."""

    def __init__(self) -> None:
        self.seen: list[tuple[bool, LiveRows | None]] = []

    def write(self, batch: StreamBatch) -> None:
        station = any(not s.revision for s in batch.surveys)
        rows = batch.live if batch.live is not None and len(batch.live) else None
        self.seen.append((station, rows))


def _run(live: bool) -> list[tuple[bool, LiveRows | None]]:
    """The monitor's chain fed one sample a time; what each batch carried."""
    sim = simulate_run(SCENARIO)
    ctx = RunContext(
        calibration=sim.tool.calibration(), reference=scenario_reference(sim.scenario), live=live
    )
    sink = _Batches()
    runtime = Runtime(ctx, stages=monitor_stages(True), sinks=[sink])
    frames = run_frames(sim, "")
    starts = [*np.flatnonzero(frames.can_id == frames.can_id[0]).tolist(), len(frames)]
    blocks: list[FrameBlock] = [frames.select(slice(a, b)) for a, b in itertools.pairwise(starts)]
    for block in blocks:
        runtime.feed([block])
    runtime.finish()
    return sink.seen


def _rows(seen: list[tuple[bool, LiveRows | None]]) -> dict[str, np.ndarray]:
    rows = [r for _, r in seen if r is not None]
    out = {"t_s": np.concatenate([r.t_s for r in rows])}
    for name in FIELDS:
        out[name] = np.concatenate([getattr(r.attitude, name) for r in rows])
    return out


def test_live_station_frames_carry_their_survey_before_the_view() -> None:
    live, replay = _run(True), _run(False)
    station_frames = [k for k, (station, _) in enumerate(live) if station]
    assert len(station_frames) >= 2
    # replayed, a station frame carries the intervals it completes; live, the next batch does
    assert any(replay[k][1] is not None for k, (st, _) in enumerate(replay) if st)
    for k in station_frames:
        assert live[k][1] is None, k
    # and the rows are the same rows, in the same order, none lost or added
    a, b = _rows(live), _rows(replay)
    np.testing.assert_array_equal(a["t_s"], b["t_s"])
    for name in FIELDS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
