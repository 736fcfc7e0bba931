"""Drift tracking: the cost of one station against a bare filterpy EKF of the same size."""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from benchmarks.harness import Row, best_of
from estimators.core.sensor_model import FloatArray
from estimators.core.stations import StationReading
from estimators.drift.model import N_MEASUREMENTS, N_STATES, process_noise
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


def _stations() -> tuple[DriftTracker, list[StationReading]]:
    run = simulate_run(
        Scenario(seed=1, drill_s=30.0, field_nt=46639.0, dip_deg=49.01, declination_deg=4.09)
    )
    base = station_readings(run)
    span = base[-1].t_end_s + 60.0
    readings = [
        dataclasses.replace(r, t_start_s=r.t_start_s + i * span, t_end_s=r.t_end_s + i * span)
        for i in range(REPEATS // len(base) + 1)
        for r in base
    ][:REPEATS]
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

    yield from _replay_rows()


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
