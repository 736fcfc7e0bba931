"""The runtime's decoder of the rig's WITS feed (channel ``wits``): record 01 -> depth readings.

Every raw frame is one line as received. Record 01 (general time-based) gives a
:class:`transports.decode.DepthReading`: bit depth and hole depth as the feed sends them
(metres unless the run says feet: the pipeline converts), timed by the record's date and time
(items 05 and 06, taken as UTC: the pipeline applies ``--wits-utc-offset``) or, where the record
has neither, by the arrival of its ``!!``. Other records are counted and left alone. A line the
parser cannot use, or a record 01 whose bit depth, date or time does not read, is a problem
naming its line (``FrameProblem.index``), and never a reading.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence

from transports.base import RawFrame
from transports.decode import Decoded, DepthReading, FrameProblem
from transports.wits import items
from transports.wits.level0 import Level0Parser, WitsRecord, encode

CHANNEL = "wits"


class WitsDepthDecoder:
    """One WITS feed's lines to depth readings (times in seconds since the run's first message)."""

    def __init__(self, stream: str, *, t0_s: float) -> None:
        self.stream = stream
        self.t0_s = t0_s
        self.parser = Level0Parser()
        self._t_last = t0_s

    def decode(self, frames: Sequence[RawFrame]) -> Decoded:
        out = Decoded(depths=[])
        for f in frames:
            self._t_last = f.t_s
            for text in f.data.decode("ascii", errors="replace").splitlines() or [""]:
                records, problems = self.parser.push(text, f.t_s)
                for p in problems:
                    self._problem(out, p.line, f"wits_{p.what}", p.detail, p.t_s)
                for rec in records:
                    self._record(out, rec)
        out.counters["wits_lines"] = len(frames)
        return out

    def flush(self) -> Decoded:
        out = Decoded(depths=[])
        for p in self.parser.finish(self._t_last):
            self._problem(out, p.line, f"wits_{p.what}", p.detail, p.t_s)
        return out

    def _problem(self, out: Decoded, line: int, what: str, detail: str, t_s: float) -> None:
        out.problems.append(FrameProblem(t_s - self.t0_s, what, f"line {line}: {detail}", line))
        out.counters[what] = out.counters.get(what, 0) + 1

    def _record(self, out: Decoded, rec: WitsRecord) -> None:
        out.counters[f"wits_record[{rec.number:02d}]"] = (
            out.counters.get(f"wits_record[{rec.number:02d}]", 0) + 1
        )
        if rec.number != items.TIME_BASED:
            return
        try:
            reading = depth_reading(rec)
        except ValueError as exc:
            self._problem(out, rec.last_line, "wits_value", f"record 01: {exc}: dropped", rec.t_s)
            return
        t_s = reading.t_s - self.t0_s
        assert out.depths is not None
        out.depths.append(
            DepthReading(t_s, reading.bit_depth, reading.hole_depth, rec.last_line, reading.clock)
        )


def depth_record(t_utc_s: float, bit_depth_m: float, hole_depth_m: float) -> bytes:
    """Record 01 as a rig's depth system sends it: date and time (UTC, whole seconds), bit and
    hole depth (m, two decimals)."""
    when = dt.datetime.fromtimestamp(round(t_utc_s), tz=dt.UTC)
    return encode(
        items.TIME_BASED,
        {
            items.DATE: when.strftime("%y%m%d"),
            items.TIME: when.strftime("%H%M%S"),
            items.BIT_DEPTH_MEAS: f"{bit_depth_m:.2f}",
            items.HOLE_DEPTH_MEAS: f"{hole_depth_m:.2f}",
        },
    )


def depth_reading(rec: WitsRecord) -> DepthReading:
    """Record 01's depths and time; ``t_s`` the record's own date and time as Unix seconds
    (UTC), or the arrival time where it has neither. ValueError says what does not read."""
    bit = _number(rec, items.BIT_DEPTH_MEAS, "bit depth (item 08)")
    hole = (
        _number(rec, items.HOLE_DEPTH_MEAS, "hole depth (item 10)")
        if items.HOLE_DEPTH_MEAS in rec.items
        else math.nan
    )
    date, time = rec.items.get(items.DATE), rec.items.get(items.TIME)
    if date is None and time is None:
        return DepthReading(rec.t_s, bit, hole, rec.last_line, "arrival")
    if date is None or time is None:
        raise ValueError("a date without a time, or a time without a date")
    return DepthReading(record_time_s(date, time), bit, hole, rec.last_line, "record")


def record_time_s(date: str, time: str) -> float:
    """WITS date ``YYMMDD`` and time ``HHMMSS`` (UTC) as Unix seconds."""
    try:
        when = dt.datetime.strptime(f"{date.zfill(6)}{time.zfill(6)}", "%y%m%d%H%M%S")
    except ValueError:
        raise ValueError(f"date {date!r} / time {time!r} is not YYMMDD / HHMMSS") from None
    return when.replace(tzinfo=dt.UTC).timestamp()


def _number(rec: WitsRecord, item: int, name: str) -> float:
    text = rec.items.get(item)
    if text is None:
        raise ValueError(f"no {name}")
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{name} {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} {text!r} is not a number")
    return x
