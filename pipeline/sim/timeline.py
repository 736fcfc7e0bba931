"""When and where the simulated tool is: the run's segments, its sample times, the slow histories.

A run is segments, a static station then the drilling stretch after it (rotary or sliding).
The tool samples at ``rate_hz``, and at ``burst_rate_hz`` around each jar impact;
:class:`SampleClock` gives the sample times of any stretch of the run exactly as those of the
whole run (the base grid is ``i / rate_hz`` at whole-run index ``i``), and
:func:`timeline_at` where each sample falls. The temperature's thermal lag
(:class:`ThermalHistory`) and the drift's random walk (:class:`DriftCurve`) are computed once for
the run on their own coarse grids, then read at any sample time.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.sensor_model import FloatArray
from pipeline.sim.scenario import Scenario
from pipeline.sim.trajectory import Trajectory

STATIC, ROTARY, SLIDE, TURN = 0, 1, 2, 3
DRILLING = (ROTARY, SLIDE)  # pumps on; a turn between two shots is on bottom, pumps off
_THERMAL_STEP_S = 1.0
_TURN_SCATTER_DEG = 10.0  # how far a turn on bottom falls from the one asked for, 1 sigma


@dataclass(frozen=True)
class Segments:
    kind: NDArray[np.int_]
    t0: FloatArray
    t1: FloatArray
    md0: FloatArray
    md1: FloatArray
    tf0: FloatArray
    station: NDArray[np.int_]  # station index of a static segment, else the one before

    @property
    def t_end_s(self) -> float:
        return float(self.t1[-1])


def segments(sc: Scenario, traj: Trajectory, rng: np.random.Generator) -> Segments:
    """The run's segments. A second shot (``Scenario.second_shots``) is a turn then another
    static segment of the same station, its toolface drawn from a generator of its own so that
    every other draw is the one a run without second shots makes."""
    impact_stretches = {i.after_station for i in sc.impacts}
    second_shots = set(sc.second_shots)
    turn_rng = np.random.default_rng([sc.seed, 0x2507])
    kind, t0, t1, md0, md1, tf0, st = [], [], [], [], [], [], []
    t = 0.0
    for k in range(sc.n_stations):
        shots = [rng.uniform(0, 360)]
        if k in second_shots:
            turn = sc.second_shot_turn_deg + turn_rng.normal(0.0, _TURN_SCATTER_DEG)
            shots.append(shots[0] + turn)
        for j, tf in enumerate(shots):
            if j:  # the turn on bottom, from the last shot's toolface to this one's
                kind.append(TURN)
                t0.append(t)
                t1.append(t + sc.turn_s)
                md0.append(traj.md_m[k])
                md1.append(traj.md_m[k])
                tf0.append(shots[j - 1])
                st.append(k)
                t += sc.turn_s
            kind.append(STATIC)
            t0.append(t)
            t1.append(t + sc.station_s)
            md0.append(traj.md_m[k])
            md1.append(traj.md_m[k])
            tf0.append(tf)
            st.append(k)
            t += sc.station_s
        if k < sc.n_stations - 1:
            slide = k in impact_stretches or rng.uniform() < sc.slide_fraction
            kind.append(SLIDE if slide else ROTARY)
            t0.append(t)
            t1.append(t + sc.drill_s)
            md0.append(traj.md_m[k])
            md1.append(traj.md_m[k + 1])
            tf0.append(rng.uniform(0, 360))
            st.append(k)
            t += sc.drill_s
    return Segments(
        np.array(kind),
        np.array(t0),
        np.array(t1),
        np.array(md0),
        np.array(md1),
        np.array(tf0),
        np.array(st),
    )


def impact_times_s(sc: Scenario, segs: Segments) -> list[float]:
    """Each jar impact's time: its fraction of the drilling stretch after its station."""
    drill_index = {int(segs.station[i]): i for i in np.flatnonzero(np.isin(segs.kind, DRILLING))}
    return [
        float(segs.t0[drill_index[i.after_station]] + i.fraction * sc.drill_s) for i in sc.impacts
    ]


@dataclass(frozen=True)
class SampleClock:
    """The run's sample times: the base grid ``i * step_s`` below ``t_end_s`` less the burst
    windows, and each burst's own grid."""

    step_s: float
    t_end_s: float
    windows: list[tuple[float, float]]
    bursts: list[FloatArray]

    @classmethod
    def of(cls, sc: Scenario, t_end_s: float, impact_times: list[float]) -> SampleClock:
        windows = [(ti - sc.burst_window_s, ti + sc.burst_window_s) for ti in impact_times]
        bursts = [np.arange(lo, hi, 1.0 / sc.burst_rate_hz) for lo, hi in windows]
        return cls(1.0 / sc.rate_hz, t_end_s, windows, bursts)

    @property
    def n_base(self) -> int:
        """The base grid's length, as ``np.arange(0.0, t_end_s, step_s)`` makes it."""
        return max(0, math.ceil(self.t_end_s / self.step_s))

    def between(self, t_a: float, t_b: float) -> FloatArray:
        """The sample times in ``[t_a, t_b)``, in order."""
        i0 = max(0, math.floor(max(t_a, 0.0) / self.step_s) - 1)
        i1 = self.n_base if math.isinf(t_b) else min(self.n_base, math.ceil(t_b / self.step_s) + 1)
        base = np.arange(i0, i1) * self.step_s  # what arange(0, t_end, step) holds at i0..i1
        keep = (base >= t_a) & (base < t_b)
        for lo, hi in self.windows:
            keep &= (base < lo) | (base >= hi)
        bursts = [b[(b >= t_a) & (b < t_b)] for b in self.bursts]
        return np.sort(np.concatenate([base[keep], *bursts]))


@dataclass(frozen=True)
class Timeline:
    """Samples' times and where they fall: the segment, the segment's kind, depth."""

    segs: Segments
    impact_times: list[float]
    t: FloatArray
    seg: NDArray[np.int_]  # the segment each sample falls in
    kind: NDArray[np.int_]
    tau_s: FloatArray  # time since the segment began
    md_m: FloatArray

    @property
    def moving(self) -> NDArray[np.bool_]:
        """Drilling: pumps on, vibrating (not a turn on bottom between two shots)."""
        return np.asarray(np.isin(self.kind, DRILLING))

    def at_station(self, k: int) -> NDArray[np.bool_]:
        return np.asarray((self.kind == STATIC) & (self.segs.station[self.seg] == k))

    def stations_here(self) -> list[int]:
        """The stations whose static samples are among these."""
        return [int(k) for k in np.unique(self.segs.station[self.seg[self.kind == STATIC]])]


def timeline_at(segs: Segments, impact_times: list[float], t: FloatArray) -> Timeline:
    seg = np.clip(np.searchsorted(segs.t0, t, side="right") - 1, 0, len(segs.t0) - 1)
    tau = t - segs.t0[seg]
    frac = tau / (segs.t1[seg] - segs.t0[seg])
    md = segs.md0[seg] + frac * (segs.md1[seg] - segs.md0[seg])
    return Timeline(segs, impact_times, t, seg, segs.kind[seg], tau, md)


@dataclass(frozen=True)
class ThermalHistory:
    """The tool's true temperature on a 1 s grid over the run: the formation's at its depth,
    less the circulation's cooling while drilling, through a first-order thermal lag."""

    grid_s: FloatArray
    temp_c: FloatArray

    @classmethod
    def of(cls, sc: Scenario, segs: Segments, traj: Trajectory) -> ThermalHistory:
        grid = np.arange(0.0, segs.t_end_s + _THERMAL_STEP_S, _THERMAL_STEP_S)
        seg = np.clip(np.searchsorted(segs.t0, grid, side="right") - 1, 0, len(segs.t0) - 1)
        frac = np.clip((grid - segs.t0[seg]) / (segs.t1[seg] - segs.t0[seg]), 0, 1)
        md = segs.md0[seg] + frac * (segs.md1[seg] - segs.md0[seg])
        formation = sc.surface_temp_c + sc.gradient_c_per_m * np.interp(md, traj.md_m, traj.tvd_m)
        target = formation - sc.circulation_cooling_c * np.isin(segs.kind[seg], DRILLING)
        a = np.exp(-_THERMAL_STEP_S / sc.thermal_tau_s)
        start = target[0]
        from scipy.signal import lfilter  # noqa: PLC0415 - 0.6 s of import for every CLI call

        lagged = lfilter([1 - a], [1, -a], target - start) + start
        return cls(grid, np.asarray(lagged, dtype=np.float64))

    def at(self, t: FloatArray) -> FloatArray:
        return np.interp(t, self.grid_s, self.temp_c)


@dataclass(frozen=True)
class DriftCurve:
    """Bias (g | nT) and relative SF deviations as a random walk at knots ``drift_knot_s``
    apart, joined by a cubic spline: drift that wanders over hours but is smooth over a station,
    as temperature history and ageing are."""

    knots_s: FloatArray
    walk: FloatArray  # (2, knots, 6): bias then SF, at each knot

    @staticmethod
    def knots(sc: Scenario, t_end_s: float) -> FloatArray:
        return np.arange(0.0, t_end_s + sc.drift_knot_s, sc.drift_knot_s)

    @staticmethod
    def step_scale(sc: Scenario, knots_s: FloatArray) -> float:
        """The standard normal steps' scale: each walk's variance ends at 1 at the last knot."""
        return float(np.sqrt(sc.drift_knot_s / knots_s[-1]))

    @classmethod
    def of(cls, sc: Scenario, knots_s: FloatArray, steps: FloatArray) -> DriftCurve:
        """From the walk's steps ``(2, knots - 1, 6)``, scaled as :meth:`step_scale` says."""
        totals = np.array(
            [
                [sc.drift_accel_bias_g] * 3 + [sc.drift_mag_bias_nt] * 3,
                [sc.drift_accel_sf] * 3 + [sc.drift_mag_sf] * 3,
            ]
        )
        walk = np.concatenate([np.zeros((2, 1, 6)), np.cumsum(steps, axis=1)], axis=1)
        walk *= totals[:, None, :]
        return cls(knots_s, walk)

    @functools.cached_property
    def _spline(self) -> Callable[[FloatArray], FloatArray] | None:
        if self.knots_s.size < 3:
            return None
        from scipy.interpolate import CubicSpline  # noqa: PLC0415 - 0.6 s of import for every CLI call

        return CubicSpline(self.knots_s, self.walk, axis=1)

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Bias and SF deviations at ``t``, ``(N, 6)`` each."""
        if self._spline is None:
            curve = np.stack(
                [
                    np.column_stack([np.interp(t, self.knots_s, w[:, j]) for j in range(6)])
                    for w in self.walk
                ]
            )
        else:
            curve = self._spline(t)
        return curve[0], curve[1]
