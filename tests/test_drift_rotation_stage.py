"""The drift stage fits a drilling stretch's circle when the drilling ends (the pumps go off),
not on the frame that completes the next station (issue 15): fed a sample at a time, as a live
bus gives them, the tracked surveys are the same as fed in one piece, and no frame that
completes a station fits a circle."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import pipeline.runtime.stages.drift as drift_stage
from estimators.core.samples import Samples
from estimators.drift.rotation_circle import RotationReading
from pipeline.runtime import RunContext, StreamBatch
from pipeline.runtime.records import StreamState, Survey
from pipeline.runtime.stages.chains import tracking_stages
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from pipeline.sim.run import SimulatedRun, scenario_reference

# a jar impact while drilling: the circle's shock freezes the tracker, as the station's does
SC = Scenario(
    n_stations=5, station_s=30.0, drill_s=60.0, rate_hz=20.0, impacts=(ImpactSpec(2, 800.0),)
)


@functools.cache
def run() -> SimulatedRun:
    return simulate_run(SC)


def _surveys(sizes: list[int], calls: list[bool]) -> list[Survey]:
    """The run through the tracking chain in blocks of ``sizes`` samples (cycled); ``calls``
    gets, per circle fitted, whether the batch completed a station."""
    r = run()
    ctx = RunContext(calibration=r.tool.calibration(), reference=scenario_reference(SC))
    state = StreamState("")
    chain = [f(ctx, state) for f in tracking_stages(True)]
    out: list[Survey] = []
    s, i, k = r.samples, 0, 0
    while i < len(s):
        n = sizes[k % len(sizes)]
        batch = StreamBatch("", s.select(slice(i, i + n)))
        for stage in chain:
            if isinstance(stage, drift_stage.DriftTracking):
                calls_before = len(calls)
                stage.process(batch)
                if batch.surveys:  # the fits this batch made, marked as a station's
                    calls[calls_before:] = [True] * (len(calls) - calls_before)
            else:
                stage.process(batch)
        out += batch.surveys
        i, k = i + n, k + 1
    batch = StreamBatch("", Samples.empty(), final=True)
    for stage in chain:
        stage.finish(batch)
    return out + batch.surveys


@pytest.fixture
def fits(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    calls: list[bool] = []
    real = drift_stage.rotation_reading  # type: ignore[attr-defined]

    def counted(*args: object, **kwargs: object) -> RotationReading | None:
        calls.append(False)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(drift_stage, "rotation_reading", counted)
    return calls


def _same(a: list[Survey], b: list[Survey]) -> None:
    assert len(a) == len(b) == SC.n_stations
    for x, y in zip(a, b, strict=True):
        assert x.drift is not None
        assert y.drift is not None
        assert (x.station, x.drift.status, x.drift.reason) == (
            y.station,
            y.drift.status,
            y.drift.reason,
        )
        np.testing.assert_array_equal(x.drift.x, y.drift.x)
        np.testing.assert_array_equal(x.drift.P, y.drift.P)


def test_a_sample_at_a_time_tracks_as_one_piece_and_no_station_frame_fits(
    fits: list[bool],
) -> None:
    live = _surveys([1], fits)
    assert len(fits) == SC.n_stations - 1  # a stretch between each two stations, fitted once
    assert not any(fits)
    _same(live, _surveys([len(run().samples)], []))
    # the jar's stretch froze the tracker through its circle, as in one piece
    assert any(s.drift is not None and s.drift.status == "frozen" for s in live)


@pytest.mark.parametrize("sizes", [[7, 300, 1, 2000], [50], [997, 3]])
def test_any_blocks_track_as_one_piece(sizes: list[int]) -> None:
    _same(_surveys(sizes, []), _surveys([len(run().samples)], []))
