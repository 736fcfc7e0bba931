"""Pulse-position modulation: nibbles <-> times between pulse leading edges (mudpulse.md).

A nibble ``v`` is an interval of ``1.00 s + v * 0.25 s`` between two successive leading edges;
a sync is an interval of 6.00 s (accepted 5.5-7.0 s). The pulse that closes the sync is the
frame's first pulse, so a frame of ``n`` nibbles is ``n + 1`` pulses. An interval within
+-0.10 s of no slot and outside the sync window is a timing error.

The encoder sends frames back to back: one opening pulse, then for every frame a sync interval
from the previous pulse and the frame's nibbles. The :class:`FrameAssembler` is the inverse: a
small state machine over leading-edge times that closes a frame when it is complete (CRC
checked), when a sync or a silence longer than the sync window cuts it short ("truncated"), or
when an interval fits no slot ("timing"). Two or more nibble intervals that no sync opened (the
sync pulse was lost, or they are the rest of a cut frame) are published too, as an invalid
frame of type "unknown" with error "timing"; a single one is an opening pulse, not a frame.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.core.sensor_model import FloatArray
from transports.mudpulse.frames import frame_length, parse_frame

NIBBLE_BASE_S = 1.00
NIBBLE_STEP_S = 0.25
SYNC_S = 6.00
SYNC_MIN_S, SYNC_MAX_S = 5.5, 7.0
SLOT_TOLERANCE_S = 0.10
MAX_UNKNOWN_NIBBLES = 64  # an unknown type is collected up to the next sync, at most this many

SYNC, BAD, GAP = -1, -2, -3  # interval classes besides the nibble values 0..15


def nibble_intervals(nibbles: ArrayLike) -> FloatArray:
    """The intervals that carry these nibbles, s."""
    return NIBBLE_BASE_S + NIBBLE_STEP_S * np.asarray(nibbles, dtype=np.float64)


def frame_duration_s(nibbles: ArrayLike) -> float:
    """Sync plus nibbles: from the pulse before the frame to the frame's last pulse."""
    return SYNC_S + float(nibble_intervals(nibbles).sum())


def classify_intervals(dt_s: ArrayLike) -> NDArray[np.int64]:
    """Each interval as its nibble value (0..15), ``SYNC``, ``GAP`` (longer than sync) or ``BAD``.

    ``v = round((dt - 1.00) / 0.25)`` is a nibble if ``0 <= v <= 15`` and
    ``|dt - (1.00 + 0.25 v)| <= 0.10``; NaN intervals are ``BAD``.
    """
    dt = np.clip(np.asarray(dt_s, dtype=np.float64), -1e3, 1e3)  # NaN stays NaN
    with np.errstate(invalid="ignore"):
        v = np.rint((dt - NIBBLE_BASE_S) / NIBBLE_STEP_S)
        fits = (
            (v >= 0)
            & (v <= 15)
            & (np.abs(dt - (NIBBLE_BASE_S + NIBBLE_STEP_S * v)) <= SLOT_TOLERANCE_S + 1e-9)
        )
        out = np.where(fits, np.nan_to_num(v), BAD).astype(np.int64)
        out[(dt >= SYNC_MIN_S) & (dt <= SYNC_MAX_S)] = SYNC
        out[dt > SYNC_MAX_S] = GAP
    return out


@dataclass(frozen=True)
class SentFrame:
    """Where one frame went in a pulse train: its nibbles and pulse times."""

    nibbles: NDArray[np.uint8]
    pulse_times_s: FloatArray  # first pulse (closes the sync) .. last pulse

    @property
    def t_first_s(self) -> float:
        return float(self.pulse_times_s[0])

    @property
    def time_s(self) -> float:
        """Leading edge of the frame's last pulse, as the decoder reports it."""
        return float(self.pulse_times_s[-1])


def pulse_train(frames: Sequence[ArrayLike], t_open_s: float) -> tuple[FloatArray, list[SentFrame]]:
    """Leading-edge times of frames sent back to back after an opening pulse at ``t_open_s``."""
    times = [np.array([t_open_s])]
    sent = []
    t = t_open_s
    for nib in frames:
        n = np.asarray(nib, dtype=np.uint8)
        first = t + SYNC_S
        pulses = first + np.concatenate([[0.0], np.cumsum(nibble_intervals(n))])
        sent.append(SentFrame(n, pulses))
        times.append(pulses)
        t = float(pulses[-1])
    return np.concatenate(times), sent


@dataclass
class AssemblerStats:
    pulses: int = 0
    stray_pulses: int = 0  # pulses outside any frame that do not open a sync
    frames: int = 0
    invalid: int = 0


@dataclass
class _Open:
    pulses: list[float]
    nibbles: list[int] = field(default_factory=list)
    expected: int | None = None  # total nibbles, once the type nibble is known
    synced: bool = True  # False: nibble intervals that no sync opened (a sync was lost)


class FrameAssembler:
    """Leading-edge times in (any number per call, in order), decoded frames out.

    Stateful across calls; ``advance(t_s)`` says that no pulse before ``t_s`` is still to come,
    so that a frame cut short by silence is closed without waiting for the next pulse.
    """

    def __init__(self) -> None:
        self._last: float | None = None
        self._open: _Open | None = None
        self.stats = AssemblerStats()

    def feed(self, times_s: Iterable[float]) -> list[dict[str, Any]]:
        t = np.sort(np.asarray(list(times_s), dtype=np.float64))
        t = t[np.isfinite(t)]
        if self._last is not None:
            t = t[t > self._last]  # late or repeated: not a new leading edge
        t = t[np.concatenate([[True], np.diff(t) > 0])] if t.size else t
        out: list[dict[str, Any]] = []
        if t.size == 0:
            return out
        prev = np.concatenate([[np.nan if self._last is None else self._last], t[:-1]])
        codes = classify_intervals(t - prev)
        for ti, dt, code in zip(t.tolist(), (t - prev).tolist(), codes.tolist(), strict=True):
            self.stats.pulses += 1
            self._step(ti, dt, code, out)
            self._last = ti
        return out

    def _step(self, t: float, dt: float, code: int, out: list[dict[str, Any]]) -> None:
        """One pulse, ``dt`` after the previous one, its interval classified as ``code``."""
        fr = self._open
        if fr is None:
            self._between_frames(t, code)
        elif not fr.synced:
            self._unsynced(fr, t, code, out)
        else:
            self._in_frame(fr, t, dt, code, out)

    def _between_frames(self, t: float, code: int) -> None:
        if code == SYNC:
            self._open = _Open([t])
        elif self._last is not None and code >= 0:
            # pulses that carry nibbles without a sync before them: a frame whose sync
            # pulse was lost, or the rest of a frame cut short; published as invalid
            self._open = _Open([self._last, t], [code], synced=False)
        elif self._last is not None and code == BAD:
            self.stats.stray_pulses += 1

    def _unsynced(self, fr: _Open, t: float, code: int, out: list[dict[str, Any]]) -> None:
        if code >= 0 and len(fr.nibbles) < MAX_UNKNOWN_NIBBLES:
            fr.nibbles.append(code)
            fr.pulses.append(t)
            return
        self._close_unsynced(out)
        if code == SYNC:
            self._open = _Open([t])

    def _in_frame(
        self, fr: _Open, t: float, dt: float, code: int, out: list[dict[str, Any]]
    ) -> None:
        if code >= 0:
            fr.nibbles.append(code)
            fr.pulses.append(t)
            if len(fr.nibbles) == 1:
                fr.expected = frame_length(code)
            if fr.expected is not None and len(fr.nibbles) == fr.expected:
                self._close(out, None)
            elif fr.expected is None and len(fr.nibbles) >= MAX_UNKNOWN_NIBBLES:
                self._close(out, "timing", "no sync after the longest frame")
        elif code == SYNC:
            self._close_cut(out, f"a sync {dt:.2f} s after pulse {len(fr.pulses)}")
            self._open = _Open([t])
        elif code == GAP:
            self._close_cut(out, f"silence of {dt:.2f} s after pulse {len(fr.pulses)}")
        else:
            fr.pulses.append(t)
            self._close(out, "timing", f"interval {dt:.3f} s after pulse {len(fr.pulses) - 1}")

    def _close_unsynced(self, out: list[dict[str, Any]]) -> None:
        fr = self._open
        assert fr is not None
        self._open = None
        if len(fr.nibbles) < 2:  # one interval before a sync: a legitimate opening pulse
            self.stats.stray_pulses += len(fr.nibbles)
            return
        frame: dict[str, Any] = {"type": "unknown", "seq": None, "time_s": fr.pulses[-1]}
        frame |= {"valid": False, "error": "timing", "type_nibble": None}
        frame["nibbles"] = "".join(f"{v:x}" for v in fr.nibbles)
        frame |= {"t_first_s": fr.pulses[0], "n_pulses": len(fr.pulses)}
        frame["detail"] = f"{len(fr.nibbles)} nibble intervals with no sync before them"
        self.stats.frames += 1
        self.stats.invalid += 1
        out.append(frame)

    def _close_cut(self, out: list[dict[str, Any]], why: str) -> None:
        fr = self._open
        assert fr is not None
        if not fr.synced:
            self._close_unsynced(out)
            return
        # an unknown type has no length of its own: a sync or silence is its normal end
        self._close(out, None if fr.expected is None and fr.nibbles else "truncated", why)

    def _close(self, out: list[dict[str, Any]], error: str | None, detail: str = "") -> None:
        fr = self._open
        assert fr is not None
        self._open = None
        parsed = parse_frame(fr.nibbles, error)
        frame = {k: parsed.pop(k) for k in ("type", "seq")}
        frame["time_s"] = fr.pulses[-1]
        frame |= {k: parsed.pop(k) for k in ("valid", "error")}
        frame |= parsed
        frame["t_first_s"] = fr.pulses[0]
        frame["n_pulses"] = len(fr.pulses)
        if frame["error"] is not None:
            frame["detail"] = detail or {"crc": "CRC mismatch", "type": "unknown frame type"}.get(
                frame["error"], frame["error"]
            )
        self.stats.frames += 1
        self.stats.invalid += not frame["valid"]
        out.append(frame)

    def advance(self, t_s: float) -> list[dict[str, Any]]:
        """Close a frame whose next pulse would be later than the sync window allows."""
        out: list[dict[str, Any]] = []
        if self._open is not None and self._last is not None and t_s - self._last > SYNC_MAX_S:
            self._close_cut(out, f"silence after pulse {len(self._open.pulses)}")
        return out

    def flush(self) -> list[dict[str, Any]]:
        """At the end of input: a frame still open is truncated."""
        out: list[dict[str, Any]] = []
        if self._open is not None and not self._open.synced:
            self._close_unsynced(out)
        elif self._open is not None:
            self._close(out, "truncated", "input ended")
        return out


def decode_pulse_times(times_s: ArrayLike) -> list[dict[str, Any]]:
    """Every frame in a finished list of leading-edge times."""
    asm = FrameAssembler()
    return asm.feed(np.asarray(times_s, dtype=np.float64).ravel()) + asm.flush()
