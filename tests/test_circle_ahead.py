"""The drilling stretch's circle is taken by the tracker when the drilling ends, not on the frame
that completes the next station (issue 15), and that changes no number: every survey's tracked
state and every rotation record are those of the tracker taking the circle at the station, also
where the station must go back on it (a shock after the pumps went off, a BHA change)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from estimators.core.samples import FLOW, Samples
from estimators.drift.tracker import DriftTracker
from pipeline.runtime import RunContext
from pipeline.runtime.context import BhaChange, DriftSettings
from pipeline.runtime.records import StreamBatch, StreamState, Survey
from pipeline.runtime.stages.base import through
from pipeline.runtime.stages.chains import tracking_stages
from pipeline.runtime.stages.drift import DriftTracking
from pipeline.sim import Scenario, SimulatedRun, simulate_run
from pipeline.sim.run import scenario_reference

SCENARIO = Scenario(n_stations=5, station_s=20.0, drill_s=10.0, rate_hz=50.0)


@dataclasses.dataclass
class _Seen:
    surveys: list[Survey]
    rotations: list[Any]
    rollbacks: int
    circle_frames: list[int]  # the sample (fed one a time) whose frame took each circle
    station_frames: list[int]


@contextmanager
def _counting(seen: _Seen, frame: list[int]) -> Iterator[None]:
    update, rollback = DriftTracker.update_rotation, DriftTracker.rollback

    def counted_update(self: DriftTracker, reading: Any) -> Any:
        seen.circle_frames.append(frame[0])
        return update(self, reading)

    def counted_rollback(self: DriftTracker, checkpoint: Any) -> None:
        seen.rollbacks += 1
        rollback(self, checkpoint)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DriftTracker, "update_rotation", counted_update)
        mp.setattr(DriftTracker, "rollback", counted_rollback)
        yield


def _run(sim: SimulatedRun, samples: Samples, ahead: bool, bha: tuple[BhaChange, ...]) -> _Seen:
    """The tracking chain fed one sample a time (as a live bus brings them)."""
    ctx = RunContext(
        calibration=sim.tool.calibration(),
        reference=scenario_reference(sim.scenario),
        drift=DriftSettings(bha_changes=bha),
    )
    state = StreamState("")
    chain = [f(ctx, state) for f in tracking_stages(True)]
    seen = _Seen([], [], 0, [], [])
    frame = [0]

    def out(batch: StreamBatch) -> None:
        seen.surveys += [s for s in batch.surveys if not s.revision]
        if any(not s.revision for s in batch.surveys):
            seen.station_frames.append(frame[0])

    with pytest.MonkeyPatch.context() as mp, _counting(seen, frame):
        if not ahead:
            mp.setattr(DriftTracking, "_take_ahead", lambda self, circle: None)
        for k in range(len(samples)):
            frame[0] = k
            through(chain, StreamBatch("", samples.select(slice(k, k + 1))), out)
        through(chain, StreamBatch("", final=True), out)
    assert state.drift is not None
    seen.rotations = state.drift.rotations
    return seen


def _assert_same(a: _Seen, b: _Seen, rotations: int = 3) -> None:
    assert len(a.surveys) == len(b.surveys) >= 4
    for s, t in zip(a.surveys, b.surveys, strict=True):
        assert s.drift is not None
        assert t.drift is not None
        np.testing.assert_array_equal(s.drift.x, t.drift.x)
        np.testing.assert_array_equal(s.drift.P, t.drift.P)
        assert (s.drift.status, s.drift.reason) == (t.drift.status, t.drift.reason)
        np.testing.assert_array_equal(s.best.G, t.best.G)
        np.testing.assert_array_equal(s.best.H, t.best.H)
    assert len(a.rotations) == len(b.rotations) == rotations
    for r, q in zip(a.rotations, b.rotations, strict=True):
        for field in dataclasses.fields(r.reading):
            got, want = getattr(r.reading, field.name), getattr(q.reading, field.name)
            np.testing.assert_array_equal(got, want, err_msg=field.name)
        np.testing.assert_array_equal(r.x, q.x)
        assert (r.status, r.reason) == (q.status, q.reason)


@pytest.fixture(scope="module")
def sim() -> SimulatedRun:
    return simulate_run(SCENARIO)


def test_circles_are_taken_when_the_drilling_ends(sim: SimulatedRun) -> None:
    ahead, at_station = _run(sim, sim.samples, True, ()), _run(sim, sim.samples, False, ())
    _assert_same(ahead, at_station)
    assert ahead.rollbacks == 0
    assert len(ahead.circle_frames) == len(ahead.rotations)  # each taken once
    assert not set(ahead.circle_frames) & set(ahead.station_frames)
    # the peer takes every circle on a station's frame
    assert set(at_station.circle_frames) <= set(at_station.station_frames)


def test_a_shock_after_the_pumps_stop_sends_the_station_back_on_its_circle(
    sim: SimulatedRun,
) -> None:
    s = sim.samples
    flow = (s.status & FLOW) != 0
    stops = np.flatnonzero(flow[:-1] & ~flow[1:]) + 1  # the first sample with the pumps off
    shock = s.shock_g.copy()
    shock[stops[1] + 5] = 60.0  # larger than the stretch's, below the tracker's freeze
    shocked = dataclasses.replace(s, shock_g=shock)
    ahead, at_station = _run(sim, shocked, True, ()), _run(sim, shocked, False, ())
    _assert_same(ahead, at_station)
    assert ahead.rollbacks == 1
    assert any(r.reading.shock_max_g == 60.0 for r in ahead.rotations)


def test_a_bha_change_passes_the_circle_over(sim: SimulatedRun) -> None:
    t_bha = float(sim.samples.t_s[len(sim.samples) // 2])
    bha = (BhaChange(t_bha, "s"),)
    ahead, at_station = _run(sim, sim.samples, True, bha), _run(sim, sim.samples, False, bha)
    _assert_same(ahead, at_station, rotations=2)  # the trip's stretch is not taken
    assert ahead.rollbacks == 1
