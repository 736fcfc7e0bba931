"""The pipeline's mud-pulse decoding stage: frame JSON (from Zenoh or a recording) to stations.

Registered for channels ``mudpulse/...``. A valid SURVEY frame becomes a
:class:`StationReading` (``source="mudpulse"``); TOOLFACE and SHOCK frames become counted
:class:`Event` s; pressure blocks are counted (they are recorded raw, decoding them is the
decoder process's job). Anything else is a :class:`FrameProblem`: invalid frames (``what`` is
their ``error``), JSON that does not parse or lacks fields, a frame whose ``nibbles`` fail the
CRC or disagree with its fields. Nothing here raises on bad input, and an invalid frame never
becomes a station.

Station conventions: ``t_start_s, t_end_s`` are the frame's ``pumps_off_s`` (the pumps-off
stretch the decoder saw before the frame: the tool surveyed then); without it, both are the
frame's ``time_s``. ``status`` is the SURVEY STATUS nibble as mudpulse.md defines it (bit 0
shock over 100 g, 1 ADC overflow, 2 low battery), not the CAN status word.
``shock_max_g`` is the largest SHOCK PEAK since the previous survey on the stream.

Clock: a mud-pulse tool's times are its decoder's (``time_s``, ``t_first_s``, ``pumps_off_s``:
the pressure record's clock), counted from the stream's origin: the earliest time its first
valid frame speaks of (a SURVEY's pumps-off start, else its first pulse). The network never
enters them: not the publisher's stamps (a raw frame's ``t_s``, which the recording keeps and the
latency is measured from), not when the monitor joined, not the other tools on the source. So
the tool's own spacing of stations is kept exactly, its times are never negative and only grow,
and its surveys are the same, byte for byte, live over Zenoh among a hundred tools, alone from
memory, from a recording, or after a monitor restarted and took the history again (the
simulated tool's record starts at 0 with its first station: the origin is 0). Problems are
timed on arrival (the source's clock less the run's ``t0_s``), as every decoder's. Where the
rig's depth is read for a station, its time is put on the run's clock, as the depth feed's are:
each station carries ``run_offset_s``, the stream's origin on the source's clock (its first
pressure block's end, or first valid frame's time, as stamped) less the run's ``t0_s``.

Noise: a SURVEY frame's values are quantised to its fields' steps (mudpulse.md: 0.4 mV for the
accelerometers, 0.16 mV for the magnetometers), which the station carries as ``quantum_v`` for
the drift tracker's measurement noise.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from estimators.core.stations import StationReading
from transports.base import RawFrame
from transports.decode import Decoded, Event, EventKind, FrameProblem
from transports.mudpulse.frames import BY_NAME, SURVEY, nibbles_from_hex, parse_frame

PRESSURE_CHANNEL = "mudpulse/pressure"
SURVEY_VOLTS = ("v_a", "v_b", "v_c", "v_x", "v_y", "v_z")
_SCALES = {f.name: f.scale for f in SURVEY.fields}
SURVEY_QUANTUM_V = np.array([_SCALES[n] for n in SURVEY_VOLTS])  # the frame's steps, V
ERRORS = ("crc", "timing", "truncated", "type")


def _finite(v: object) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _number(doc: dict[str, Any], key: str) -> float | None:
    return _finite(doc.get(key))


class _BadFrameError(Exception):
    def __init__(self, what: str, detail: str) -> None:
        super().__init__(detail)
        self.what, self.detail = what, detail


class MudpulseStage:
    """One stream's frames in, stations, events and problems out (see the module docstring)."""

    def __init__(self, stream: str = "", *, t0_s: float) -> None:
        self.stream = stream
        self.t0_s = t0_s  # the run's first message, source clock
        self._index = -1
        self._shock_max_g = 0.0
        self.origin_s: float | None = None  # the stream's zero, decoder clock
        # source clock less decoder clock, from what came first: a pressure block (published
        # once complete) or a valid frame; only the rig's depth is read through it
        self.clock_offset_s: float | None = None

    def decode(self, frames: Sequence[RawFrame]) -> Decoded:
        out = Decoded()
        for raw in frames:
            self._index += 1
            try:
                self._one(raw, out)
            except _BadFrameError as bad:
                problem = FrameProblem(raw.t_s - self.t0_s, bad.what, bad.detail, self._index)
                out.problems.append(problem)
                _count(out, "mudpulse_problems")
        return out

    def flush(self) -> Decoded:
        return Decoded()

    def _one(self, raw: RawFrame, out: Decoded) -> None:
        if raw.channel == PRESSURE_CHANNEL:
            _count(out, "pressure_blocks")
            doc = _json(raw, "pressure block")
            p = doc.get("pressure_psi")
            if not isinstance(p, list) or _number(doc, "rate_hz") is None:
                raise _BadFrameError(
                    "json", f"{raw.channel}: pressure block without rate_hz/pressure_psi"
                )
            _count(out, "pressure_samples", len(p))
            t_start, rate = _number(doc, "t_start_s"), _number(doc, "rate_hz")
            if self.clock_offset_s is None and t_start is not None and rate:
                self.clock_offset_s = raw.t_s - (t_start + len(p) / rate)
            return
        kind = raw.channel.removeprefix("mudpulse/")
        _count(out, "mudpulse_frames")
        doc = _json(raw, f"{kind} frame")
        t = _number(doc, "time_s")
        where = f"{kind} frame seq {doc.get('seq')} at {t:.2f} s" if t is not None else kind
        if doc.get("valid") is not True or doc.get("error") is not None:
            _count(out, "mudpulse_invalid")
            err = doc.get("error")
            what = err if err in ERRORS else "invalid"
            raise _BadFrameError(what, f"{where}: invalid ({doc.get('detail') or err})")
        if doc.get("type") != kind or kind not in BY_NAME:
            raise _BadFrameError(
                "mismatch", f"{where}: type {doc.get('type')!r} on channel {raw.channel}"
            )
        if t is None:
            raise _BadFrameError("json", f"{kind} frame without a time_s")
        _check_nibbles(doc, kind, where)
        window = _pumps_off(doc, t) if kind == "survey" else None
        if self.origin_s is None:  # the first valid frame fixes the stream's zero
            first = _number(doc, "t_first_s")
            self.origin_s = min(t, window[0] if window else t, t if first is None else first)
        if self.clock_offset_s is None:
            self.clock_offset_s = raw.t_s - t
        _count(out, f"mudpulse_{kind}")
        if kind == "survey":
            out.stations.append(self._station(doc, window or (t, t), where))
        else:
            stream = self.stream or raw.stream
            out.events.append(self._event(doc, kind, where, t - self.origin_s, stream))

    def _event(self, doc: dict[str, Any], kind: str, where: str, t_s: float, stream: str) -> Event:
        """A TOOLFACE or SHOCK frame as an event at ``t_s`` on the stream's time base (a SHOCK's
        peak kept for the next survey)."""
        values = {k: doc.get(k) for k in ("seq", *(f.name for f in BY_NAME[kind].fields))}
        for k, v in values.items():
            if not (isinstance(v, int | float | str) or v is None) or isinstance(v, bool):
                raise _BadFrameError("json", f"{where}: {k} is {v!r}")
        if kind == "shock":
            peak = _number(doc, "peak_g")
            if peak is None:
                raise _BadFrameError("json", f"{where}: peak_g is {doc.get('peak_g')!r}")
            self._shock_max_g = max(self._shock_max_g, peak)
        return Event(t_s, EventKind(kind), _event_text(kind, values), stream, values)

    def _station(
        self, doc: dict[str, Any], window: tuple[float, float], where: str
    ) -> StationReading:
        v = [_number(doc, k) for k in SURVEY_VOLTS]
        temp = _number(doc, "temp_c")
        status, seq = doc.get("status"), doc.get("seq")
        if any(x is None for x in v) or temp is None:
            raise _BadFrameError("json", f"{where}: missing or non-numeric voltages or temperature")
        if not isinstance(status, int) or isinstance(status, bool) or not 0 <= status <= 15:
            raise _BadFrameError("json", f"{where}: status {status!r} is not a nibble")
        if not isinstance(seq, int) or isinstance(seq, bool):
            raise _BadFrameError("json", f"{where}: seq {seq!r} is not an integer")
        assert self.origin_s is not None
        assert self.clock_offset_s is not None
        shock, self._shock_max_g = self._shock_max_g, 0.0
        return StationReading(
            stream=self.stream,
            t_start_s=window[0] - self.origin_s,
            t_end_s=window[1] - self.origin_s,
            v=np.array(v, dtype=np.float64),
            temp_c=temp,
            n_samples=0,
            status=status,
            shock_max_g=shock,
            source="mudpulse",
            seq=seq,
            quantum_v=SURVEY_QUANTUM_V,
            run_offset_s=self.origin_s + self.clock_offset_s - self.t0_s,
        )


def _pumps_off(doc: dict[str, Any], t: float) -> tuple[float, float] | None:
    """The pumps-off stretch a SURVEY frame names (the tool surveyed then), if it makes sense."""
    win = doc.get("pumps_off_s")
    if isinstance(win, list) and len(win) == 2:
        a, b = _finite(win[0]), _finite(win[1])
        if a is not None and b is not None and a <= b <= t:
            return a, b
    return None


def _count(out: Decoded, key: str, n: int = 1) -> None:
    out.counters[key] = out.counters.get(key, 0) + n


def _json(raw: RawFrame, what: str) -> dict[str, Any]:
    try:
        doc = json.loads(raw.data)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        raise _BadFrameError("json", f"{raw.channel}: {what} is not JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise _BadFrameError("json", f"{raw.channel}: {what} is not a JSON object")
    return doc


def _check_nibbles(doc: dict[str, Any], kind: str, where: str) -> None:
    """A frame that carries its nibbles must pass the CRC on them and agree with its fields."""
    hex_text = doc.get("nibbles")
    if hex_text is None:
        return
    nib = nibbles_from_hex(hex_text) if isinstance(hex_text, str) else None
    if not nib:
        raise _BadFrameError("json", f"{where}: nibbles {hex_text!r} are not hex")
    again = parse_frame(nib)
    if not again["valid"]:
        raise _BadFrameError("crc", f"{where}: its nibbles fail the check ({again['error']})")
    if again["type"] != kind:
        raise _BadFrameError("mismatch", f"{where}: its nibbles are a {again['type']} frame")
    for f in ("seq", *(fl.name for fl in BY_NAME[kind].fields)):
        if doc.get(f) != again[f]:
            raise _BadFrameError(
                "mismatch", f"{where}: {f} = {doc.get(f)!r} but its nibbles say {again[f]!r}"
            )


def _event_text(kind: str, values: dict[str, Any]) -> str:
    """One log line for a TOOLFACE or SHOCK frame."""
    if kind == "toolface":
        tf, tf_kind, seq = values.get("tf_deg"), values.get("tf_kind"), values.get("seq")
        return f"toolface {tf} deg ({tf_kind}), seq {seq}"
    if kind == "shock":
        return (
            f"shock peak {values.get('peak_g')} g, {values.get('count')} over 100 g, "
            f"seq {values.get('seq')}"
        )
    return f"{kind} frame, seq {values.get('seq')}"
