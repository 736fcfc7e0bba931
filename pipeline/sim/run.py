"""A simulated downhole run: raw samples of the whole run and the truth beside them.

The run alternates static survey stations (pumps off, tool still) with drilling stretches
(pumps on, rotating or sliding, vibration). Temperature follows the formation with a thermal
lag and cools while circulating; every bias and scale factor random-walks; jar impacts are
sampled at the burst rate, saturate the accelerometers and may damage one sensor.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.reference import Reference
from estimators.core.samples import FLOW, OVERFLOW_BITS, POWER_GOOD, Samples
from estimators.core.sensor_model import (
    ALL_SENSORS,
    SENSORS,
    SIGN,
    FloatArray,
    TriadCoefficients,
    TriadKind,
    axes_to_volts,
    coefficient_names,
    vector_to_axes,
)
from estimators.core.sheets import SHEETS
from estimators.errors import InputError
from pipeline.geomag import reference_for_site
from pipeline.sim.scenario import Scenario
from pipeline.sim.tool import SimulatedTool, draw_tool
from pipeline.sim.trajectory import Trajectory, build_trajectory

STATIC, ROTARY, SLIDE = 0, 1, 2
_THERMAL_STEP_S = 1.0


@dataclass(frozen=True)
class StationTruth:
    """What the tool really did at one static station."""

    station: int
    t_start_s: float
    t_end_s: float
    md_m: float
    inc_deg: float
    azi_deg: float
    gtf_deg: float
    temp_c: float
    G: FloatArray
    H: FloatArray
    coefficients: FloatArray  # 60: accel then mag, coefficient_names order, drift and fault applied
    interference: bool

    @property
    def t_mid_s(self) -> float:
        return 0.5 * (self.t_start_s + self.t_end_s)


@dataclass(frozen=True)
class ImpactTruth:
    time_s: float
    peak_g: float
    duration_s: float


@dataclass
class SimulatedRun:
    scenario: Scenario
    tool: SimulatedTool
    reference: Reference
    trajectory: Trajectory
    samples: Samples
    stations: list[StationTruth]
    impacts: list[ImpactTruth]
    fault_time_s: float | None

    def station_mask(self, k: int) -> NDArray[np.bool_]:
        st = self.stations[k]
        t = self.samples.t_s
        return np.asarray((t >= st.t_start_s) & (t < st.t_end_s))

    def station_means(self) -> tuple[FloatArray, FloatArray]:
        """Mean voltages ``(K, 6)`` and mean measured temperature ``(K,)`` of every station."""
        v = np.array(
            [self.samples.v[self.station_mask(k)].mean(axis=0) for k in range(len(self.stations))]
        )
        temp = np.array(
            [self.samples.temp_c[self.station_mask(k)].mean() for k in range(len(self.stations))]
        )
        return v, temp

    def truth_mapping(self) -> dict[str, Any]:
        names = [f"accel.{n}" for n in coefficient_names("accel")] + [
            f"mag.{n}" for n in coefficient_names("mag")
        ]
        fault = None
        if self.scenario.fault is not None:
            fault = {**self.scenario.to_mapping()["fault"], "time_s": self.fault_time_s}
        return {
            "format": "mwd-sim-truth/1",
            "serial": str(self.tool.serial),
            "scenario": self.scenario.to_mapping(),
            "reference": self.reference.to_mapping(),
            "calibration_t0": self.tool.calibration().to_mapping(),
            "coefficient_names": names,
            "stations": [
                {
                    "station": s.station,
                    "t_start_s": s.t_start_s,
                    "t_end_s": s.t_end_s,
                    "time_s": s.t_mid_s,
                    "md_m": s.md_m,
                    "inc_deg": s.inc_deg,
                    "azi_deg": s.azi_deg,
                    "gtf_deg": s.gtf_deg,
                    "temp_c": s.temp_c,
                    "G": s.G.tolist(),
                    "H": s.H.tolist(),
                    "interference": s.interference,
                    "coefficients": s.coefficients.tolist(),
                }
                for s in self.stations
            ],
            "impacts": [
                {"time_s": i.time_s, "peak_g": i.peak_g, "duration_s": i.duration_s}
                for i in self.impacts
            ],
            "fault": fault,
        }


def scenario_reference(sc: Scenario) -> Reference:
    ref = reference_for_site(
        sc.site_lat_deg,
        sc.site_lon_deg,
        sc.site_alt_m,
        dt.date.fromisoformat(sc.date),
        gravity_g=sc.gravity_g,
    )
    return Reference(
        sc.gravity_g,
        ref.field_nt if sc.field_nt is None else sc.field_nt,
        ref.dip_deg if sc.dip_deg is None else sc.dip_deg,
        ref.declination_deg if sc.declination_deg is None else sc.declination_deg,
        ref.source if sc.field_nt is None else "scenario",
    )


@dataclass(frozen=True)
class _Segments:
    kind: NDArray[np.int_]
    t0: FloatArray
    t1: FloatArray
    md0: FloatArray
    md1: FloatArray
    tf0: FloatArray
    station: NDArray[np.int_]  # station index of a static segment, else the one before


def _segments(sc: Scenario, traj: Trajectory, rng: np.random.Generator) -> _Segments:
    impact_stretches = {i.after_station for i in sc.impacts}
    kind, t0, t1, md0, md1, tf0, st = [], [], [], [], [], [], []
    t = 0.0
    for k in range(sc.n_stations):
        kind.append(STATIC)
        t0.append(t)
        t1.append(t + sc.station_s)
        md0.append(traj.md_m[k])
        md1.append(traj.md_m[k])
        tf0.append(rng.uniform(0, 360))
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
    return _Segments(
        np.array(kind),
        np.array(t0),
        np.array(t1),
        np.array(md0),
        np.array(md1),
        np.array(tf0),
        np.array(st),
    )


def _sample_times(sc: Scenario, t_end: float, impact_times: list[float]) -> FloatArray:
    base = np.arange(0.0, t_end, 1.0 / sc.rate_hz)
    keep = np.ones(base.size, dtype=bool)
    bursts = []
    for ti in impact_times:
        lo, hi = ti - sc.burst_window_s, ti + sc.burst_window_s
        keep &= (base < lo) | (base >= hi)
        bursts.append(np.arange(lo, hi, 1.0 / sc.burst_rate_hz))
    return np.sort(np.concatenate([base[keep], *bursts]))


def _random_walks(
    sc: Scenario, t_end: float, t: FloatArray, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Bias (g | nT) and relative SF deviations per sample, ``(N, 6)`` each.

    A random walk at knots ``sc.drift_knot_s`` apart, joined by a cubic spline: drift that
    wanders over hours but is smooth over a station, as temperature history and ageing are.
    """
    knot_s = sc.drift_knot_s
    knots = np.arange(0.0, t_end + knot_s, knot_s)
    totals = np.array(
        [
            [sc.drift_accel_bias_g] * 3 + [sc.drift_mag_bias_nt] * 3,
            [sc.drift_accel_sf] * 3 + [sc.drift_mag_sf] * 3,
        ]
    )
    steps = rng.standard_normal((2, knots.size - 1, 6)) * np.sqrt(knot_s / knots[-1])
    walk = np.concatenate([np.zeros((2, 1, 6)), np.cumsum(steps, axis=1)], axis=1)
    walk *= totals[:, None, :]
    if knots.size < 3:
        curve = np.stack(
            [np.column_stack([np.interp(t, knots, w[:, j]) for j in range(6)]) for w in walk]
        )
    else:
        from scipy.interpolate import CubicSpline  # noqa: PLC0415 - 0.6 s of import for every CLI call

        curve = CubicSpline(knots, walk, axis=1)(t)
    return curve[0], curve[1]


def _temperature(
    sc: Scenario, t_end: float, segs: _Segments, traj: Trajectory, t: FloatArray
) -> FloatArray:
    grid = np.arange(0.0, t_end + _THERMAL_STEP_S, _THERMAL_STEP_S)
    seg = np.clip(np.searchsorted(segs.t0, grid, side="right") - 1, 0, len(segs.t0) - 1)
    frac = np.clip((grid - segs.t0[seg]) / (segs.t1[seg] - segs.t0[seg]), 0, 1)
    md = segs.md0[seg] + frac * (segs.md1[seg] - segs.md0[seg])
    formation = sc.surface_temp_c + sc.gradient_c_per_m * np.interp(md, traj.md_m, traj.tvd_m)
    target = formation - sc.circulation_cooling_c * (segs.kind[seg] != STATIC)
    a = np.exp(-_THERMAL_STEP_S / sc.thermal_tau_s)
    start = target[0]
    from scipy.signal import lfilter  # noqa: PLC0415 - 0.6 s of import for every CLI call

    lagged = lfilter([1 - a], [1, -a], target - start) + start
    return np.interp(t, grid, np.asarray(lagged, dtype=np.float64))


def simulate_run(sc: Scenario) -> SimulatedRun:
    """Simulate a whole run. Deterministic for a given scenario (seed included)."""
    rng = np.random.default_rng([sc.seed, 0x5EED])
    tool = draw_tool(sc.seed, sc.serial, sc.nominal_tool)
    ref = scenario_reference(sc)
    if ref.field_nt is None or ref.dip_deg is None:
        raise InputError("a simulated run needs a field reference")
    traj = build_trajectory(sc)
    segs = _segments(sc, traj, rng)
    t_end = float(segs.t1[-1])
    drill_index = {int(segs.station[i]): i for i in range(len(segs.kind)) if segs.kind[i] != STATIC}
    impact_times = [
        float(segs.t0[drill_index[i.after_station]] + i.fraction * sc.drill_s) for i in sc.impacts
    ]
    t = _sample_times(sc, t_end, impact_times)
    n = t.size
    seg = np.clip(np.searchsorted(segs.t0, t, side="right") - 1, 0, len(segs.t0) - 1)
    kind = segs.kind[seg]
    tau = t - segs.t0[seg]
    frac = tau / (segs.t1[seg] - segs.t0[seg])
    md = segs.md0[seg] + frac * (segs.md1[seg] - segs.md0[seg])
    inc_deg, azi_deg, _ = traj.at_md(md)

    # toolface: fixed when static; slow wander when sliding; turning with stick-slip when rotary
    tf_deg = segs.tf0[seg].copy()
    rot = kind == ROTARY
    tf_deg[rot] += 360.0 * (sc.rpm / 60.0 * tau[rot] + 0.25 * np.sin(2 * np.pi * 0.2 * tau[rot]))
    sl = kind == SLIDE
    tf_deg[sl] += 5.0 * np.sin(2 * np.pi * tau[sl] / 120.0)

    field_ned = np.tile(earth_field_ned(ref.field_nt, ref.dip_deg), (n, 1))
    gravity_scale = np.ones(n)
    if sc.ref_noise_gravity_g or sc.ref_noise_field_nt or sc.ref_noise_dip_deg:
        # its own generator: the other random streams stay as they were without it
        ref_rng = np.random.default_rng([sc.seed, 0x2EF])
        dg, dF, ddip = ref_rng.standard_normal((3, sc.n_stations)) * np.array(
            [[sc.ref_noise_gravity_g], [sc.ref_noise_field_nt], [sc.ref_noise_dip_deg]]
        )
        for k in range(sc.n_stations):
            mask = (kind == STATIC) & (segs.station[seg] == k)
            field_ned[mask] = earth_field_ned(ref.field_nt + dF[k], ref.dip_deg + ddip[k])
            gravity_scale[mask] = 1.0 + dg[k] / sc.gravity_g
    interfered = np.zeros(len(segs.kind), dtype=bool)
    for interference in sc.interference:
        for k in interference.stations:
            mask = (kind == STATIC) & (segs.station[seg] == k)
            field_ned[mask] += np.asarray(interference.field_ned_nt)
            interfered[k] = True
    G, H = tool_vectors(
        np.radians(inc_deg), np.radians(azi_deg), np.radians(tf_deg), sc.gravity_g, field_ned
    )
    G *= gravity_scale[:, None]

    # dynamics: vibration while drilling, the impact bursts on top
    moving = kind != STATIC
    accel_dyn = np.zeros((n, 3))
    accel_dyn[moving] = rng.standard_normal((int(moving.sum()), 3)) * np.array(
        [sc.vib_lateral_g, sc.vib_lateral_g, sc.vib_axial_g]
    )
    # the shock sensor reports the peak since the previous sample: vibration peaks run ~1.4x
    # their sampled value, an impact's peak is its envelope at the start of the interval
    vibration_peak = np.linalg.norm(accel_dyn, axis=1) * 1.4
    envelope_prev = np.zeros(n)
    impacts = []
    for spec, ti in zip(sc.impacts, impact_times, strict=True):
        decay = spec.duration_s / 3
        after = t >= ti
        dtime = np.where(after, t - ti, 0.0)
        env = np.where(after, spec.peak_g * np.exp(-dtime / decay), 0.0)
        direction = np.array([0.3, -0.2, 1.0]) + rng.normal(0, 0.1, 3)
        direction /= np.linalg.norm(direction)
        accel_dyn += (env * np.sin(2 * np.pi * 310.0 * dtime + 0.4))[:, None] * direction
        t_prev = np.concatenate([[t[0]], t[:-1]])
        env_prev = np.where(
            t_prev >= ti,
            spec.peak_g * np.exp(-(t_prev - ti).clip(0) / decay),
            np.where(after, spec.peak_g, 0.0),
        )
        envelope_prev = np.maximum(envelope_prev, env_prev)
        impacts.append(ImpactTruth(ti, spec.peak_g, spec.duration_s))
    shock = np.maximum(vibration_peak, envelope_prev)
    shock += np.abs(rng.normal(0, 0.05, n))

    temp_true = _temperature(sc, t_end, segs, traj, t)
    db, dsf = _random_walks(sc, t_end, t, rng)

    fault = sc.fault
    fault_time = impact_times[fault.impact] if fault is not None else None
    fault_idx = ALL_SENSORS.index(fault.sensor) if fault is not None else -1
    after_fault = t >= fault_time if fault_time is not None else np.zeros(n, dtype=bool)
    if fault is not None and fault.kind == "bias_jump":
        db[after_fault, fault_idx] += fault.size
    if fault is not None and fault.kind == "scale_change":
        dsf[after_fault, fault_idx] = (1 + dsf[after_fault, fault_idx]) * (1 + fault.size) - 1

    volts = np.zeros((n, 6))
    status = np.full(n, POWER_GOOD, dtype=np.uint16)
    status[moving] |= FLOW
    triads: tuple[tuple[TriadKind, TriadCoefficients, FloatArray], ...] = (
        ("accel", tool.accel, G + accel_dyn),
        ("mag", tool.mag, H),
    )
    for j0, (tkind, coeffs, vec) in zip((0, 3), triads, strict=True):
        sheet = SHEETS[tkind]
        noise = {"accel": sc.noise_accel_g, "mag": sc.noise_mag_nt}[tkind]
        sigma = np.full((n, 3), noise)
        if fault is not None and fault.kind == "noisy" and j0 <= fault_idx < j0 + 3:
            sigma[after_fault, fault_idx - j0] *= fault.size
        u = vector_to_axes(vec, coeffs.m, SIGN[tkind]) + rng.standard_normal((n, 3)) * sigma
        sf_star = coeffs.sf_star(temp_true, tool.T_C) * (1 + dsf[:, j0 : j0 + 3])
        b_star = coeffs.bias_star(temp_true, tool.T_C) + db[:, j0 : j0 + 3]
        limit = sf_star * sheet.range
        raw = axes_to_volts(u, sf_star, b_star)
        clipped = np.abs(raw) >= np.abs(limit)
        volts[:, j0 : j0 + 3] = np.clip(raw, -np.abs(limit), np.abs(limit))
        for c, s in enumerate(SENSORS[tkind]):
            status[clipped[:, c]] |= OVERFLOW_BITS[s]
    if fault is not None and fault.kind in ("stuck", "dead"):
        first = int(np.argmax(after_fault))
        volts[after_fault, fault_idx] = (
            volts[max(first - 1, 0), fault_idx] if (fault.kind == "stuck") else 0.0
        )

    samples = Samples(t, volts, temp_true + rng.normal(0, sc.noise_temp_c, n), shock, status)
    stations = _station_truth(sc, tool, segs, traj, t, G, H, temp_true, db, dsf, interfered)
    return SimulatedRun(sc, tool, ref, traj, samples, stations, impacts, fault_time)


def _station_truth(
    sc: Scenario,
    tool: SimulatedTool,
    segs: _Segments,
    traj: Trajectory,
    t: FloatArray,
    G: FloatArray,
    H: FloatArray,
    temp: FloatArray,
    db: FloatArray,
    dsf: FloatArray,
    interfered: NDArray[np.bool_],
) -> list[StationTruth]:
    out = []
    for i in np.flatnonzero(segs.kind == STATIC):
        k = int(segs.station[i])
        mask = (t >= segs.t0[i]) & (t < segs.t1[i])
        mid = int(np.flatnonzero(mask)[mask.sum() // 2])
        coeffs = []
        for j0, c in ((0, tool.accel), (3, tool.mag)):
            sf = c.sf * (1 + dsf[mid, j0 : j0 + 3])[:, None]
            bias = c.bias.copy()
            bias[:, 0] += db[mid, j0 : j0 + 3]
            coeffs.append(TriadCoefficients(c.kind, sf, bias, c.m).to_vector())
        out.append(
            StationTruth(
                station=k,
                t_start_s=float(segs.t0[i]),
                t_end_s=float(segs.t1[i]),
                md_m=float(traj.md_m[k]),
                inc_deg=float(traj.inc_deg[k]),
                azi_deg=float(traj.azi_deg[k]),
                gtf_deg=float(np.mod(segs.tf0[i], 360.0)),
                temp_c=float(temp[mask].mean()),
                G=G[mid],
                H=H[mid],
                coefficients=np.concatenate(coeffs),
                interference=bool(interfered[k]),
            )
        )
    return out
