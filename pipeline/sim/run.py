"""A simulated downhole run: raw samples of the whole run and the truth beside them.

The run alternates static survey stations (pumps off, tool still) with drilling stretches
(pumps on, rotating or sliding, vibration); near vertical a station may be shot twice, the tool
turned on bottom between (``Scenario.second_shot_below_deg``). Temperature follows the
formation with a thermal lag and cools while circulating; every bias and scale factor
random-walks; jar impacts are sampled at the burst rate, saturate the accelerometers and may
damage one sensor.

A run is planned first (:func:`plan_run`: the segments, the drift's random walk, the thermal
history, where each random sequence starts, the truth), small whatever its length; its samples
then come a stretch of time at a time (:meth:`RunPlan.chunks`), every value computed per
sample, so that a run made in chunks is the whole run's, byte for byte, and a live player
holds one chunk at a time. :func:`simulate_run` is the plan's samples in one chunk.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.core.reference import Reference
from estimators.core.samples import FLOW, OVERFLOW_BITS, POWER_GOOD, Samples
from estimators.core.sensor_model import (
    ALL_SENSORS,
    FloatArray,
    TriadCoefficients,
    coefficient_names,
)
from estimators.core.sheets import SHEETS
from estimators.errors import InputError
from pipeline.geomag import reference_for_site
from pipeline.sim.draws import Draws, DrawStarts, draw_starts
from pipeline.sim.forward_model import (
    axis_readings,
    earth_field_ned_nt,
    earth_vectors_in_tool,
    full_bias,
    full_scale_factor,
    sensor_volts,
    tilted,
    tool_to_ned,
)
from pipeline.sim.interference import drillstring_truth, with_drillstring
from pipeline.sim.scenario import FaultKind, ImpactSpec, Scenario
from pipeline.sim.timeline import (
    ROTARY,
    SLIDE,
    STATIC,
    TURN,
    DriftCurve,
    SampleClock,
    Segments,
    ThermalHistory,
    Timeline,
    impact_times_s,
    segments,
    timeline_at,
)
from pipeline.sim.tool import SimulatedTool, draw_tool
from pipeline.sim.trajectory import Trajectory, build_trajectory

_COUNT_CHUNK_S = 600.0  # the plan counts the run's samples 10 min of tool time at a time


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
class RunTruth:
    """What the tool really did over a run, without its samples (``truth.json``)."""

    scenario: Scenario
    tool: SimulatedTool
    reference: Reference
    trajectory: Trajectory
    stations: list[StationTruth]
    impacts: list[ImpactTruth]
    fault_time_s: float | None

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
                    "sensor_md_m": s.md_m,
                    "bit_depth_m": s.md_m + self.scenario.sensor_offset_m,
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
        } | self._drillstring_truth()

    def _drillstring_truth(self) -> dict[str, Any]:
        if not self.scenario.bha:
            return {}
        H = np.array([s.H for s in self.stations])
        k = [s.station for s in self.stations]
        return {"drillstring": drillstring_truth(self.scenario.bha, H, k)}


@dataclass
class SimulatedRun(RunTruth):
    """A whole run: its truth and every raw sample."""

    samples: Samples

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


def _toolface_deg(sc: Scenario, tl: Timeline) -> FloatArray:
    """Fixed when static; a slow wander when sliding; turning with stick-slip when rotary;
    from one shot's toolface to the next one's, smoothly, in a turn on bottom."""
    tf_deg = tl.segs.tf0[tl.seg].copy()
    tau = tl.tau_s
    turn = tl.kind == TURN
    if turn.any():
        seg = tl.seg[turn]
        ramp = 0.5 * (1.0 - np.cos(np.pi * tau[turn] / sc.turn_s))
        tf_deg[turn] += (tl.segs.tf0[seg + 1] - tl.segs.tf0[seg]) * ramp
    rot = tl.kind == ROTARY
    tf_deg[rot] += 360.0 * (sc.rpm / 60.0 * tau[rot] + 0.25 * np.sin(2 * np.pi * 0.2 * tau[rot]))
    sl = tl.kind == SLIDE
    tf_deg[sl] += 5.0 * np.sin(2 * np.pi * tau[sl] / 120.0)
    return tf_deg


@dataclass(frozen=True)
class _Surroundings:
    """What the tool sits in, per sample: gravity G (g) and the Earth's field H (nT), tool
    frame, without the drilling dynamics; and which stations an extra field disturbs."""

    G: FloatArray
    H: FloatArray
    interfered: NDArray[np.bool_]


def _surroundings(sc: Scenario, ref: Reference, traj: Trajectory, tl: Timeline) -> _Surroundings:
    assert ref.field_nt is not None
    assert ref.dip_deg is not None
    n = tl.t.size
    field_ned = np.tile(earth_field_ned_nt(ref.field_nt, ref.dip_deg), (n, 1))
    gravity_scale = np.ones(n)
    if sc.ref_noise_gravity_g or sc.ref_noise_field_nt or sc.ref_noise_dip_deg:
        # its own generator: the other random streams stay as they were without it
        ref_rng = np.random.default_rng([sc.seed, 0x2EF])
        dg, dF, ddip = ref_rng.standard_normal((3, sc.n_stations)) * np.array(
            [[sc.ref_noise_gravity_g], [sc.ref_noise_field_nt], [sc.ref_noise_dip_deg]]
        )
        for k in tl.stations_here():
            mask = tl.at_station(k)
            field_ned[mask] = earth_field_ned_nt(ref.field_nt + dF[k], ref.dip_deg + ddip[k])
            gravity_scale[mask] = 1.0 + dg[k] / sc.gravity_g
    interfered = np.zeros(len(tl.segs.kind), dtype=bool)
    for interference in sc.interference:
        for k in interference.stations:
            field_ned[tl.at_station(k)] += np.asarray(interference.field_ned_nt)
            interfered[k] = True
    inc_deg, azi_deg, _ = traj.at_md(tl.md_m)
    attitude = tool_to_ned(
        np.radians(inc_deg), np.radians(azi_deg), np.radians(_toolface_deg(sc, tl))
    )
    G, H = earth_vectors_in_tool(attitude, sc.gravity_g, field_ned)
    G *= gravity_scale[:, None]
    return _Surroundings(G, H, interfered)


def _impact_burst(
    spec: ImpactSpec, ti: float, t: FloatArray, t_prev: FloatArray, direction: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """One jar impact: its ringing acceleration ``(N, 3)`` (g) along ``direction`` and, per
    sample, its envelope at the start of the interval the sample closes (the peak the shock
    sensor reports; ``t_prev``: each sample's previous sample time)."""
    decay = spec.duration_s / 3
    after = t >= ti
    dtime = np.where(after, t - ti, 0.0)
    env = np.where(after, spec.peak_g * np.exp(-dtime / decay), 0.0)
    accel = (env * np.sin(2 * np.pi * 310.0 * dtime + 0.4))[:, None] * direction
    env_prev = np.where(
        t_prev >= ti,
        spec.peak_g * np.exp(-(t_prev - ti).clip(0) / decay),
        np.where(after, spec.peak_g, 0.0),
    )
    return accel, env_prev


def _impact_direction(drawn: FloatArray) -> FloatArray:
    return drawn / np.linalg.norm(drawn)


def _dynamics(
    sc: Scenario, tl: Timeline, t_before: float, directions: list[FloatArray], draws: Draws
) -> tuple[FloatArray, FloatArray]:
    """Vibration while drilling with the impact bursts on top (g, ``(N, 3)``) and the shock
    sensor's readings (g, ``(N,)``); ``t_before`` is the time of the sample before these (the
    first's own at the run's start)."""
    n, moving = tl.t.size, tl.moving
    accel_dyn = np.zeros((n, 3))
    accel_dyn[moving] = draws["vibration"].standard_normal((int(moving.sum()), 3)) * np.array(
        [sc.vib_lateral_g, sc.vib_lateral_g, sc.vib_axial_g]
    )
    # the shock sensor reports the peak since the previous sample: vibration peaks run ~1.4x
    # their sampled value, an impact's peak is its envelope at the start of the interval
    vibration_peak = np.linalg.norm(accel_dyn, axis=1) * 1.4
    envelope_prev = np.zeros(n)
    t_prev = np.concatenate([[t_before], tl.t[:-1]])
    for spec, ti, drawn in zip(sc.impacts, tl.impact_times, directions, strict=True):
        accel, env_prev = _impact_burst(spec, ti, tl.t, t_prev, _impact_direction(drawn))
        accel_dyn += accel
        envelope_prev = np.maximum(envelope_prev, env_prev)
    shock = np.maximum(vibration_peak, envelope_prev)
    shock += np.abs(draws["shock"].normal(0, 0.05, n))
    return accel_dyn, shock


@dataclass(frozen=True)
class _Damage:
    """The scenario's fault as it acts on the samples: which channel, from what time on."""

    kind: FaultKind
    size: float
    channel: int  # index into ALL_SENSORS
    time_s: float

    def after(self, t: FloatArray) -> NDArray[np.bool_]:
        return np.asarray(t >= self.time_s)


def _damage(sc: Scenario, impact_times: list[float]) -> _Damage | None:
    if sc.fault is None:
        return None
    time_s = impact_times[sc.fault.impact]
    channel = ALL_SENSORS.index(sc.fault.sensor)
    return _Damage(sc.fault.kind, sc.fault.size, channel, time_s)


@dataclass(frozen=True)
class _Drift:
    """Every sensor's deviation from its true bench coefficients per sample, ``(N, 6)``: bias
    (g | nT) and relative scale factor, the random walks with any bias jump or scale change."""

    bias: FloatArray
    sf: FloatArray


def _drift(curve: DriftCurve, t: FloatArray, damage: _Damage | None) -> _Drift:
    db, dsf = curve.at(t)
    if damage is not None and damage.kind == "bias_jump":
        db[damage.after(t), damage.channel] += damage.size
    if damage is not None and damage.kind == "scale_change":
        j, after = damage.channel, damage.after(t)
        dsf[after, j] = (1 + dsf[after, j]) * (1 + damage.size) - 1
    return _Drift(db, dsf)


def _sensor_outputs(
    sc: Scenario,
    tool: SimulatedTool,
    vectors: tuple[FloatArray, FloatArray],
    temp_c: FloatArray,
    drift: _Drift,
    noisy_after: NDArray[np.bool_] | None,
    draws: Draws,
    tilted_after: NDArray[np.bool_] | None = None,
) -> tuple[FloatArray, NDArray[np.uint16]]:
    """Volts ``(N, 6)`` of the six sensors sitting in ``vectors`` (G with its dynamics, H), with
    white noise on each axis, clipped at full scale, and the overflow bits of the clipped;
    ``noisy_after``, ``tilted_after``: the samples a noisy or misalignment fault acts on."""
    n = temp_c.size
    volts = np.zeros((n, 6))
    overflow = np.zeros(n, dtype=np.uint16)
    triads = (
        (0, tool.accel, vectors[0], sc.noise_accel_g, draws["accel"]),
        (3, tool.mag, vectors[1], sc.noise_mag_nt, draws["mag"]),
    )
    fault = sc.fault
    for j0, coeffs, vec, noise, rng in triads:
        sigma = np.full((n, 3), noise)
        if noisy_after is not None and fault is not None:
            j = ALL_SENSORS.index(fault.sensor)
            if j0 <= j < j0 + 3:
                sigma[noisy_after, j - j0] *= fault.size
        u = axis_readings(vec, coeffs)
        if tilted_after is not None and fault is not None and tilted_after.any():
            j = ALL_SENSORS.index(fault.sensor)
            if j0 <= j < j0 + 3:
                tilt = tilted(coeffs, j - j0, math.radians(fault.size))
                u[tilted_after] = axis_readings(vec[tilted_after], tilt)
        u += rng.standard_normal((n, 3)) * sigma
        sf_star = full_scale_factor(coeffs, temp_c, tool.T_C) * (1 + drift.sf[:, j0 : j0 + 3])
        b_star = full_bias(coeffs, temp_c, tool.T_C) + drift.bias[:, j0 : j0 + 3]
        limit = np.abs(sf_star * SHEETS[coeffs.kind].range)
        raw = sensor_volts(u, sf_star, b_star)
        volts[:, j0 : j0 + 3] = np.clip(raw, -limit, limit)
        for c, s in enumerate(coeffs.sensors):
            overflow[np.abs(raw[:, c]) >= limit[:, c]] |= OVERFLOW_BITS[s]
    return volts, overflow


def _hold(volts: FloatArray, t: FloatArray, damage: _Damage, held_v: float | None) -> float | None:
    """A stuck channel keeps the last value it had before the fault (the first sample's own if
    the run starts damaged), a dead one reads 0, in place. ``held_v``: the channel's last value
    before these samples; returns it as the next samples will need it."""
    j, after = damage.channel, damage.after(t)
    if not after.any():
        return float(volts[-1, j]) if len(volts) else held_v
    first = int(np.argmax(after))
    if first > 0:
        held_v = float(volts[first - 1, j])
    elif held_v is None:
        held_v = float(volts[0, j])
    volts[after, j] = held_v if damage.kind == "stuck" else 0.0
    return held_v


@dataclass(frozen=True)
class RunPlan:
    """A run before its samples: its truth and what every chunk of samples is computed from.

    Small whatever the run's length (per segment, per knot, per second of thermal history).
    """

    truth: RunTruth
    segs: Segments
    impact_times: list[float]
    clock: SampleClock
    thermal: ThermalHistory
    drift: DriftCurve
    damage: _Damage | None
    starts: DrawStarts

    @property
    def t_end_s(self) -> float:
        return self.segs.t_end_s

    def chunks(self, chunk_s: float = math.inf) -> Iterator[Samples]:
        """The run's samples ``chunk_s`` of tool time at a time (from t = 0; the last chunk
        takes what is left), each chunk's values those of the whole run."""
        if not chunk_s > 0:
            raise InputError(f"a chunk of {chunk_s} s: must be positive")
        draws = Draws(self.starts)
        held_v: float | None = None
        t_before: float | None = None
        t_a = -math.inf
        while t_a < self.t_end_s:
            t_b = chunk_s * (math.floor(max(t_a, 0.0) / chunk_s) + 1)
            t_b = math.inf if t_b >= self.t_end_s else t_b
            t = self.clock.between(t_a, t_b)
            t_a = t_b
            if not t.size:
                continue
            samples, held_v = self._samples(
                t, t[0] if t_before is None else t_before, draws, held_v
            )
            t_before = float(t[-1])
            yield samples

    def _samples(
        self, t: FloatArray, t_before: float, draws: Draws, held_v: float | None
    ) -> tuple[Samples, float | None]:
        truth, sc, damage = self.truth, self.truth.scenario, self.damage
        tl = timeline_at(self.segs, self.impact_times, t)
        env = _surroundings(sc, truth.reference, truth.trajectory, tl)
        accel_dyn, shock = _dynamics(sc, tl, t_before, self.starts.directions, draws)
        temp_true = self.thermal.at(t)
        drift = _drift(self.drift, t, damage)
        H_tool = with_drillstring(env.H, tl.segs.station[tl.seg], sc.bha)
        noisy = damage.after(t) if damage is not None and damage.kind == "noisy" else None
        tilt = damage.after(t) if damage is not None and damage.kind == "misalignment" else None
        volts, overflow = _sensor_outputs(
            sc, truth.tool, (env.G + accel_dyn, H_tool), temp_true, drift, noisy, draws, tilt
        )
        if damage is not None and damage.kind in ("stuck", "dead"):
            held_v = _hold(volts, t, damage, held_v)
        status = np.full(t.size, POWER_GOOD, dtype=np.uint16) | overflow
        status[tl.moving] |= FLOW
        temp_measured = temp_true + draws["temp"].normal(0, sc.noise_temp_c, t.size)
        return Samples(t, volts, temp_measured, shock, status), held_v


def plan_run(sc: Scenario) -> RunPlan:
    """Plan a run (see the module docstring). Deterministic for a given scenario (seed
    included)."""
    rng = np.random.default_rng([sc.seed, 0x5EED])
    tool = draw_tool(sc.seed, sc.serial, sc.nominal_tool)
    ref = scenario_reference(sc)
    if ref.field_nt is None or ref.dip_deg is None:
        raise InputError("a simulated run needs a field reference")
    traj = build_trajectory(sc)
    segs = segments(sc, traj, rng)
    impact_times = impact_times_s(sc, segs)
    clock = SampleClock.of(sc, segs.t_end_s, impact_times)
    n, n_moving = _count_samples(clock, segs, impact_times)
    knots = DriftCurve.knots(sc, segs.t_end_s)
    scale = DriftCurve.step_scale(sc, knots)

    def walk_scale(z: FloatArray) -> FloatArray:
        return z * scale

    starts = draw_starts(rng, n, n_moving, len(sc.impacts), (2, knots.size - 1, 6), walk_scale)
    drift = DriftCurve.of(sc, knots, starts.walk_steps)
    thermal = ThermalHistory.of(sc, segs, traj)
    damage = _damage(sc, impact_times)
    impacts = [
        ImpactTruth(ti, spec.peak_g, spec.duration_s)
        for spec, ti in zip(sc.impacts, impact_times, strict=True)
    ]
    truth = RunTruth(sc, tool, ref, traj, [], impacts, None if damage is None else damage.time_s)
    plan = RunPlan(truth, segs, impact_times, clock, thermal, drift, damage, starts)
    truth.stations.extend(_station_truth(plan, int(i)) for i in np.flatnonzero(segs.kind == STATIC))
    return plan


def _count_samples(
    clock: SampleClock, segs: Segments, impact_times: list[float]
) -> tuple[int, int]:
    """The run's samples, and those while drilling, counted ``_COUNT_CHUNK_S`` at a time."""
    n = n_moving = 0
    for t_a in np.arange(0.0, segs.t_end_s, _COUNT_CHUNK_S):
        t_b = t_a + _COUNT_CHUNK_S
        t = clock.between(-math.inf if t_a == 0 else t_a, math.inf if t_b >= segs.t_end_s else t_b)
        n += t.size
        n_moving += int(timeline_at(segs, impact_times, t).moving.sum())
    return n, n_moving


def simulate_run(sc: Scenario) -> SimulatedRun:
    """Simulate a whole run. Deterministic for a given scenario (seed included)."""
    plan = plan_run(sc)
    t = plan.truth
    (samples,) = plan.chunks()
    return SimulatedRun(
        t.scenario,
        t.tool,
        t.reference,
        t.trajectory,
        t.stations,
        t.impacts,
        t.fault_time_s,
        samples,
    )


def _station_truth(plan: RunPlan, i: int) -> StationTruth:
    """Static segment ``i``'s truth, from its own samples' times (no random draw enters it)."""
    truth, segs = plan.truth, plan.segs
    sc, tool, traj = truth.scenario, truth.tool, truth.trajectory
    k = int(segs.station[i])
    t = plan.clock.between(float(segs.t0[i]), float(segs.t1[i]))
    mid = t[t.size // 2 :][:1]  # the middle sample: every value per sample, so alone as in the run
    env = _surroundings(sc, truth.reference, traj, timeline_at(segs, plan.impact_times, mid))
    drift = _drift(plan.drift, mid, plan.damage)
    d = plan.damage
    tilted_now = d is not None and d.kind == "misalignment" and bool(d.after(mid).all())
    coeffs = []
    for j0, c in ((0, tool.accel), (3, tool.mag)):
        if d is not None and tilted_now and j0 <= d.channel < j0 + 3:
            c = tilted(c, d.channel - j0, math.radians(d.size))
        sf = c.sf * (1 + drift.sf[0, j0 : j0 + 3])[:, None]
        bias = c.bias.copy()
        bias[:, 0] += drift.bias[0, j0 : j0 + 3]
        coeffs.append(TriadCoefficients(c.kind, sf, bias, c.m).to_vector())
    return StationTruth(
        station=k,
        t_start_s=float(segs.t0[i]),
        t_end_s=float(segs.t1[i]),
        md_m=float(traj.md_m[k]),
        inc_deg=float(traj.inc_deg[k]),
        azi_deg=float(traj.azi_deg[k]),
        gtf_deg=float(np.mod(segs.tf0[i], 360.0)),
        temp_c=float(plan.thermal.at(t).mean()),
        G=env.G[0],
        H=env.H[0],
        coefficients=np.concatenate(coeffs),
        interference=bool(env.interfered[k]),
    )
