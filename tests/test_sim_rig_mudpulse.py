"""A mud-pulse tool and its rig's WITS depth feed on one clock: every survey's MD from the
station's own time.

The simulated tool's mud-pulse frames, decoded from its standpipe pressure and stamped as a
publisher at the rig stamps them (the rig logger's clock: midnight UTC of the scenario's date at
t = 0, a little after each frame ends), beside the simulated rig's WITS feed (record 01 every
5 s on the same clock), through the pairing the monitor does (the tool's source with the feed
beside it, the depth stage). A mud-pulse station's times count from its stream's first frame;
its depth must still be read where the feed has it on the run's clock.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.runtime import RunContext, WellDepth, open_rig
from pipeline.runtime.replay import replay
from pipeline.sim import Scenario, plan_run, simulate_mudpulse, simulate_run
from pipeline.sim.can_outputs import run_epoch_s
from pipeline.sim.rig import (
    _RECORDS_AT_ONCE,
    WITS_PERIOD_S,
    bit_depth_m,
    iter_depth_records,
    write_wits,
)
from transports.base import RawFrame
from transports.mudpulse import decode_pressure
from transports.mudpulse.frames import frame_json
from transports.mudpulse.surface_decoder import MudpulseDecoder
from transports.testing.memory import MemoryTransport
from transports.wits import depth_record

STREAM = "rig1/5101"
PUBLISH_LAG_S = 0.05  # a frame reaches the source this long after its last pulse
MD_TOL_M = 0.005  # the feed's depths are sent to two decimals


def _published(frames: list[dict[str, object]], epoch_s: float) -> list[RawFrame]:
    return [
        RawFrame(
            epoch_s + float(str(f["time_s"])) + PUBLISH_LAG_S,
            f"mudpulse/{f['type']}",
            frame_json(f),
            stream=STREAM,
        )
        for f in frames
    ]


def _pressure_block(epoch_s: float, rate_hz: float, n: int) -> RawFrame:
    """The decoder's first pressure block (1 s), published once complete."""
    doc = {"t_start_s": 0.0, "rate_hz": rate_hz, "pressure_psi": [2000.0] * n}
    return RawFrame(
        epoch_s + n / rate_hz, "mudpulse/pressure", json.dumps(doc).encode(), stream=STREAM
    )


@pytest.mark.parametrize("pressure_first", [False, True], ids=["frames only", "pressure first"])
def test_a_mud_pulse_survey_takes_its_md_from_its_own_time(
    tmp_path: Path, pressure_first: bool
) -> None:
    """Before the fix, without pressure blocks (``mudpulse-decode --no-pressure``) the run's
    clock began at the first SURVEY frame, 174 s after the first station began, and every
    survey took the bit depth of that much later: station 0 at 514.43 m, drilled 14.4 m past
    the station's 500 m (with the pressure first, 1 s late: within the still station)."""
    sc = Scenario(n_stations=4, seed=3)
    run = simulate_run(sc)
    mp = simulate_mudpulse(run)
    frames = decode_pressure(mp.pressure_psi, mp.rate_hz, mp.t_start_s)
    epoch = run_epoch_s(run)
    raw = _published(frames, epoch)
    if pressure_first:
        raw.insert(0, _pressure_block(epoch, mp.rate_hz, round(mp.rate_hz)))
    (wits,) = write_wits(run, tmp_path)
    depth = WellDepth(feed=str(wits), sensor_offset_m=sc.sensor_offset_m)
    source, _ = open_rig(MemoryTransport(raw), depth, None, "monitor")
    ctx = RunContext(calibration=run.tool.calibration(), reference=run.reference, depth=depth)
    summary = replay(source, ctx)
    surveys = [summary.surveys[k] for k in sorted(summary.surveys)]
    assert [s.station for s in surveys] == list(range(sc.n_stations))
    truth = run.truth_mapping()["stations"]
    for s, t in zip(surveys, truth, strict=True):
        assert s.md_source == "wits"
        assert abs(s.md_m - t["sensor_md_m"]) < MD_TOL_M, (s.station, s.md_m, t["sensor_md_m"])


def test_the_first_survey_frame_comes_long_after_its_station_began() -> None:
    """What the test above stands on: a stream's first SURVEY frame ends well into the
    drilling after its station (the pumps on, flow detected, the frame sent), so a clock that
    starts there is that far from the station's."""
    run = simulate_run(Scenario(n_stations=2, seed=3))
    mp = simulate_mudpulse(run)
    dec = MudpulseDecoder(mp.rate_hz, mp.t_start_s)
    first = next(f for f in dec.push(mp.pressure_psi) + dec.flush() if f["type"] == "survey")
    assert float(first["time_s"]) - run.stations[0].t_end_s > 60.0


@pytest.mark.parametrize("n_stations", [3, 230])
def test_the_rig_makes_its_records_in_pieces_as_the_whole_run_would(n_stations: int) -> None:
    """The WITS records, made ``_RECORDS_AT_ONCE`` at a time as the rig sends them (230
    stations: 16,501 records, 17 pieces), are those of the whole run made at once: times
    every ``WITS_PERIOD_S`` from 0, hole depth the deepest the bit has been."""
    run = plan_run(Scenario(n_stations=n_stations)).truth
    t = np.arange(0.0, run.stations[-1].t_end_s + WITS_PERIOD_S / 2, WITS_PERIOD_S)
    bit = bit_depth_m(run, t)
    hole = np.maximum.accumulate(bit)
    epoch = run_epoch_s(run)
    whole = [
        (epoch + float(tk), depth_record(epoch + float(tk), float(b), float(h)))
        for tk, b, h in zip(t, bit, hole, strict=True)
    ]
    assert len(whole) > (10 * _RECORDS_AT_ONCE if n_stations > 3 else 0)
    assert list(iter_depth_records(run)) == whole
