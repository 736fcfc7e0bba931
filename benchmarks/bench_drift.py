"""Drift tracking: the cost of one station against a bare filterpy EKF of the same size, our
RTS pass against filterpy's on the tracker's own filtered run, and drillstring interference
corrected four ways on the same steel-BHA runs.

The MSA comparison (:func:`_msa_rows`): azimuth RMS error after the first ten stations of runs
with a typical steel BHA (``pipeline/sim/interference.py``), for the tracker with soft-iron
states (RTS-smoothed), the classic batch MSA (``estimators/drift/msa.py``) and the short-collar
correction (``estimators/drift/short_collar.py``), against mwdstd's MSA (``mwdmsa`` of
mwdstdcore, AGPL: run as a separate process on a CSV of the bench-only vectors, never
imported) where it is installed: ``MWDSTD_MWDMSA`` names its ``mwdmsa`` script, else ``mwdmsa``
on PATH; without it, the short-collar correction is the peer.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from benchmarks.harness import Row, best_of
from estimators.core.reference import Reference
from estimators.core.sensor_model import FloatArray
from estimators.core.stations import StationReading
from estimators.core.survey import compute_surveys, wrap_deg
from estimators.drift.model import N_MEASUREMENTS, N_STATES, process_noise
from estimators.drift.msa import msa_runs
from estimators.drift.rotation_circle import rotation_reading
from estimators.drift.short_collar import short_collar_surveys
from estimators.drift.smoothing import rts_smooth
from estimators.drift.tracker import (
    DRIFT_RATE_TAU_S,
    STEEL_BHA_SOFT_IRON_PPM,
    DriftTracker,
    TrackerConfig,
)
from estimators.drift.update import innovation, schmidt_joseph_update
from pipeline.runtime import DriftSettings, RunContext
from pipeline.runtime.replay import replay
from pipeline.runtime.stages.chains import tracking_stages
from pipeline.sim import ImpactSpec
from pipeline.sim.interference import TYPICAL_STEEL_BHA
from pipeline.sim.outputs import write_outputs
from pipeline.sim.readings import drilling_samples, station_readings
from pipeline.sim.run import simulate_run
from pipeline.sim.scenario import Scenario
from transports.base import open_transport

REPEATS = 200  # station updates per timing
RTS_STATIONS = (48, 400)
MSA_SEEDS = (1, 2, 3)  # mwdstd takes some 20 s a run
SETTLE_STATIONS = 10
STANDARD_GRAVITY_M_S2 = 9.80665  # mwdstd takes gravity in m/s^2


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
    t_ours = best_of(ours, repeat=5) / REPEATS
    yield Row(
        "drift tracker, one station (model, R, gate, Schmidt/Joseph update, corrected survey)",
        t_ours,
        "filterpy EKF predict+update, 12x3",
        t_bare,
        goal="<= 20 (a station every few minutes)",
    )
    rates = TrackerConfig(drift_rate_tau_s=DRIFT_RATE_TAU_S)

    def with_rates() -> None:
        t = DriftTracker(bench, reference, rates)
        for r in readings:
            t.update(r)

    yield Row(
        "drift tracker with drift rates (24 filter states), one station",
        best_of(with_rates, repeat=5) / REPEATS,
        "the random-walk tracker (12 states), one station",
        t_ours,
        goal="<= 1.3 (the station frame's 5 ms)",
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
    yield from _msa_rows()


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


def _mwdmsa() -> str | None:
    return os.environ.get("MWDSTD_MWDMSA") or shutil.which("mwdmsa")


def _mwdstd_azimuth(
    mwdmsa: str, md_m: FloatArray, G: FloatArray, H: FloatArray, ref: Reference
) -> FloatArray:
    """mwdstd's MSA-corrected azimuth (deg) of the stations: its CLI on a CSV of ``md, gx, gy,
    gz (m/s^2), bx, by, bz (nT), g, B, dip, declination, grid`` (its conventions match ours:
    z along the tool, a vertical tool reads +g, the same azimuth formula)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "stations.csv"
        with path.open("w", newline="") as f:
            w = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC)
            for md, g, h in zip(md_m, G * STANDARD_GRAVITY_M_S2, H, strict=True):
                row = [float(md), *map(float, g), *map(float, h)]
                w.writerow(
                    [
                        *row,
                        STANDARD_GRAVITY_M_S2 * ref.gravity_g,
                        ref.field_nt,
                        ref.dip_deg,
                        0.0,
                        0.0,
                    ]
                )
        out = subprocess.run(
            [mwdmsa, str(path), "-ot", "srv", "-nh"], capture_output=True, text=True, check=True
        )
    return np.array([float(r[8]) for r in csv.reader(out.stdout.splitlines()) if r])


def _msa_rows() -> Iterable[Row]:
    """Azimuth RMS after the first ten stations of typical steel-BHA runs, four corrections."""
    config = TrackerConfig(soft_iron_prior_ppm=STEEL_BHA_SOFT_IRON_PPM)
    mwdmsa = _mwdmsa()
    errors: dict[str, list[FloatArray]] = {
        k: [] for k in ("tracker", "msa", "scc", "bench", "mwdstd")
    }
    seconds = {"msa": 0.0, "mwdstd": 0.0}
    for seed in MSA_SEEDS:
        run = simulate_run(
            Scenario(
                seed=seed,
                field_nt=46639.0,
                dip_deg=49.01,
                declination_deg=4.09,
                bha=(TYPICAL_STEEL_BHA,),
            )
        )
        bench, ref = run.tool.calibration(), run.reference
        readings = station_readings(run)
        azi_t = np.array([s.azi_deg for s in run.stations])
        v = np.array([r.v for r in readings])
        temp = np.array([r.temp_c for r in readings])
        G, H = bench.gravity(v[:, :3], temp), bench.field(v[:, 3:], temp)
        tracker = DriftTracker(bench, ref, config)
        stretches = drilling_samples(run)
        for k, reading in enumerate(readings):
            tracker.update(reading)
            rot = rotation_reading(stretches[k], bench) if k < len(stretches) else None
            if rot is not None:
                tracker.update_rotation(rot)
        smoothed = np.array([r.corrected.azi_deg[0] for r in tracker.smooth()])
        t0 = time.perf_counter()
        msa = msa_runs(bench, ref, readings, config=config)[0].surveys.azi_deg
        seconds["msa"] += time.perf_counter() - t0
        scc = short_collar_surveys(G, H, ref).azi_deg
        got = {"tracker": smoothed, "msa": msa, "scc": scc, "bench": compute_surveys(G, H).azi_deg}
        if mwdmsa is not None:
            t0 = time.perf_counter()
            md = np.array([s.md_m for s in run.stations])
            got["mwdstd"] = _mwdstd_azimuth(mwdmsa, md, G, H, ref)
            seconds["mwdstd"] += time.perf_counter() - t0
        for name, azi in got.items():
            errors[name].append(wrap_deg(azi - azi_t)[SETTLE_STATIONS:])
    rms = {k: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in errors.items() if v}
    what = f"azimuth RMS after {SETTLE_STATIONS} stations, {len(MSA_SEEDS)} steel-BHA runs"
    peer, peer_name = (
        ("mwdstd", "mwdstd mwdmsa (MSA)") if "mwdstd" in rms else ("scc", "short collar")
    )
    names = {
        "tracker": "drift tracker + soft iron, RTS-smoothed",
        "msa": "classic MSA (Gauss-Newton)",
        "scc": "short-collar correction",
        "bench": "bench calibration alone",
    }
    for key, label in names.items():
        if key != peer:
            # the tracker's is the goal; the others stand beside it, side by side with the peer
            goal = "<= 1" if key == "tracker" else ""
            yield Row(f"{what}: {label}", rms[key], peer_name, rms[peer], unit="deg", goal=goal)
    if "mwdstd" in rms:
        yield Row(
            f"classic MSA over {len(MSA_SEEDS)} 48-station runs (our process)",
            seconds["msa"],
            "mwdstd mwdmsa, its own process, same stations",
            seconds["mwdstd"],
            goal="<= 1",
        )
