"""WITS Level 0 (rig.md): the parser line by line, record 01 to depths, the depth track's
checks and interpolation, record 07 out, against hand-written records and the dictionary's
item numbers (mwdstd's wits-dictionary.ts)."""

from __future__ import annotations

import math
import time

import pytest
import serial

from pipeline.runtime.depth_track import LEVEL_RECORDS, NEAR_S, STAND_M, DepthTrack
from transports.base import RawFrame
from transports.decode import DepthReading, decoder_for
from transports.testing.null_modem import null_modem
from transports.wits import (
    Level0Parser,
    SurveyValues,
    open_depth,
    open_destination,
    survey_record,
)
from transports.wits.depth_decoder import record_time_s

T0 = record_time_s("261201", "000000")  # 2026-12-01 00:00:00 UTC
ABS_M = 1e-9  # depths are copied and scaled, never computed: equal to rounding


def _record(hhmmss: str, bit: str, hole: str = "", date: str = "261201") -> list[str]:
    lines = ["&&", f"0105{date}", f"0106{hhmmss}", f"0108{bit}"]
    return [*lines, *([f"0110{hole}"] if hole else []), "!!"]


def _feed(lines: list[str], end: str = "\r\n") -> list[RawFrame]:
    return [
        RawFrame(T0 + k, "wits", (line + end).encode(), -1, "rig") for k, line in enumerate(lines)
    ]


def _decode(lines: list[str], end: str = "\r\n") -> tuple[DepthTrack, list[str]]:
    dec = decoder_for("wits", "rig", t0_s=T0)
    assert dec is not None
    track = DepthTrack()
    for out in (dec.decode(_feed(lines, end)), dec.flush()):
        assert out.depths is not None  # the rig's feed, not a tool's
        track.add(out.depths, out.problems)
    return track, [f"{p.what} {p.detail}" for p in track.problems]


@pytest.mark.parametrize("end", ["\r\n", "\n"])
def test_a_record_01_gives_bit_and_hole_depth_at_its_own_date_and_time(end: str) -> None:
    track, problems = _decode(_record("000130", "1234.56", "1240.10"), end)
    assert problems == []
    assert track.t_s == [90.0]
    assert track.bit_depth_m == [pytest.approx(1234.56, abs=ABS_M)]
    assert track.hole_depth_m == [pytest.approx(1240.10, abs=ABS_M)]


def test_garbage_cuts_and_strays_are_reported_by_line_and_lose_no_good_record() -> None:
    lines = [
        *_record("000010", "500.00"),  # lines 1-5: good
        "\x00\x7fnoise",  # 6: garbage between records
        "&&",  # 7: a record ...
        "0105261201",  # 8
        "0106000015",  # 9: ... cut short by the next one
        *_record("000020", "500.50"),  # 10-14: good
        "!!",  # 15: stray end
        "&&",  # 16
        "0106000025",  # 17
        "01x8garbled",  # 18: garbage inside a record: the record is dropped
        "0108999.00",  # 19
        "!!",  # 20
        *_record("000030", "501.00"),  # 21-25: good
        "&&",  # 26
        "0108501.20",  # 27: the feed ends inside a record
    ]
    track, problems = _decode(lines)
    assert track.t_s == [10.0, 20.0, 30.0]
    assert track.bit_depth_m == pytest.approx([500.0, 500.5, 501.0], abs=ABS_M)
    kinds = [p.split(" ", 1)[0] for p in problems]
    assert kinds == [
        "wits_garbage",
        "wits_cut",
        "wits_stray_end",
        "wits_garbage",
        "wits_garbage",
        "wits_cut",
    ]
    assert [p.index for p in track.problems] == [6, 10, 15, 18, 20, 27]
    assert "line 6:" in problems[0]
    assert "record begun on line 7 cut short" in problems[1]


def test_a_date_that_goes_backwards_and_a_jump_of_more_than_a_stand_never_become_depths() -> None:
    lines = [
        *_record("000100", "800.00"),
        *_record("000050", "800.10"),  # backwards in time
        *_record("000105", f"{800.0 + STAND_M + 0.5:.2f}"),  # more than a stand deeper
        *_record("000110", "800.30"),  # good again
    ]
    track, problems = _decode(lines)
    assert track.t_s == [60.0, 70.0]
    assert track.bit_depth_m == pytest.approx([800.0, 800.3], abs=ABS_M)
    assert [p.split(" ")[0] for p in problems] == ["wits_time_backwards", "wits_depth_jump"]
    assert [p.index for p in track.problems] == [10, 15]  # the records' "!!" lines


def test_feet_and_local_time_are_converted() -> None:
    dec = decoder_for("wits", "rig", t0_s=T0)
    assert dec is not None
    out = dec.decode(_feed(_record("030000", "1000.00", "1010.00")))  # 03:00 local = UTC+3
    assert out.depths is not None
    track = DepthTrack()
    track.add(out.depths, out.problems, utc_offset_h=3.0, feet=True)
    assert track.t_s == [pytest.approx(0.0, abs=1e-6)]
    assert track.bit_depth_m == [pytest.approx(304.8, abs=ABS_M)]
    assert track.hole_depth_m == [pytest.approx(307.848, abs=ABS_M)]


def test_a_record_without_date_and_time_is_timed_by_its_arrival() -> None:
    lines = ["&&", "0108650.00", "!!"]  # arrives at T0 + 0, 1, 2: the '!!' at T0 + 2
    track, problems = _decode(lines)
    assert problems == []
    assert track.t_s == [2.0]


def test_bit_depth_is_interpolated_within_60_s_and_never_made_up_beyond() -> None:
    track = DepthTrack()
    track.add([DepthReading(100.0, 500.0, 500.0), DepthReading(140.0, 520.0, 520.0)], [])
    assert track.bit_depth_at(110.0) == pytest.approx(505.0, abs=ABS_M)  # a quarter of the way
    assert track.bit_depth_at(140.0) == pytest.approx(520.0, abs=ABS_M)
    assert track.bit_depth_at(140.0 + NEAR_S) == pytest.approx(
        520.0, abs=ABS_M
    )  # held, not extrapolated
    assert track.bit_depth_at(140.0 + NEAR_S + 0.1) is None
    assert track.bit_depth_at(100.0 - NEAR_S - 0.1) is None
    far = DepthTrack()
    far.add([DepthReading(0.0, 500.0, 500.0), DepthReading(200.0, 520.0, 520.0)], [])
    assert far.bit_depth_at(100.0) is None  # both readings more than 60 s away
    assert far.bit_depth_at(50.0) == pytest.approx(500.0, abs=ABS_M)  # only the one before


def test_record_07_is_the_dictionary_s_items_and_parses_back() -> None:
    values = SurveyValues(T0 + 3723.4, 1234.567, 45.123, 123.456, 200.04, 15.96)
    data = survey_record(values)
    # by hand, against the dictionary (mwdstd wits-dictionary.ts): 0705 date, 0706 time,
    # 0708 Depth Svy/reading (meas), 0713 Svy Inclination, 0715 Svy Azimuth (corrected),
    # 0716 Svy Magnetic Toolface, 0717 Svy Gravity Toolface
    assert data == (
        b"&&\r\n0705261201\r\n0706010203\r\n07081234.57\r\n071345.12\r\n0715123.46\r\n"
        b"0716200.0\r\n071716.0\r\n!!\r\n"
    )
    parser = Level0Parser()
    records = []
    for line in data.decode().splitlines(keepends=True):
        got, problems = parser.push(line, 0.0)
        assert problems == []
        records += got
    assert len(records) == 1
    assert records[0].number == 7
    items = records[0].items
    assert float(items[8]) == pytest.approx(values.md_m, abs=0.005)
    assert float(items[13]) == pytest.approx(values.inc_deg, abs=0.005)
    assert float(items[15]) == pytest.approx(values.azi_true_deg, abs=0.005)
    assert record_time_s(items[5], items[6]) == round(values.t_utc_s)


def test_record_07_leaves_out_what_is_not_known() -> None:
    data = survey_record(SurveyValues(T0, math.nan, 0.02, math.nan, math.nan, math.nan))
    assert data == b"&&\r\n0705261201\r\n0706000000\r\n07130.02\r\n!!\r\n"


def test_the_serial_feed_and_the_serial_destination_through_a_null_modem() -> None:
    """``wits:serial:DEVICE:BAUD`` reads the lines another program writes on the other end of
    a serial line (pyserial on two pseudo-terminals), and ``--wits-out serial:...`` writes
    record 07 that arrives whole on the other end."""
    record = "".join(f"{line}\r\n" for line in _record("000130", "1234.56", "1240.10"))
    with null_modem() as (a, b):
        feed = open_depth(f"wits:serial:{a}:19200", clock=lambda: T0 + 90.0)
        rig = serial.serial_for_url(b, baudrate=19200, timeout=0.2)
        rig.write(record.encode())
        frames: list[RawFrame] = []
        deadline = time.monotonic() + 5.0
        while len(frames) < 6 and time.monotonic() < deadline:
            frame = feed.receive(0.1)
            if frame is not None:
                frames.append(frame)
        assert b"".join(f.data for f in frames) == record.encode()
        assert {f.t_s for f in frames} == {T0 + 90.0}  # stamped on arrival, on the given clock
        feed.close()
        out = open_destination(f"serial:{a}:19200")
        data = survey_record(SurveyValues(T0, 530.0, 12.5, 45.0, 1.0, 2.0))
        out.send(data)
        got = b""
        while len(got) < len(data) and time.monotonic() < deadline + 5.0:
            got += rig.read(256)
        out.close()
        rig.close()
    assert got == data


def test_a_bad_first_record_is_taken_out_once_the_feed_agrees_with_itself() -> None:
    """A garbled first depth would make every later record a jump: the records after it that
    agree with each other win, and the first is reported by its line, never a depth."""
    lines = [*_record("000100", "9999.00")]
    lines += [line for k in range(LEVEL_RECORDS + 1) for line in _record(f"0001{k + 1}5", "800.00")]
    track, problems = _decode(lines)
    assert track.t_s == [75.0, 85.0, 95.0, 105.0][: LEVEL_RECORDS + 1]
    assert track.bit_depth_m == pytest.approx([800.0] * (LEVEL_RECORDS + 1), abs=ABS_M)
    kinds = [p.split(" ")[0] for p in problems]
    assert kinds == ["wits_depth_jump"] * LEVEL_RECORDS + ["wits_depth_first", "wits_depth_level"]
    assert "line 5: the feed's first bit depth 9999.00 m" in problems[LEVEL_RECORDS]
    assert track.line == [p.index for p in track.problems[:LEVEL_RECORDS]] + [25]


def test_a_jump_the_feed_holds_becomes_its_depth_and_a_lone_one_does_not() -> None:
    """A re-zeroed depth system moves the bit depth once and stays: after LEVEL_RECORDS
    records that agree, the new depth is the feed's; a lone jump in between stays refused."""
    lines = [*_record("000100", "800.00"), *_record("000105", "800.10")]
    lines += _record("000110", "1500.00")  # a lone jump: refused, and the feed goes on at 800
    lines += _record("000115", "800.20")
    lines += [line for k in range(LEVEL_RECORDS) for line in _record(f"0001{k + 2}0", "650.00")]
    track, problems = _decode(lines)
    assert track.bit_depth_m == pytest.approx(
        [800.0, 800.1, 800.2] + [650.0] * LEVEL_RECORDS, abs=ABS_M
    )
    kinds = [p.split(" ")[0] for p in problems]
    assert kinds == ["wits_depth_jump"] * (1 + LEVEL_RECORDS) + ["wits_depth_level"]
    assert "after the jump from 800.20 m: taken as depths after all" in problems[-1]
