"""The simulated tool's mud-pulse telemetry: what it sends while drilling, as standpipe pressure.

After each static station, once the pumps are back on and flow is detected, the tool sends a
SURVEY frame (the station's averaged readings), then a SHOCK frame, then TOOLFACE frames with a
SHOCK frame after every ``toolface_per_shock`` of them, until the next frame would not end
before the pumps go off. A depth shot twice (``Scenario.second_shot_below_deg``: the tool
turned on bottom, the pumps still off) sends both shots' SURVEY frames, in shot order, before
the SHOCK frame. The last station's survey goes out in a short pumping period after the
run. The truth (every frame's fields, nibbles and pulse times) is kept beside the pressure.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from estimators.core.samples import OVERFLOW_BITS
from estimators.core.sensor_model import FloatArray
from estimators.core.sheets import SEVERE_SHOCK_G
from pipeline.files.outputs import replacing_path, write_text
from pipeline.sim.firmware import (
    gravity_toolface_deg,
    inclination_deg,
    magnetic_toolface_deg,
    triad_vectors,
)
from pipeline.sim.run import SimulatedRun
from transports.mudpulse.frames import (
    SURVEY_STATUS_OVERFLOW,
    SURVEY_STATUS_SHOCK,
    encode_frame,
    parse_frame,
)
from transports.mudpulse.timing import SYNC_S, frame_duration_s, pulse_train
from transports.mudpulse.waveform import PressureSpec, PumpingPeriod, synthesize_pressure

MAG_TOOLFACE_BELOW_DEG = 5.0  # near vertical the tool reports magnetic toolface


@dataclass(frozen=True)
class MudpulsePlan:
    """When the tool talks: flow-detect delay, frame mix, margins (s)."""

    flow_delay_s: float = 20.0
    stop_margin_s: float = 5.0
    toolface_per_shock: int = 4
    tail_s: float = 200.0  # pumping after the run, for the last station's survey


@dataclass(frozen=True)
class SentFrameTruth:
    type: str
    seq: int
    station: int | None
    values: dict[str, Any]  # as decoded from the nibbles: physical units, quantised
    nibbles: str
    t_first_s: float
    time_s: float


@dataclass
class MudpulseRun:
    rate_hz: float
    t_start_s: float
    pressure_psi: FloatArray
    edges_s: FloatArray
    frames: list[SentFrameTruth]
    pumping: list[PumpingPeriod]
    spec: PressureSpec

    def truth_mapping(self) -> dict[str, Any]:
        return {
            "format": "mwd-sim-mudpulse/1",
            "spec": asdict(self.spec),
            "pumping": [[p.t_on_s, p.t_off_s] for p in self.pumping],
            "frames": [asdict(f) for f in self.frames],
        }


class _Tool:
    """What the tool computes from its own samples when it builds a frame."""

    def __init__(self, run: SimulatedRun) -> None:
        self.run = run
        s = run.samples
        self.t = s.t_s
        self.shock = s.shock_g
        over = np.zeros(len(s), dtype=bool)
        for bit in OVERFLOW_BITS.values():
            over |= (s.status & bit) != 0
        self.overflow = over
        above = s.shock_g > SEVERE_SHOCK_G
        self.rising = np.flatnonzero(above & ~np.concatenate([[False], above[:-1]]))
        self.v_mean, self.temp_mean = run.station_means()
        self.last_survey_t = 0.0
        self.last_shock_t = 0.0
        self.seq = {"survey": 0, "toolface": 0, "shock": 0}

    def _between(self, t0: float, t1: float) -> slice:
        return slice(int(np.searchsorted(self.t, t0)), int(np.searchsorted(self.t, t1)))

    def survey(self, k: int) -> dict[str, float]:
        st = self.run.stations[k]
        status = 0
        if np.any(self.shock[self._between(self.last_survey_t, st.t_start_s)] > SEVERE_SHOCK_G):
            status |= SURVEY_STATUS_SHOCK
        if np.any(self.overflow[self._between(st.t_start_s, st.t_end_s)]):
            status |= SURVEY_STATUS_OVERFLOW
        self.last_survey_t = st.t_end_s
        names = ("v_a", "v_b", "v_c", "v_x", "v_y", "v_z")
        values = {n: float(self.v_mean[k, j]) for j, n in enumerate(names)}
        return {**values, "temp_c": float(self.temp_mean[k]), "status": status}

    def toolface(self, t_s: float) -> dict[str, float] | None:
        sel = self._between(t_s - 0.3, t_s)
        if sel.stop - sel.start < 1:
            return None
        s, tool = self.run.samples, self.run.tool
        temp = s.temp_c[sel]
        G = triad_vectors(tool.accel, s.v[sel, :3], temp, tool.T_C).mean(axis=0, keepdims=True)
        H = triad_vectors(tool.mag, s.v[sel, 3:], temp, tool.T_C).mean(axis=0, keepdims=True)
        if inclination_deg(G)[0] < MAG_TOOLFACE_BELOW_DEG:
            return {"tf_deg": float(magnetic_toolface_deg(H)[0]), "tf_kind": 1}
        return {"tf_deg": float(gravity_toolface_deg(G)[0]), "tf_kind": 0}

    def shock_frame(self, t_s: float) -> dict[str, float]:
        sel = self._between(self.last_shock_t, t_s)
        peak = float(self.shock[sel].max()) if sel.stop > sel.start else 0.0
        count = int(np.count_nonzero((self.rising >= sel.start) & (self.rising < sel.stop)))
        self.last_shock_t = t_s
        return {"peak_g": peak, "count": min(count, 255)}

    def frame(self, kind: str, values: dict[str, float]) -> np.ndarray:
        seq = self.seq[kind]
        self.seq[kind] = (seq + 1) % 16
        return encode_frame(kind, seq, values)


def _periods(
    run: SimulatedRun, spec: PressureSpec, plan: MudpulsePlan
) -> list[tuple[PumpingPeriod, list[int]]]:
    """Each pumping period and the stations (shots) whose surveys go out in it: those since
    the last period (the shots of one depth: no pumping between them)."""
    st = run.stations
    out: list[tuple[PumpingPeriod, list[int]]] = []
    shots: list[int] = []
    for k in range(len(st)):
        shots.append(k)
        if k + 1 < len(st) and st[k + 1].station == st[k].station:
            continue
        t_off = (
            st[k + 1].t_start_s - spec.ramp_down_s
            if k + 1 < len(st)
            else st[k].t_end_s + plan.tail_s
        )
        out.append((PumpingPeriod(st[k].t_end_s, t_off), shots))
        shots = []
    return out


def simulate_mudpulse(
    run: SimulatedRun, spec: PressureSpec | None = None, plan: MudpulsePlan | None = None
) -> MudpulseRun:
    """The pressure a surface transducer would record over the run, and the frames in it."""
    spec = spec or PressureSpec()
    plan = plan or MudpulsePlan()
    tool = _Tool(run)
    periods_and_shots = _periods(run, spec, plan)
    periods = [per for per, _ in periods_and_shots]
    edges: list[FloatArray] = []
    truth: list[SentFrameTruth] = []
    for per, shots in periods_and_shots:
        t_open = per.t_on_s + spec.ramp_up_s + plan.flow_delay_s
        stop = per.t_off_s - plan.stop_margin_s
        t = t_open
        frames: list[np.ndarray] = []
        kinds: list[tuple[str, int | None]] = []
        n_tf = 0
        while True:
            if len(frames) < len(shots):
                kind, values = "survey", tool.survey(shots[len(frames)])
            elif kinds[-1][0] == "survey" or n_tf == plan.toolface_per_shock:
                kind, values, n_tf = "shock", tool.shock_frame(t), 0
            else:
                tf = tool.toolface(t)
                if tf is None:  # no samples: the tail after the run
                    break
                kind, values, n_tf = "toolface", tf, n_tf + 1
            nib = encode_frame(kind, tool.seq[kind], values)
            if t + frame_duration_s(nib) > stop:
                break
            frames.append(tool.frame(kind, values))
            kinds.append((kind, shots[len(frames) - 1] if kind == "survey" else None))
            t += frame_duration_s(nib)
        if not frames:
            continue
        times, sent = pulse_train(frames, t_open)
        edges.append(times)
        for (kind, station), s in zip(kinds, sent, strict=True):
            parsed = parse_frame(s.nibbles)
            keep = {k2: v for k2, v in parsed.items() if k2 not in ("valid", "error", "nibbles")}
            truth.append(
                SentFrameTruth(
                    kind,
                    int(parsed["seq"]),
                    station,
                    keep,
                    str(parsed["nibbles"]),
                    s.t_first_s,
                    s.time_s,
                )
            )
    all_edges = np.concatenate(edges) if edges else np.zeros(0)
    rng = np.random.default_rng([run.scenario.seed, 0x4D50])
    t_end = periods[-1].t_off_s + spec.ramp_down_s + 2 * SYNC_S
    _, p = synthesize_pressure(all_edges, periods, t_end, spec, rng)
    return MudpulseRun(spec.rate_hz, 0.0, p, all_edges, truth, periods, spec)


def write_mudpulse(run: SimulatedRun, folder: Path) -> list[Path]:
    """``mudpulse.npz`` (pressure_psi, rate_hz, t_start_s, edges_s) and
    ``mudpulse_truth.json`` (every frame sent: fields, nibbles, pulse times)."""
    mp = simulate_mudpulse(run)
    npz, truth = folder / "mudpulse.npz", folder / "mudpulse_truth.json"
    with replacing_path(npz) as tmp:
        np.savez_compressed(
            tmp,
            pressure_psi=mp.pressure_psi.astype(np.float32),
            rate_hz=mp.rate_hz,
            t_start_s=mp.t_start_s,
            edges_s=mp.edges_s,
            tool=str(run.tool.serial),
        )
    write_text(truth, json.dumps(mp.truth_mapping(), indent=1) + "\n")
    return [npz, truth]
