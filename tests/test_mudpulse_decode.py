"""Mud-pulse decoding of a simulated hour of standpipe pressure (issue 4 acceptance).

Every frame of an hour decodes with its CRC correct at the noise levels of mudpulse.md (the
defaults draw pulse height, ripple and baseline within the spec's ranges; the worst cases hold
the smallest pulse against the largest ripple at 1, 2 and 3 Hz). With pulses dropped or
shifted, the damaged frames come out invalid, the others intact, and only intact SURVEY frames
become stations.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from estimators.core.survey import compute_surveys
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.mudpulse import MudpulseRun, SentFrameTruth, simulate_mudpulse
from pipeline.sim.run import SimulatedRun
from transports.base import RawFrame
from transports.decode import decoder_for
from transports.mudpulse import MudpulseDecoder, decode_pressure
from transports.mudpulse.frames import frame_json
from transports.mudpulse.timing import SLOT_TOLERANCE_S
from transports.mudpulse.waveform import PressureSpec, synthesize_pressure

HOUR = Scenario(seed=7, n_stations=11)  # 10 x 360 s + 60 s of run, then the last survey
EDGE_TOLERANCE_S = 0.05  # half the slot tolerance: what an edge may be off by


@pytest.fixture(scope="module")
def hour() -> SimulatedRun:
    return simulate_run(HOUR)


@pytest.fixture(scope="module")
def decoded_hour(hour: SimulatedRun) -> tuple[MudpulseRun, list[dict[str, Any]]]:
    """The hour's pressure at the spec's ranges, and what the decoder makes of it."""
    mp = simulate_mudpulse(hour)
    return mp, decode_pressure(mp.pressure_psi, mp.rate_hz, mp.t_start_s)


def _match(
    sent: list[SentFrameTruth], got: list[dict[str, Any]]
) -> tuple[list[tuple[SentFrameTruth, dict[str, Any]]], list[dict[str, Any]]]:
    """Pairs (sent, decoded) with the same nibbles and last pulse, and decoded frames left over."""
    left = list(got)
    pairs = []
    for s in sent:
        for f in left:
            if f["nibbles"] == s.nibbles and abs(f["time_s"] - s.time_s) < EDGE_TOLERANCE_S:
                pairs.append((s, f))
                left.remove(f)
                break
    return pairs, left


SPECS = {
    "spec ranges": PressureSpec(),
    "50 psi vs 20 psi at 1 Hz": PressureSpec().worst_case(1.0),
    "50 psi vs 20 psi at 2 Hz": PressureSpec().worst_case(2.0),
    "50 psi vs 20 psi at 3 Hz": PressureSpec().worst_case(3.0),
}


@pytest.mark.parametrize("name", list(SPECS))
def test_every_frame_of_a_simulated_hour_decodes_with_its_crc_correct(
    hour: SimulatedRun, decoded_hour: tuple[MudpulseRun, list[dict[str, Any]]], name: str
) -> None:
    if name == "spec ranges":
        mp, got = decoded_hour
    else:
        mp = simulate_mudpulse(hour, SPECS[name])
        got = decode_pressure(mp.pressure_psi, mp.rate_hz, mp.t_start_s)
    assert mp.pressure_psi.size / mp.rate_hz >= 3600.0
    kinds = {f.type for f in mp.frames}
    assert kinds == {"survey", "toolface", "shock"}
    pairs, extra = _match(mp.frames, got)
    assert len(pairs) == len(mp.frames), f"{len(mp.frames) - len(pairs)} frames lost"
    assert extra == []  # nothing invented, nothing invalid
    assert all(f["valid"] and f["error"] is None for _, f in pairs)
    # the decoded fields are the sent ones exactly (the CRC covers them)
    for s, f in pairs:
        assert {k: f[k] for k in s.values} == s.values
    edge_err = max(
        max(abs(f["time_s"] - s.time_s), abs(f["t_first_s"] - s.t_first_s)) for s, f in pairs
    )
    assert edge_err < EDGE_TOLERANCE_S < SLOT_TOLERANCE_S


def test_decoding_does_not_depend_on_how_the_pressure_is_split(hour: SimulatedRun) -> None:
    mp = simulate_mudpulse(dataclasses.replace(hour, stations=hour.stations[:3]))
    whole = decode_pressure(mp.pressure_psi, mp.rate_hz)
    dec = MudpulseDecoder(mp.rate_hz)
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.integers(0, mp.pressure_psi.size, 40))
    parts: list[dict[str, Any]] = []
    for block in np.split(mp.pressure_psi, cuts):
        parts += dec.push(block)
    assert parts + dec.flush() == whole


HOW = ("drop", "shift 0.125", "shift -0.125", "shift 0.25", "shift -0.25", "shift 0.5")


def _damage(
    mp: MudpulseRun, rng: np.random.Generator
) -> tuple[np.ndarray, list[tuple[SentFrameTruth, str]], set[int]]:
    """Drop or shift one pulse in every third frame: the edges, what was done to which frame,
    and the frames next to one that may lose their sync with it.

    Shifts of 0.125 s put an interval between slots (timing error); 0.25 s or 0.5 s move it
    to another slot (a wrong nibble: the CRC must catch it); a 0.5 s shift goes the way that
    keeps the neighbouring sync inside its window. Drops merge two intervals; the frame's last
    pulse also opens the next frame's sync, so dropping it may cost that frame too (not when
    the last nibble is 0: 1 s + 6 s is still a sync).
    """
    edges = mp.edges_s.copy()
    done: list[tuple[SentFrameTruth, str]] = []
    at_risk: set[int] = set()
    drop = np.zeros(edges.size, dtype=bool)
    for k, s in enumerate(mp.frames):
        if k % 3 != 1:
            continue
        idx = np.flatnonzero(np.isin(edges, [s.t_first_s, s.time_s]))
        first, last = int(idx[0]), int(idx[-1])
        i = int(rng.integers(first, last + 1))  # any pulse of the frame, first and last too
        how = HOW[len(done) % len(HOW)]
        if how == "drop":
            drop[i] = True
            if i == last and k + 1 < len(mp.frames):
                at_risk.add(id(mp.frames[k + 1]))
        else:
            shift = float(how.split()[1])
            edges[i] += -shift if shift == 0.5 and i == last else shift
        done.append((s, how))
    return np.sort(edges[~drop]), done, at_risk


def test_dropped_or_shifted_pulses_make_invalid_frames_that_never_reach_the_surveys(
    hour: SimulatedRun,
) -> None:
    mp = simulate_mudpulse(hour)
    edges, damaged, at_risk = _damage(mp, np.random.default_rng(11))
    assert {how for _, how in damaged} == set(HOW)
    rng = np.random.default_rng([HOUR.seed, 0x4D50])
    t_end = mp.pressure_psi.size / mp.rate_hz
    _, p = synthesize_pressure(edges, mp.pumping, t_end, mp.spec, rng)
    got = decode_pressure(p, mp.rate_hz)

    bad = {id(s) for s, _ in damaged}
    intact = [s for s in mp.frames if id(s) not in bad | at_risk]
    pairs, rest = _match(intact, got)
    assert len(pairs) == len(intact), "a frame away from the damage was lost"
    assert all(f["valid"] for _, f in pairs)
    # a frame whose sync pulse was dropped may still be decoded whole: then it is the real one
    risky = [s for s in mp.frames if id(s) in at_risk - bad]
    survived, rest = _match(risky, [f for f in rest if f["valid"]])
    rest = [f for f in got if not f["valid"]]
    assert len(pairs) + len(survived) + len(rest) == len(got), "a damaged frame passed as valid"
    for s, how in damaged:
        over = [
            f for f in rest if f["t_first_s"] <= s.time_s + 0.1 and f["time_s"] >= s.t_first_s - 0.1
        ]
        assert over, f"{s.type} seq {s.seq} ({how}) left no invalid frame"
    errors = {f["error"] for f in rest}
    assert errors <= {"crc", "timing", "truncated", "type"}
    assert {"crc", "timing"} <= errors

    # through the pipeline's stage: only surveys that arrived whole become stations
    stage = decoder_for("mudpulse/survey", "rig1/4242", t0_s=0.0)
    assert stage is not None
    raws = [
        RawFrame(f["time_s"], f"mudpulse/{f['type']}", frame_json(f), stream="rig1/4242")
        for f in got
    ]
    out = stage.decode(raws)
    whole = sorted(
        (s for s, _ in [*pairs, *survived] if s.type == "survey"), key=lambda s: s.time_s
    )
    assert [st.seq for st in out.stations] == [s.seq for s in whole]
    for st, s in zip(out.stations, whole, strict=True):
        assert st.temp_c == s.values["temp_c"]
        assert st.v.tolist() == [s.values[k] for k in ("v_a", "v_b", "v_c", "v_x", "v_y", "v_z")]
    assert len(out.problems) == len(rest)
    assert {pr.what for pr in out.problems} <= {"crc", "timing", "truncated", "type"}
    lost_surveys = [s for s, _ in damaged if s.type == "survey"]
    assert lost_surveys, "the damage should hit at least one survey"
    assert not {s.station for s in lost_surveys} & {s.station for s in whole}
    assert len(out.events) == sum(s.type != "survey" for s, _ in [*pairs, *survived])


def test_survey_frames_give_the_stations_surveys_to_quantisation(
    hour: SimulatedRun, decoded_hour: tuple[MudpulseRun, list[dict[str, Any]]]
) -> None:
    _, got = decoded_hour
    stage = decoder_for("mudpulse/survey", "rig1/4242", t0_s=0.0)
    assert stage is not None
    raws = [
        RawFrame(f["time_s"], f"mudpulse/{f['type']}", frame_json(f), stream="rig1/4242")
        for f in got
    ]
    stations = stage.decode(raws).stations
    assert len(stations) == len(hour.stations)
    cal = hour.tool.calibration()
    v = np.array([s.v for s in stations])
    temp = np.array([s.temp_c for s in stations])
    ours = compute_surveys(cal.gravity(v[:, :3], temp), cal.field(v[:, 3:], temp))
    v0, temp0 = hour.station_means()
    ref = compute_surveys(cal.gravity(v0[:, :3], temp0), cal.field(v0[:, 3:], temp0))
    # half steps of 0.4 mV and 0.16 mV are ~70 ug and ~1 nT: 1e-4 rad of inclination, and
    # 1e-4 / sin(inc) rad of azimuth (near vertical the azimuth is that much more sensitive)
    np.testing.assert_allclose(ours.inc_deg, ref.inc_deg, atol=np.degrees(2e-4))
    azi_tol = np.degrees(2e-4 / np.sin(np.radians(ref.inc_deg)) + 1e-4)
    assert np.all(np.abs(ours.azi_deg - ref.azi_deg) <= azi_tol)
    # the survey window: the pumps-off stretch the decoder saw, within seconds of the truth
    mids = np.array([s.t_mid_s for s in stations])
    true_mids = np.array([s.t_mid_s for s in hour.stations])
    assert np.all(np.abs(mids[1:] - true_mids[1:]) < 3.0)  # station 0 starts the record
    assert all(s.t_start_s < s.t_end_s for s in stations)
