"""Shared pieces of the drift-tracking tests: scenarios, bench solutions, truth, one tracked run."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from estimators.core.calibration import Calibration
from estimators.core.sensor_model import FloatArray, TriadCoefficients
from estimators.core.sheets import SHEETS
from estimators.core.survey import compute_surveys, wrap_deg
from estimators.drift.model import BIAS_SCALE, SF_SCALE, walk_sigma_per_sqrt_h
from estimators.drift.rotation_circle import rotation_reading
from estimators.drift.tracker import (
    DriftTracker,
    TrackedRotation,
    TrackedSurvey,
    TrackerConfig,
    observed_mask,
)
from pipeline.sim.readings import drilling_samples, station_readings
from pipeline.sim.run import SimulatedRun
from pipeline.sim.scenario import Scenario

FIELD_NT, DIP_DEG, DECLINATION_DEG = 46639.0, 49.01, 4.09  # the example site, as IGRF gives it


def scenario(seed: int, **knobs: Any) -> Scenario:
    """A simulated run at the example site, its field given (no IGRF evaluation per run)."""
    return Scenario(
        seed=seed,
        field_nt=FIELD_NT,
        dip_deg=DIP_DEG,
        declination_deg=DECLINATION_DEG,
        **knobs,
    )


def perturbed(cal: Calibration, e: FloatArray) -> Calibration:
    """A bench solution off the truth by the deviation ``e`` (state units): truth = bench + e."""
    triads = []
    for j0, c in ((0, cal.require("accel")), (3, cal.require("mag"))):
        bias = c.bias.copy()
        bias[:, 0] -= BIAS_SCALE[j0 : j0 + 3] * e[j0 : j0 + 3]
        sf = c.sf / (1.0 + SF_SCALE * e[6 + j0 : 9 + j0])[:, None]
        triads.append(TriadCoefficients(c.kind, sf, bias, c.m))
    return Calibration(triads[0], triads[1], cal.T_C, {"source": "perturbed bench"})


def truth_states(run: SimulatedRun, bench: Calibration) -> FloatArray:
    """The true deviation of the tool from ``bench`` at every station, ``(K, 12)``."""
    accel, mag = bench.require("accel"), bench.require("mag")
    out = []
    for st in run.stations:
        a = TriadCoefficients.from_vector("accel", st.coefficients[:30])
        m = TriadCoefficients.from_vector("mag", st.coefficients[30:])
        bias = np.concatenate([a.bias[:, 0] - accel.bias[:, 0], m.bias[:, 0] - mag.bias[:, 0]])
        sf = np.concatenate([a.sf[:, 0] / accel.sf[:, 0], m.sf[:, 0] / mag.sf[:, 0]]) - 1.0
        out.append(np.concatenate([bias / BIAS_SCALE, sf / SF_SCALE]))
    return np.array(out)


def matched_scenario(
    seed: int, station_s: float = 20.0, drill_s: float = 30.0, **knobs: Any
) -> Scenario:
    """A short run whose truth is what the filter assumes, for consistency statistics.

    Drift a random walk at the sheets' rates (knots 10 s apart, finer than the stations),
    averaged-reading noise as the sheets say, the references varying from station to station
    by the tracker's default ``ReferenceSigma``; ``knobs`` as :func:`scenario`'s (the drift
    scaled to the run they make, second shots and all).
    """
    ref = TrackerConfig().reference_sigma
    knot_s = 10.0
    sc = scenario(seed, station_s=station_s, drill_s=drill_s, drift_knot_s=knot_s, **knobs)
    last_knot = np.arange(0.0, sc.duration_s + knot_s, knot_s)[-1]
    hours = np.sqrt(last_knot / 3600.0)
    walk = walk_sigma_per_sqrt_h()
    per_station = np.sqrt(station_s * 10.0)  # samples averaged at 10 Hz
    return dataclasses.replace(
        sc,
        drift_accel_bias_g=walk[0] * BIAS_SCALE[0] * hours,
        drift_mag_bias_nt=walk[3] * hours,
        drift_accel_sf=walk[6] * SF_SCALE * hours,
        drift_mag_sf=walk[9] * SF_SCALE * hours,
        noise_accel_g=SHEETS["accel"].noise * per_station,
        noise_mag_nt=SHEETS["mag"].noise * per_station,
        ref_noise_gravity_g=ref.gravity_g,
        ref_noise_field_nt=ref.field_nt,
        ref_noise_dip_deg=ref.dip_deg,
    )


@dataclass
class Tracked:
    run: SimulatedRun
    bench: Calibration
    tracker: DriftTracker
    filtered: list[TrackedSurvey]
    smoothed: list[TrackedSurvey]
    rotations: list[TrackedRotation]

    @property
    def last_shots(self) -> NDArray[np.intp]:
        """The index of each depth's last shot among the readings: every reading but a first
        shot that a second one follows (``Scenario.second_shot_below_deg``)."""
        k = np.array([s.station for s in self.run.stations])
        return np.flatnonzero(np.append(k[1:] != k[:-1], True))

    def errors(self, which: str) -> tuple[FloatArray, FloatArray]:
        """Inclination and azimuth errors (deg) per station: 'bench', 'filtered', 'smoothed';
        at a depth shot twice, the second shot's (the survey of that depth once both are in)."""
        recs = self.smoothed if which == "smoothed" else self.filtered
        recs = [recs[k] for k in self.last_shots]
        if which == "bench":  # the bench calibration alone on the same readings
            v = np.array([r.station.v for r in recs])
            temp = np.array([r.station.temp_c for r in recs])
            sv = compute_surveys(
                self.bench.gravity(v[:, :3], temp), self.bench.field(v[:, 3:], temp)
            )
            inc, azi = sv.inc_deg, sv.azi_deg
        else:
            inc = np.array([r.corrected.inc_deg[0] for r in recs])
            azi = np.array([r.corrected.azi_deg[0] for r in recs])
        truth = [self.run.stations[k] for k in self.last_shots]
        inc_t = np.array([s.inc_deg for s in truth])
        azi_t = np.array([s.azi_deg for s in truth])
        return inc - inc_t, wrap_deg(azi - azi_t)


def track(
    run: SimulatedRun,
    bench: Calibration | None = None,
    config: TrackerConfig | None = None,
    rotation: bool = True,
    circle_floor_nt: float | None = None,
    smooth: bool = True,
    second_shot: bool = True,
) -> Tracked:
    """The tracker over a simulated run as the runtime will drive it: station, stretch, ...;
    a second shot at a depth taken as one (``second_shot``) or as a station like any."""
    bench = bench or run.tool.calibration()
    tracker = DriftTracker(bench, run.reference, config)
    stretches = drilling_samples(run)
    filtered, rotations = [], []
    depth = [s.station for s in run.stations]
    for k, reading in enumerate(station_readings(run)):
        if second_shot and k and depth[k] == depth[k - 1]:
            filtered.append(tracker.update_second_shot(reading))
        else:
            filtered.append(tracker.update(reading))
        if rotation and k < len(stretches):
            rot = (
                rotation_reading(stretches[k], bench)
                if circle_floor_nt is None
                else rotation_reading(stretches[k], bench, floor_nt=circle_floor_nt)
            )
            if rot is not None:
                rotations.append(tracker.update_rotation(rot))
    smoothed = tracker.smooth() if smooth else []
    return Tracked(run, bench, tracker, filtered, smoothed, rotations)


def prior_draw(seed: int, config: TrackerConfig | None = None) -> FloatArray:
    """A bench-solution error drawn from the tracker's prior, reproducibly per seed."""
    sigma = np.asarray((config or TrackerConfig()).prior_sigma)
    draw: FloatArray = np.random.default_rng([seed, 77]).standard_normal(sigma.size) * sigma
    return draw


def rms(a: FloatArray) -> float:
    a = np.asarray(a, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a**2)))


def nees_in_band(rec: TrackedSurvey, x_true: FloatArray) -> bool | None:
    """Whether the NEES of the record's observed states lies in its 95 % chi-square band (None
    where no state is observed yet)."""
    mask = observed_mask(rec)
    dof = int(mask.sum())
    if not dof:
        return None
    err = (rec.x - x_true)[mask]
    q = float(err @ np.linalg.solve(rec.P[np.ix_(mask, mask)], err))
    lo, hi = np.asarray(chi2.ppf([0.025, 0.975], dof))
    return bool(lo <= q <= hi)


def nis_band(nis: Sequence[float]) -> tuple[float, float, float]:
    """The mean NIS of ``len(nis)`` three-component measurements and its 95 % band:
    ``(mean, lo, hi)``."""
    n = len(nis)
    lo, hi = np.asarray(chi2.ppf([0.025, 0.975], 3 * n)) / n
    return float(np.mean(nis)), float(lo), float(hi)
