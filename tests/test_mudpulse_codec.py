"""Mud-pulse codec (mudpulse.md): CRC-8/SMBUS, fields <-> nibbles, nibbles <-> pulse times."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from transports.mudpulse.crc import crc8_smbus, nibble_crc, pack_nibbles
from transports.mudpulse.frames import (
    SURVEY,
    encode_frame,
    frame_length,
    parse_frame,
)
from transports.mudpulse.timing import (
    BAD,
    GAP,
    SYNC,
    FrameAssembler,
    classify_intervals,
    decode_pulse_times,
    pulse_train,
)


def _crc_bitwise(data: bytes) -> int:
    """Independent oracle: the textbook MSB-first shift register, poly 0x07, init 0."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def test_crc8_smbus_check_value_and_oracle() -> None:
    assert crc8_smbus(b"123456789") == 0xF4  # the catalogue check value of CRC-8/SMBUS
    rng = np.random.default_rng(0)
    for n in range(1, 40):
        data = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        assert crc8_smbus(data) == _crc_bitwise(data)


def test_nibbles_pack_first_high_and_lone_last_nibble_padded_low() -> None:
    assert pack_nibbles([0x1, 0x2, 0x3]) == bytes([0x12, 0x30])
    assert pack_nibbles([0xA, 0xB]) == bytes([0xAB])
    assert nibble_crc([0x2, 0x4, 0x5, 0x8, 0x1]) == crc8_smbus(bytes([0x24, 0x58, 0x10]))


def test_frame_lengths_match_the_spec_table() -> None:
    assert (frame_length(1), frame_length(2), frame_length(3)) == (32, 7, 8)
    assert frame_length(0) is None
    assert frame_length(9) is None
    nib = encode_frame("toolface", 5, {"tf_deg": 90.0, "tf_kind": "gravity"})
    assert nib.tolist()[:2] == [0x2, 0x5]
    assert nib.tolist()[2:5] == [0x4, 0x0, 0x0]  # 90 deg = 64 * 360/256, kind 0
    crc = nibble_crc(nib[:5])
    assert nib.tolist()[5:] == [crc >> 4, crc & 0xF]


def test_signed_fields_are_twos_complement_msb_first() -> None:
    values = {
        "v_a": -0.0004,  # raw -1 -> 0xFFFF
        "v_b": 0.4e-3 * 0x1234,
        "v_c": -13.1072,  # raw -32768 -> 0x8000
        "v_x": 0.0,
        "v_y": 0.16e-3 * 32767,
        "v_z": -0.16e-3,
        "temp_c": -20.0 + 0.05 * 0xABC,
        "status": 0b0101,
    }
    nib = encode_frame("survey", 0xE, values).tolist()
    assert nib[:2] == [0x1, 0xE]
    assert nib[2:6] == [0xF, 0xF, 0xF, 0xF]
    assert nib[6:10] == [0x1, 0x2, 0x3, 0x4]
    assert nib[10:14] == [0x8, 0x0, 0x0, 0x0]
    assert nib[18:22] == [0x7, 0xF, 0xF, 0xF]
    assert nib[26:29] == [0xA, 0xB, 0xC]
    assert nib[29] == 0b0101
    f = parse_frame(nib)
    assert f["valid"]
    assert f["error"] is None
    assert f["v_a"] == pytest.approx(-0.0004)
    assert f["v_c"] == pytest.approx(-13.1072)
    assert f["temp_c"] == pytest.approx(values["temp_c"])


def test_values_beyond_a_field_saturate() -> None:
    f = parse_frame(encode_frame("shock", 0, {"peak_g": 5000.0, "count": 300}))
    assert (f["peak_g"], f["count"]) == (1020.0, 255)


volts_a = st.floats(-13.1, 13.1)
volts_m = st.floats(-5.2, 5.2)


@given(
    seq=st.integers(0, 15),
    volts=st.tuples(volts_a, volts_a, volts_a, volts_m, volts_m, volts_m),
    temp=st.floats(-20.0, 184.0),
    status=st.integers(0, 15),
)
def test_survey_round_trip_to_the_field_resolution(
    seq: int, volts: tuple[float, ...], temp: float, status: int
) -> None:
    names = ("v_a", "v_b", "v_c", "v_x", "v_y", "v_z")
    values = dict(zip(names, volts, strict=True))
    f = parse_frame(encode_frame("survey", seq, {**values, "temp_c": temp, "status": status}))
    assert f["valid"]
    assert f["seq"] == seq
    assert f["status"] == status
    for k, v in values.items():
        step = SURVEY.fields[[x.name for x in SURVEY.fields].index(k)].scale
        assert abs(f[k] - v) <= step / 2 + 1e-12
    assert abs(f["temp_c"] - temp) <= 0.025 + 1e-9


@given(nibbles=st.lists(st.integers(0, 15), max_size=40), error=st.sampled_from([None, "timing"]))
def test_any_nibbles_parse_without_raising(nibbles: list[int], error: str | None) -> None:
    f = parse_frame(nibbles, error)
    assert f["valid"] == (f["error"] is None)
    assert f["error"] in (None, "crc", "timing", "truncated", "type")


def test_one_wrong_nibble_anywhere_fails_the_crc() -> None:
    nib = encode_frame(
        "survey",
        3,
        dict.fromkeys(("v_a", "v_b", "v_c"), 1.0)
        | {"v_x": 0.5, "v_y": -0.5, "v_z": 2.0, "temp_c": 80.0, "status": 0},
    )
    for i in range(1, nib.size):  # the type nibble changes the frame's length: see timing
        for delta in (1, 5, 15):
            bad = nib.copy()
            bad[i] = (bad[i] + delta) % 16
            assert parse_frame(bad)["error"] == "crc", (i, delta)


def test_intervals_classify_by_slot_tolerance_and_sync_window() -> None:
    dt = [1.0, 1.1, 1.1001, 1.14, 1.15, 4.75, 4.85, 4.9, 5.49, 5.5, 6.0, 7.0, 7.01, 0.5, np.nan]
    assert classify_intervals(dt).tolist() == [
        0,
        0,
        BAD,
        BAD,
        1,
        15,
        15,
        BAD,
        BAD,
        SYNC,
        SYNC,
        SYNC,
        GAP,
        BAD,
        BAD,
    ]


def _frames() -> list[np.ndarray]:
    return [
        encode_frame(
            "survey",
            1,
            {
                "v_a": 0.1,
                "v_b": -0.2,
                "v_c": -3.0,
                "v_x": 1.0,
                "v_y": -2.0,
                "v_z": 3.0,
                "temp_c": 60.0,
                "status": 2,
            },
        ),
        encode_frame("toolface", 2, {"tf_deg": 271.0, "tf_kind": 1}),
        encode_frame("shock", 3, {"peak_g": 640.0, "count": 7}),
    ]


def test_pulse_train_round_trip_with_times_of_the_last_pulse() -> None:
    times, sent = pulse_train(_frames(), 100.0)
    assert times[0] == 100.0
    assert sent[0].t_first_s == 106.0
    assert times.size == 1 + sum(f.nibbles.size + 1 for f in sent)
    got = decode_pulse_times(times)
    assert [f["type"] for f in got] == ["survey", "toolface", "shock"]
    assert all(f["valid"] for f in got)
    assert [f["time_s"] for f in got] == [s.time_s for s in sent]
    assert got[1]["tf_kind"] == "magnetic"
    assert got[2]["count"] == 7


def test_assembler_is_the_same_however_the_pulses_are_split() -> None:
    times, _ = pulse_train(_frames(), 0.0)
    whole = decode_pulse_times(times)
    asm = FrameAssembler()
    parts = []
    for chunk in np.array_split(times, 7):
        parts += asm.feed(chunk)
    assert parts + asm.flush() == whole


def test_cut_frames_are_truncated_bad_intervals_are_timing() -> None:
    times, sent = pulse_train(_frames(), 0.0)
    end_survey = 1 + sent[0].nibbles.size + 1
    cut = decode_pulse_times(times[: end_survey - 3])  # the survey's last nibbles never come
    assert [(f["type"], f["error"]) for f in cut] == [("survey", "truncated")]
    assert cut[0]["time_s"] == times[end_survey - 4]
    shifted = times.copy()
    shifted[end_survey + 3 :] += 0.125  # one interval of the TOOLFACE frame between slots
    got = decode_pulse_times(shifted)
    # the frame closes at the bad interval; its remaining nibbles, with no sync before them,
    # come out as a second invalid frame; the next frame is untouched
    assert [(f["type"], f["error"]) for f in got] == [
        ("survey", None),
        ("toolface", "timing"),
        ("unknown", "timing"),
        ("shock", None),
    ]
    silence = np.concatenate([times[:5], times[5:] + 30.0])
    assert decode_pulse_times(silence)[0]["error"] == "truncated"


def test_a_lost_sync_pulse_still_publishes_the_frame_as_invalid() -> None:
    times, sent = pulse_train(_frames(), 0.0)
    first_tf = 1 + sent[0].nibbles.size + 1  # index of the TOOLFACE frame's first pulse
    got = decode_pulse_times(np.delete(times, first_tf))
    assert [(f["type"], f["error"]) for f in got] == [
        ("survey", None),
        ("unknown", "timing"),
        ("shock", None),
    ]
    assert got[1]["n_pulses"] == sent[1].nibbles.size + 1 - 1


def test_an_opening_pulse_before_a_sync_is_not_a_frame() -> None:
    times, _ = pulse_train(_frames(), 10.0)
    got = decode_pulse_times(np.concatenate([[7.5], times]))  # 2.5 s before the opener
    assert [f["valid"] for f in got] == [True, True, True]


def test_advance_closes_a_frame_cut_by_silence_without_waiting() -> None:
    times, _ = pulse_train(_frames()[:1], 0.0)
    asm = FrameAssembler()
    assert asm.feed(times[:10]) == []
    assert asm.advance(float(times[9]) + 5.0) == []
    late = asm.advance(float(times[9]) + 7.5)
    assert [f["error"] for f in late] == ["truncated"]


def test_unknown_type_is_published_as_invalid_up_to_the_next_sync() -> None:
    times, _ = pulse_train(_frames(), 0.0)
    t = times.copy()
    t[2:] -= 0.25  # first nibble 1 -> 0: no such frame type
    got = decode_pulse_times(t)
    assert got[0]["type"] == "unknown"
    assert not got[0]["valid"]
    assert got[0]["error"] == "crc"
    assert [f["type"] for f in got[1:]] == ["toolface", "shock"]
    assert all(f["valid"] for f in got[1:])


@given(st.lists(st.one_of(st.floats(), st.floats(0.0, 600.0)), max_size=300))
def test_garbage_pulse_times_never_raise(times: list[float]) -> None:
    asm = FrameAssembler()
    frames = asm.feed(times) + asm.advance(1e7) + asm.flush()
    for f in frames:
        assert f["error"] in (None, "crc", "timing", "truncated", "type")
        assert np.isfinite(f["time_s"])


@given(
    ops=st.lists(
        st.tuples(st.integers(0, 60), st.sampled_from(["drop", "shift", "add"]), st.floats(-2, 2)),
        max_size=8,
    )
)
def test_damaged_pulse_trains_never_raise_and_stay_in_order(
    ops: list[tuple[int, str, float]],
) -> None:
    times, _ = pulse_train(_frames(), 0.0)
    t = list(times)
    for i, op, x in ops:
        i %= len(t)
        if op == "drop" and len(t) > 1:
            del t[i]
        elif op == "shift":
            t[i] += x
        else:
            t.append(t[i] + x)
    got = decode_pulse_times(t)
    assert [f["time_s"] for f in got] == sorted(f["time_s"] for f in got)
