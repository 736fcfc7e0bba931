"""Short simulated runs for the doctor's tests, and the fault sizes they use.

A short run keeps what the judgement needs (10 stations of 30 s, 60 s drilling stretches,
4 stations before the impact and 6 after, a build from 15 to 60 deg so the stations differ in
attitude) and the *rate* of drift of the default 5-hour run: the drift totals are scaled by
the square root of the duration, as a random walk's are.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from estimators.core.calibration import Calibration
from estimators.core.reference import Tolerances
from estimators.core.stations import detect_stations
from estimators.doctor.diagnosis import STATION_CRITERIA, Diagnosis, diagnose
from pipeline.sim import FaultSpec, ImpactSpec, Scenario, simulate_run
from pipeline.sim.run import SimulatedRun

DEFAULT = Scenario()
FIELD_NT = 46639.0  # the scenario site's IGRF total field, for tolerances of magnetometer scale

# the QC tolerance each fault size is a multiple of (conventions.md, Tolerances)
TOLERANCE = {
    ("accel", "bias_jump"): Tolerances.gl_g,
    ("mag", "bias_jump"): Tolerances.hl_nt,
    ("accel", "scale_change"): Tolerances.gl_g,
    ("mag", "scale_change"): Tolerances.hl_nt / FIELD_NT,
    ("accel", "noisy"): 2.5,  # the doctor's noise tolerance: 2.5x the channel's own noise
    ("mag", "noisy"): 2.5,
}
MULTIPLES = (1.3, 3.0, 10.0, 30.0)  # just above the tolerance ... gross


def short_run(
    seed: int,
    *,
    n: int,
    drill_s: float,
    impact_after: int | None,
    fault: FaultSpec | None = None,
    azimuth_deg: float | None = None,
) -> Scenario:
    """``n`` stations of 30 s, ``drill_s`` of drilling between, a 1000 g jar after station
    ``impact_after`` (none if None), a build from 15 to 60 deg on an azimuth drawn from the seed
    (or ``azimuth_deg``) turning 20 deg, the default run's rate of drift (its totals scaled by the
    square root of the duration, as a random walk's are)."""
    azi = (
        float(np.random.default_rng([seed, 77]).uniform(0, 360))
        if azimuth_deg is None
        else azimuth_deg
    )
    return dataclasses.replace(
        DEFAULT,
        seed=seed,
        n_stations=n,
        station_s=30.0,
        drill_s=drill_s,
        inc_start_deg=15.0,
        inc_end_deg=60.0,
        azi_start_deg=azi,
        azi_end_deg=azi + 20.0,
        impacts=() if impact_after is None else (ImpactSpec(impact_after),),
        fault=fault,
    ).at_default_drift_rate()  # the sheets' rate, whatever the run's length


def short_scenario(
    seed: int,
    fault: FaultSpec | None = None,
    impact: bool = True,
    azimuth_deg: float | None = None,
) -> Scenario:
    """The doctor's short run: 10 stations, 60 s drilling between, the jar after station 3."""
    return short_run(
        seed, n=10, drill_s=60.0, impact_after=3 if impact else None, fault=fault,
        azimuth_deg=azimuth_deg,
    )  # fmt: skip


def run_doctor(run: SimulatedRun, cal: Calibration | None = None) -> Diagnosis:
    """What ``pipeline doctor`` does with a recording: find the stations, then judge."""
    stations = detect_stations(run.samples, STATION_CRITERIA)
    return diagnose(run.samples, stations, cal or run.tool.calibration(), run.reference)


def simulate(scenario: Scenario) -> SimulatedRun:
    return simulate_run(scenario)


def drop_chunk(src: Path, dst: Path, k: int) -> tuple[float, float]:
    """``src`` without its ``k``-th message (one chunk of the simulator's recordings), as a
    reader that skips a damaged chunk sees it; returns the lost message's log time and the
    next one's, from the first message's (s: the recording's own clock)."""
    with src.open("rb") as f, dst.open("wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out)
        writer.start(profile="", library="tests")
        schemas = {
            sid: writer.register_schema(sc.name, sc.encoding, sc.data)
            for sid, sc in summary.schemas.items()
        }
        channels = {
            cid: writer.register_channel(
                ch.topic, ch.message_encoding, schemas[ch.schema_id], ch.metadata
            )
            for cid, ch in summary.channels.items()
        }
        for md in reader.iter_metadata():
            writer.add_metadata(md.name, md.metadata)
        times = []
        for n, (_, ch, m) in enumerate(reader.iter_messages()):
            times.append(m.log_time / 1e9)
            if n != k:
                writer.add_message(channels[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
        writer.finish()  # type: ignore[no-untyped-call]
    return times[k] - times[0], times[k + 1] - times[0]
