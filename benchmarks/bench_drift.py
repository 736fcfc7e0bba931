"""Drift tracking: the cost of one station against a bare filterpy EKF of the same size, and our
RTS pass against filterpy's on the tracker's own filtered run."""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from benchmarks.harness import Row, best_of
from estimators.core.sensor_model import FloatArray
from estimators.core.stations import StationReading
from estimators.drift.model import N_MEASUREMENTS, N_STATES, process_noise
from estimators.drift.smoothing import rts_smooth
from estimators.drift.tracker import DriftTracker
from estimators.drift.update import innovation, schmidt_joseph_update
from pipeline.runtime import DriftSettings, RunContext
from pipeline.runtime.replay import replay
from pipeline.runtime.stages.chains import tracking_stages
from pipeline.sim import ImpactSpec
from pipeline.sim.outputs import write_outputs
from pipeline.sim.readings import station_readings
from pipeline.sim.run import simulate_run
from pipeline.sim.scenario import Scenario
from transports.base import open_transport

REPEATS = 200  # station updates per timing
RTS_STATIONS = (48, 400)


def _stations(n: int = REPEATS) -> tuple[DriftTracker, list[StationReading]]:
    """A fresh tracker and ``n`` station readings: a 48-station run, repeated later in time."""
    run = simulate_run(
        Scenario(seed=1, drill_s=30.0, field_nt=46639.0, dip_deg=49.01, declination_deg=4.09)
    )
    base = station_readings(run)
    span = base[-1].t_end_s + 60.0
    readings = [
        dataclasses.replace(r, t_start_s=r.t_start_s + i * span, t_end_s=r.t_end_s + i * span)
        for i in range(n // len(base) + 1)
        for r in base
    ][:n]
    return DriftTracker(run.tool.calibration(), run.reference), readings


def rows() -> Iterable[Row]:
    tracker, readings = _stations()
    bench, reference = tracker.model.bench, tracker.reference

    def ours() -> None:
        t = DriftTracker(bench, reference)
        for r in readings:
            t.update(r)

    rng = np.random.default_rng(0)
    H = rng.standard_normal((N_MEASUREMENTS, N_STATES))
    R = np.eye(N_MEASUREMENTS)
    Q = process_noise(360.0)
    zs = rng.standard_normal((REPEATS, N_MEASUREMENTS))

    def bare() -> None:
        ekf = ExtendedKalmanFilter(dim_x=N_STATES, dim_z=N_MEASUREMENTS)
        ekf.x, ekf.P, ekf.Q, ekf.R = np.zeros(N_STATES), np.eye(N_STATES) * 100.0, Q, R
        for z in zs:
            ekf.predict()
            ekf.update(z, HJacobian=lambda _x: H, Hx=lambda x: H @ x)

    t_bare = best_of(bare, repeat=5) / REPEATS
    yield Row(
        "drift tracker, one station (model, R, gate, Schmidt/Joseph update, corrected survey)",
        best_of(ours, repeat=5) / REPEATS,
        "filterpy EKF predict+update, 12x3",
        t_bare,
        goal="<= 20 (a station every few minutes)",
    )

    consider = np.zeros(N_STATES, dtype=bool)

    def algebra() -> None:
        x: FloatArray = np.zeros(N_STATES)
        P: FloatArray = np.eye(N_STATES) * 100.0
        for z in zs:
            P = P + Q
            inn = innovation(P, H, R, z - H @ x)
            x, P, _ = schmidt_joseph_update(x, P, H, R, inn.y, consider)

    yield Row(
        "drift filter algebra alone: predict, NIS and excitation, Schmidt/Joseph update",
        best_of(algebra, repeat=5) / REPEATS,
        "filterpy EKF predict+update, 12x3",
        t_bare,
        goal="<= 2",
    )

    yield from (_rts_row(n) for n in RTS_STATIONS)
    yield from _replay_rows()


def _filtered_run(n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The tracker's filtered ``x``, ``P`` after each of ``n`` stations, with the ``F`` (I: random
    walks) and ``Q`` that take each station to the next (:func:`rts_smooth`'s convention)."""
    tracker, readings = _stations(n)
    for r in readings:
        tracker.update(r)
    history = tracker.history
    xs = np.array([h.x for h in history])
    Ps = np.array([h.P for h in history])
    walk = tracker.config.walk()
    steps = np.diff([h.time_s for h in history])
    Qs = np.array([process_noise(dt, walk) for dt in steps] + [np.zeros((N_STATES, N_STATES))])
    Fs = np.array([np.eye(N_STATES)] * len(history))
    return xs, Ps, Fs, Qs


def _rts_row(n: int) -> Row:
    """Our RTS pass against filterpy's ``KalmanFilter.rts_smoother`` on the same sequence.

    filterpy's method takes ``Fs[k+1]``, ``Qs[k+1]`` to step k to k+1, hence the shift. Ours
    stays though filterpy's is about 1.35 times faster: filterpy's (an explicit inverse, no
    symmetrisation) agrees to ~1e-13 but moves the doctor's fitted bias jump on
    recordings/jar-damaged in its 11th digit, and the shipped outputs are kept byte for byte;
    the pass is under 0.1 % of a replay (the replay row below).
    """
    xs, Ps, Fs, Qs = _filtered_run(n)
    Fs_next, Qs_next = np.roll(Fs, 1, axis=0), np.roll(Qs, 1, axis=0)
    kf = KalmanFilter(dim_x=N_STATES, dim_z=N_MEASUREMENTS)
    return Row(
        f"RTS pass over the tracker's {n} stations (12 states, Schmidt-filtered, per-step Q)",
        best_of(lambda: rts_smooth(xs, Ps, Fs, Qs), repeat=7),
        "filterpy KalmanFilter.rts_smoother",
        best_of(lambda: kf.rts_smoother(xs, Ps, Fs_next, Qs_next), repeat=7),
        goal="none: filterpy's is faster, ours kept for byte-identical outputs (_rts_row)",
    )


def _replay_rows() -> Iterable[Row]:
    """A whole 48-station CAN log replayed with drift tracking (and the RTS pass) and without."""
    run = simulate_run(Scenario(impacts=(ImpactSpec(20),)))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_outputs(run, folder, ("can-log",))
        log = folder / "run.log"

        def once(track: bool) -> None:
            ctx = RunContext(
                calibration=run.tool.calibration(),
                reference=run.reference,
                source=str(log),
                drift=DriftSettings(smooth=True),
            )
            replay(open_transport(str(log)), ctx, stages=tracking_stages(track))

        yield Row(
            f"replay of a 48-station CAN log ({len(run.samples)} samples), tracking + RTS on",
            best_of(lambda: once(True), repeat=3),
            "the same replay, tracking off",
            best_of(lambda: once(False), repeat=3),
            goal="<= 1.2",
        )
