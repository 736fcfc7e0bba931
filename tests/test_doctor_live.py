"""The doctor live (ImpactWatch, for ``pipeline monitor``) and on station readings alone."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

from estimators.core.sheets import SHEETS
from estimators.core.stations import StationReading, detect_stations
from estimators.doctor.channel_stats import RotationSwing
from estimators.doctor.diagnosis import STATION_CRITERIA, Diagnosis, diagnose, summarise
from estimators.doctor.impacts import detect_impacts
from estimators.doctor.live_watch import JOIN_BLOCKS, Alert, ImpactWatch
from pipeline.sim import FaultSpec, ImpactSpec, simulate_run
from pipeline.sim.run import SimulatedRun
from tests.doctor_cases import short_run, short_scenario

_B_JUMP = FaultSpec("B", "bias_jump", 0.009)


def _swings(swings: list[RotationSwing]) -> list[tuple[float, ...]]:
    return [(s.t_start_s, s.t_end_s, s.turns, *s.swing, *s.centre) for s in swings]


def _replay(run: SimulatedRun, watch: ImpactWatch, block_s: float = 20.0) -> list[Alert]:
    """Feed the run as it would arrive: sample blocks, and each station once it has ended."""
    stations = detect_stations(run.samples, STATION_CRITERIA)
    t = run.samples.t_s
    alerts = []
    sent = 0
    for t0 in np.arange(0.0, t[-1] + block_s, block_s):
        block = run.samples.select((t >= t0) & (t < t0 + block_s))
        ready = [s for s in stations[sent:] if s.t_end_s < t0 + block_s]
        sent += len(ready)
        alerts += watch.push(block, ready)
    return alerts


def _judged_beside_offline(
    run: SimulatedRun, watch: ImpactWatch, stations: list[StationReading], block_s: float = 20.0
) -> Iterator[list[tuple[Diagnosis, Diagnosis]]]:
    """Feed the run in blocks (as :func:`_replay`); after each block, each judgement's diagnosis
    beside the doctor's offline one on every sample and station up to it."""
    cal = run.tool.calibration()
    t = run.samples.t_s
    sent = 0
    for t0 in np.arange(0.0, t[-1] + block_s, block_s):
        ready = [s for s in stations[sent:] if s.t_end_s < t0 + block_s]
        sent += len(ready)
        pairs = []
        for a in watch.push(run.samples.select((t >= t0) & (t < t0 + block_s)), ready):
            if a.kind != "judgement":
                continue
            assert a.diagnosis is not None
            whole = diagnose(
                run.samples.select(t < t0 + block_s), stations[:sent], cal, run.reference,
                impacts=a.diagnosis.impacts,
            )  # fmt: skip
            pairs.append((a.diagnosis, whole))
        yield pairs


def test_live_alert_at_the_impact_then_a_judgement_at_each_station_after() -> None:
    run = simulate_run(short_scenario(8101, FaultSpec("Y", "dead")))
    watch = ImpactWatch(run.tool.calibration(), run.reference, max_after=4)
    alerts = _replay(run, watch)
    impacts = [a for a in alerts if a.kind == "impact"]
    judgements = [a for a in alerts if a.kind == "judgement"]
    assert len(impacts) == 1
    truth = run.impacts[0].time_s
    assert abs(impacts[0].impact.time_s - truth) < 0.01
    assert impacts[0].t_s - truth < 20.0 + 1.0  # raised with the block that holds it
    assert "jar" in impacts[0].text
    assert [a.stations_after for a in judgements] == [1, 2, 3, 4]
    # a dead channel shows at the first station already
    for a in judgements:
        assert a.diagnosis is not None
        assert a.diagnosis.flagged == ["Y"]
        assert a.diagnosis.sensors["Y"].fault == "dead"
        assert "Y failed (dead" in a.text
    assert watch.latest is judgements[-1].diagnosis


def test_sample_by_sample_gives_the_alerts_of_whole_blocks() -> None:
    """Live, blocks hold a sample or two: the cheap path between shocks and the joining of
    held blocks must change nothing the watch says."""
    run = simulate_run(short_scenario(8102, FaultSpec("B", "bias_jump")))
    stations = detect_stations(run.samples, STATION_CRITERIA)

    def texts(alerts: list[Alert]) -> list[tuple[str, float, str]]:
        return [(a.kind, round(a.impact.time_s, 6), a.text) for a in alerts]

    whole = ImpactWatch(run.tool.calibration(), run.reference, max_after=3)
    by_blocks = _replay(run, whole)
    live = ImpactWatch(run.tool.calibration(), run.reference, max_after=3)
    by_sample: list[Alert] = []
    t = run.samples.t_s
    sent = 0
    for i in range(len(t)):
        ready = [s for s in stations[sent:] if s.t_end_s <= t[i]]
        sent += len(ready)
        by_sample += live.push(run.samples.select(slice(i, i + 1)), ready)
    by_sample += live.push(None, stations[sent:])
    assert [a.kind for a in by_blocks] == ["impact", "judgement", "judgement", "judgement"]
    assert texts(by_sample) == texts(by_blocks)
    # joined, not thousands of one-sample arrays (2,700 after the last judgement without)
    assert len(live._blocks) <= JOIN_BLOCKS + len(t) // JOIN_BLOCKS


def test_live_judgement_firms_up_a_bias_shift_within_a_few_stations() -> None:
    run = simulate_run(short_scenario(8102, FaultSpec("A", "bias_jump", 0.009)))
    watch = ImpactWatch(run.tool.calibration(), run.reference)
    judgements = [a for a in _replay(run, watch) if a.kind == "judgement"]
    last = judgements[-1].diagnosis
    assert last is not None
    assert last.flagged == ["A"]
    assert last.sensors["A"].fault == "bias_jump"
    named_at = next(
        a.stations_after for a in judgements if a.diagnosis and a.diagnosis.flagged == ["A"]
    )
    assert named_at <= 3


def test_live_quiet_run_raises_nothing() -> None:
    run = simulate_run(short_scenario(8103, impact=False))
    watch = ImpactWatch(run.tool.calibration(), run.reference)
    assert _replay(run, watch) == []
    assert watch.impacts == []


def test_station_readings_alone_are_enough_for_residual_faults() -> None:
    """A mud-pulse source has no raw samples: survey averages, their spread and the largest
    shock since the previous station. The impact and a bias shift still come out."""
    run = simulate_run(short_scenario(8104, FaultSpec("Z", "bias_jump", 900.0)))
    found = detect_stations(run.samples, STATION_CRITERIA)
    readings = []
    for k, st in enumerate(found):
        t = run.samples.t_s
        prev = found[k - 1].t_end_s if k else -1.0
        since = run.samples.shock_g[(t > prev) & (t <= st.t_end_s)]
        reading = StationReading(
            "", st.t_start_s, st.t_end_s, st.v, st.temp_c, 0, st.v_std, st.status,
            float(since.max()), "mudpulse", k,
        )  # fmt: skip
        readings.append(reading)
    d = diagnose(None, readings, run.tool.calibration(), run.reference)
    assert len(d.impacts) == 1
    assert readings[3].t_end_s < d.impacts[0].time_s < readings[4].t_start_s
    assert d.flagged == ["Z"]
    assert d.sensors["Z"].fault == "bias_jump"


def test_a_long_run_keeps_only_the_last_keep_s_of_samples() -> None:
    """Memory flat in run length: blocks older than ``keep_s`` are let go as new ones come, not
    only when a judgement looks back (a run without a shock never judges)."""
    run = simulate_run(short_scenario(8103, impact=False))
    keep_s, block_s = 200.0, 20.0
    watch = ImpactWatch(run.tool.calibration(), run.reference, keep_s=keep_s)
    assert run.samples.t_s[-1] > 3 * keep_s
    _replay(run, watch, block_s)
    kept = watch._blocks  # what it holds is the point
    assert kept[-1].t_s[-1] == run.samples.t_s[-1]
    assert kept[-1].t_s[-1] - kept[0].t_s[0] <= keep_s + block_s


def test_a_quiet_run_keeps_a_station_cycle_of_samples_whatever_its_length() -> None:
    """Memory flat in run length: with no impact the watch holds the samples still to be looked
    at (the next station's window, the pumps-on stretch going on, the next scan), not
    ``keep_s`` (6 h) of them; what a judgement takes of the rest is kept as summaries."""
    run = simulate_run(short_run(8105, n=24, drill_s=60.0, impact_after=None))
    watch = ImpactWatch(run.tool.calibration(), run.reference)
    assert watch.keep_s > run.samples.t_s[-1]  # so keep_s lets go of nothing here
    _replay(run, watch)
    stations = detect_stations(run.samples, STATION_CRITERIA)
    kept = watch._blocks
    assert kept[-1].t_s[-1] == run.samples.t_s[-1]
    # from the newest station's start on at most, and no more than a station cycle before it
    assert stations[-2].t_start_s <= kept[0].t_s[0] <= stations[-1].t_start_s
    assert sum(len(b) for b in kept) < len(run.samples) / 10
    # each station's statistics made on the plain frame after it (the last one's still to come)
    assert len(watch._rows) == len(stations) - 1
    watch.push(run.samples.select(slice(-1, None)))
    assert len(watch._rows) == len(stations)
    assert len(watch._stretches) == watch.config.max_stretches


def test_letting_go_before_the_impact_changes_no_judgement() -> None:
    """What the watch lets go of before an impact is what no judgement looks at: each alert's
    diagnosis is the doctor's on every sample and station up to it."""
    run = simulate_run(short_run(8106, n=16, drill_s=60.0, impact_after=11, fault=_B_JUMP))
    cal = run.tool.calibration()
    stations = detect_stations(run.samples, STATION_CRITERIA)
    watch = ImpactWatch(cal, run.reference, max_after=3)
    judged = 0
    for pairs in _judged_beside_offline(run, watch, stations):
        for live, whole in pairs:
            assert live.to_mapping() == whole.to_mapping()
            judged += 1
    assert judged == 3
    # samples were let go before the impact: the check above is not of a whole buffer
    assert watch._blocks[0].t_s[0] > stations[3].t_start_s


def test_the_rotation_it_summarises_is_the_doctors() -> None:
    """Each pumps-on stretch is summarised once, after it ends: the swings the watch keeps are
    those the doctor finds in the whole run, and the stretches it keeps the last
    ``max_stretches`` of them, sample for sample."""
    run = simulate_run(short_run(8105, n=12, drill_s=60.0, impact_after=None))
    cal, s = run.tool.calibration(), run.samples
    watch = ImpactWatch(cal, run.reference)
    _replay(run, watch, block_s=7.0)  # stretches cut across blocks
    stations = detect_stations(s, STATION_CRITERIA)
    whole = summarise(s, stations, cal, [], watch.config)
    k = watch.config.max_stretches
    assert len(whole.stretches) > k
    assert _swings(watch._swings) == _swings(whole.swings)
    assert len(watch._stretches) == k
    for mine, doctors in zip(watch._stretches, whole.stretches[-k:], strict=True):
        np.testing.assert_array_equal(mine.t_s, doctors.t_s)
        np.testing.assert_array_equal(mine.v_mag, doctors.v_mag)
    assert watch._gaps == list(whole.gaps) == []


@pytest.mark.parametrize("cuts", [(), ((60.0, 75.0), (800.0, 815.0))], ids=["whole", "gaps"])
def test_letting_go_after_the_impacts_changes_no_judgement(
    cuts: tuple[tuple[float, float], ...],
) -> None:
    """After an impact too the watch lets go of the samples, keeping summaries (the stations'
    channel statistics, the rotating stretches' swings, the stretches near each impact, the
    gaps): each alert's diagnosis, a second impact's (which judges the first again) included,
    is the doctor's on every sample and station up to it; with stretches of samples lost while
    drilling, long let go by the judgements, too."""
    sc = dataclasses.replace(
        short_run(8108, n=22, drill_s=60.0, impact_after=3, fault=_B_JUMP),
        impacts=(ImpactSpec(3), ImpactSpec(13)),
    )
    run = simulate_run(sc)
    samples = run.samples
    for lo, hi in cuts:
        samples = samples.select((samples.t_s < lo) | (samples.t_s > hi))
    run = dataclasses.replace(run, samples=samples)
    cal = run.tool.calibration()
    stations = detect_stations(run.samples, STATION_CRITERIA)
    watch = ImpactWatch(cal, run.reference, max_after=3)
    judged = 0
    held: list[float] = []
    for pairs in _judged_beside_offline(run, watch, stations):
        for live, whole in pairs:
            assert live.to_mapping() == whole.to_mapping()
            assert _swings(live.swings) == _swings(whole.swings)
            judged += 1
        held.append(float(watch._blocks[-1].t_s[-1] - watch._blocks[0].t_s[0]))
    assert len(watch.impacts) == 2
    assert judged == 6
    # two station cycles (30 s station, 60 s drilling) at most, after the impacts as before
    # them: from the newest station's start, summarised on the frame after the next station's
    assert max(held) <= 2 * (30.0 + 60.0)
    assert watch._blocks[0].t_s[0] >= stations[-2].t_start_s
    assert len(watch._stretches) <= 2 * 2 * watch.config.max_stretches + 2
    assert [(round(g.start_s), round(g.end_s)) for g in watch._gaps] == [
        (round(a), round(b)) for a, b in cuts
    ]


def test_a_pinned_accelerometer_is_one_event_live_as_in_the_whole_run() -> None:
    """B pinned at its rail by the jar (5 g of bias, past its 4 g range) clips again each time
    the tool moves: live, in small blocks or large, the watch raises the one impact that
    :func:`detect_impacts` finds in the whole run, and judges B saturated after it."""
    run = simulate_run(short_scenario(8107, FaultSpec("B", "bias_jump", 5.0)))
    cal = run.tool.calibration()
    rail_v = np.abs(cal.require("accel").sf[:, 0]) * SHEETS["accel"].range
    whole = detect_impacts(run.samples, rail_v)
    assert [i.kind for i in whole] == ["jar"]
    for block_s in (1.0, 20.0):
        watch = ImpactWatch(cal, run.reference, max_after=3)
        alerts = _replay(run, watch, block_s)
        impacts = [a.impact for a in alerts if a.kind == "impact"]
        assert impacts == whole, block_s
        judgements = [a for a in alerts if a.kind == "judgement"]
        assert judgements, block_s
        assert judgements[-1].diagnosis is not None
        assert judgements[-1].diagnosis.sensors["B"].fault == "saturated"
