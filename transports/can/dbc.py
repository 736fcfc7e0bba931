"""The tool's CAN database (``mwd.dbc``, read by cantools) as numpy bit operations.

cantools decodes one frame at a time; a replay decodes hundreds of thousands. This module takes
the layout of every signal from cantools (start bit, length, byte order, sign, scale, offset,
range) and decodes or encodes whole columns of frames at once. No frame layout number appears
in code: everything comes from the DBC file, of which the package ships a copy
(``transports/can/data/mwd.dbc``, tested equal to ``docs/mwd.dbc``).

For a frame of up to 8 bytes read as one 64-bit word, a signal of ``n`` bits is

.. math::

    raw = (w \\gg s) \\,\\&\\, (2^n - 1), \\qquad
    raw_{signed} = raw - 2^n [raw \\ge 2^{n-1}], \\qquad
    value = raw \\cdot scale + offset

with ``w`` the little-endian word and ``s`` the start bit for Intel signals, and ``w`` the
big-endian word and ``s = 63 - lsb`` (``lsb`` the least significant bit counted from the first
byte's most significant bit) for Motorola signals. The DBC range ``[minimum, maximum]`` is
checked on ``raw`` against ``ceil((minimum - offset) / scale)`` .. ``floor((maximum - offset) /
scale)``, so a value on the range's edge is never lost to rounding.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache, cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import cantools
import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.errors import InputError

_ScaleOffset = tuple[NDArray[np.float64], NDArray[np.float64]]
_RANGE_EPS = 1e-6  # in raw counts: DBC ranges are printed decimals of raw * scale


@dataclass(frozen=True)
class SignalLayout:
    """Where one signal sits in its frame and how its counts become a physical value."""

    name: str
    length: int
    shift: int  # right shift of the 64-bit word that brings the signal's lsb to bit 0
    little_endian: bool
    signed: bool
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    unit: str

    @property
    def mask(self) -> np.uint64:
        return np.uint64((1 << self.length) - 1)

    def raw(self, word_le: NDArray[np.uint64], word_be: NDArray[np.uint64]) -> NDArray[np.int64]:
        """Signal counts of every frame, sign-extended."""
        w = word_le if self.little_endian else word_be
        raw = ((w >> np.uint64(self.shift)) & self.mask).astype(np.int64)
        if self.signed:
            raw -= (raw >> (self.length - 1)) << self.length
        return raw

    def physical(self, raw: NDArray[np.int64]) -> NDArray[np.float64]:
        out = raw * self.scale
        if self.offset:
            out += self.offset
        return np.asarray(out, dtype=np.float64)

    def in_range(self, raw: NDArray[np.int64]) -> NDArray[np.bool_]:
        return np.asarray((raw >= self.raw_min) & (raw <= self.raw_max))

    def to_raw(self, value: ArrayLike, clip: bool = False) -> NDArray[np.int64]:
        """Counts for physical values (rounded to the nearest count); ``clip`` to the range."""
        raw = np.rint((np.asarray(value, dtype=np.float64) - self.offset) / self.scale)
        if clip:
            raw = np.clip(raw, self.raw_min, self.raw_max)
        return raw.astype(np.int64)


@dataclass(frozen=True)
class MessageLayout:
    name: str
    frame_id: int
    extended: bool
    length: int
    signals: tuple[SignalLayout, ...]
    comment: str = ""

    def signal(self, name: str) -> SignalLayout:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(f"{self.name} has no signal {name}")

    def row(self, name: str) -> int:
        """Row of a signal in the matrices of ``raw_matrix``."""
        return self._rows[name]

    @cached_property
    def _rows(self) -> dict[str, int]:
        return {s.name: k for k, s in enumerate(self.signals)}

    @cached_property
    def _columns(self) -> tuple[Any, ...]:
        sig = self.signals
        little = np.array([s.little_endian for s in sig], dtype=bool)[:, None]
        return (
            np.array([s.shift for s in sig], dtype=np.uint64)[:, None],
            np.array([(1 << s.length) - 1 for s in sig], dtype=np.uint64)[:, None],
            little,
            # sign extension as (raw ^ half) - half, half = 2^(n-1) for signed signals, else 0
            np.array([1 << (s.length - 1) if s.signed else 0 for s in sig], dtype=np.int64)[
                :, None
            ],
            any((s.raw_min, s.raw_max) != _type_bounds(s) for s in sig),
            np.array([s.raw_min for s in sig], dtype=np.int64)[:, None],
            np.array([s.raw_max for s in sig], dtype=np.int64)[:, None],
            bool(little.all()),
        )

    def _scale_offset(self, columns: tuple[int, ...]) -> _ScaleOffset:
        """Scales and offsets of the signals ``columns`` (made once per set of columns)."""
        cache = self._scales
        got = cache.get(columns)
        if got is None:
            got = cache[columns] = (
                np.array([self.signals[c].scale for c in columns]),
                np.array([self.signals[c].offset for c in columns]),
            )
        return got

    @cached_property
    def _scales(self) -> dict[tuple[int, ...], _ScaleOffset]:
        return {}

    def raw_matrix(
        self, word_le: NDArray[np.uint64], word_be: NDArray[np.uint64] | None = None
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Counts of every signal ``(n_signals, N)``, sign-extended, and which are in range.

        ``word_be`` (the big-endian words) is only needed, and only made, for Motorola signals.
        """
        shift, mask, little, half, narrow, lo, hi, all_little = self._columns
        if all_little:
            w = word_le[None, :]
        else:
            w = np.where(little, word_le, word_le.byteswap() if word_be is None else word_be)
        raw = ((w >> shift) & mask).astype(np.int64)
        raw ^= half
        raw -= half
        if narrow:
            ok = raw >= lo
            ok &= raw <= hi
        else:
            ok = np.ones(raw.shape, dtype=bool)
        return raw, ok

    def physical_rows(
        self, raw_t: NDArray[np.int64], columns: tuple[int, ...]
    ) -> NDArray[np.float64]:
        """Physical values of ``raw_t`` ``(N, k)``: counts of the signals ``columns``, per frame."""
        scale, offset = self._scale_offset(columns)
        out = raw_t * scale
        if offset.any():
            out += offset
        return np.asarray(out, dtype=np.float64)

    def physical_matrix(
        self, raw: NDArray[np.int64], rows: tuple[int, ...] | None = None
    ) -> NDArray[np.float64]:
        """Physical values of ``raw`` (the signals' rows, or the ``rows`` picked from them)."""
        every = tuple(range(len(self.signals)))
        scale, offset = self._scale_offset(every if rows is None else rows)
        return np.asarray(raw * scale[:, None] + offset[:, None], dtype=np.float64)

    def encode(self, values: Mapping[str, ArrayLike], clip: bool = False) -> NDArray[np.uint8]:
        """Frames ``(N, length)`` from physical values per signal (missing signals are 0)."""
        n = max(np.size(v) for v in values.values())
        word_le = np.zeros(n, dtype=np.uint64)
        word_be = np.zeros(n, dtype=np.uint64)
        for s in self.signals:
            if s.name not in values:
                continue
            raw = np.broadcast_to(s.to_raw(values[s.name], clip), (n,)).astype(np.uint64)
            bits = (raw & s.mask) << np.uint64(s.shift)
            if s.little_endian:
                word_le |= bits
            else:
                word_be |= bits
        out = word_le.astype("<u8").view(np.uint8).reshape(n, 8)
        out |= word_be.astype(">u8").view(np.uint8).reshape(n, 8)
        return np.ascontiguousarray(out[:, : self.length])


def _type_bounds(s: SignalLayout) -> tuple[int, int]:
    if s.signed:
        return -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1
    return 0, (1 << s.length) - 1


def words_le(data: NDArray[np.uint8]) -> NDArray[np.uint64]:
    """The first 8 bytes of every frame as a little-endian 64-bit word."""
    first8 = np.ascontiguousarray(data[:, :8])
    return first8.view("<u8").reshape(-1).astype(np.uint64, copy=False)


def words(data: NDArray[np.uint8]) -> tuple[NDArray[np.uint64], NDArray[np.uint64]]:
    """The first 8 bytes of every frame as little- and big-endian 64-bit words."""
    le = words_le(data)
    return le, le.byteswap()


def _raw_bounds(sig: cantools.database.can.Signal) -> tuple[int, int]:
    lo_type = -(1 << (sig.length - 1)) if sig.is_signed else 0
    hi_type = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
    lo, hi = sig.minimum, sig.maximum
    if lo is None or hi is None or (lo == 0 and hi == 0):  # DBC for "no range given"
        return lo_type, hi_type
    a = (float(lo) - float(sig.offset)) / float(sig.scale)
    b = (float(hi) - float(sig.offset)) / float(sig.scale)
    a, b = min(a, b), max(a, b)
    return max(lo_type, math.ceil(a - _RANGE_EPS)), min(hi_type, math.floor(b + _RANGE_EPS))


def _signal_layout(msg_name: str, sig: cantools.database.can.Signal, where: str) -> SignalLayout:
    if sig.is_float or sig.length > 63 or sig.length < 1:
        raise InputError(f"{msg_name}.{sig.name}: only integer signals of 1-63 bits", where=where)
    little = sig.byte_order == "little_endian"
    if little:
        shift = sig.start
    else:  # DBC start bit of a Motorola signal is its msb, in the "sawtooth" numbering
        msb = 8 * (sig.start // 8) + (7 - sig.start % 8)
        shift = 63 - (msb + sig.length - 1)
    if shift < 0 or shift + sig.length > 64:
        raise InputError(f"{msg_name}.{sig.name}: outside the first 8 bytes", where=where)
    raw_min, raw_max = _raw_bounds(sig)
    return SignalLayout(
        sig.name,
        sig.length,
        shift,
        little,
        bool(sig.is_signed),
        float(sig.scale),
        float(sig.offset),
        raw_min,
        raw_max,
        sig.unit or "",
    )


@dataclass(frozen=True)
class CanDatabase:
    """Every message of a DBC file, by name and by id."""

    path: str
    messages: Mapping[str, MessageLayout]

    def by_id(self, frame_id: int, extended: bool = False) -> MessageLayout | None:
        for m in self.messages.values():
            if m.frame_id == frame_id and m.extended == extended:
                return m
        return None

    def __getitem__(self, name: str) -> MessageLayout:
        try:
            return self.messages[name]
        except KeyError:
            raise InputError(f"the CAN database has no message {name}", where=self.path) from None

    @classmethod
    def load(cls, path: str | Path) -> CanDatabase:
        where = str(path)
        try:
            db = cantools.database.load_file(where, database_format="dbc")
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:  # type: ignore[attr-defined]
            raise InputError(f"cannot read the CAN database: {exc}", where=where) from None
        if not isinstance(db, cantools.database.can.Database):
            raise InputError("not a CAN database", where=where)
        messages = {}
        for m in db.messages:
            if m.is_multiplexed():
                raise InputError(f"{m.name}: multiplexed messages are not supported", where=where)
            if m.length > 8:
                raise InputError(f"{m.name}: frames over 8 bytes are not supported", where=where)
            messages[m.name] = MessageLayout(
                m.name,
                int(m.frame_id),
                bool(m.is_extended_frame),
                int(m.length),
                tuple(_signal_layout(m.name, s, where) for s in m.signals),
                m.comment or "",
            )
        return cls(where, messages)


def packaged_dbc_path() -> Path:
    """The copy of ``docs/mwd.dbc`` shipped inside the package."""
    return Path(str(resources.files("transports.can") / "data" / "mwd.dbc"))


@cache
def mwd_database() -> CanDatabase:
    """The tool's database (can.md), loaded once."""
    return CanDatabase.load(packaged_dbc_path())


def voltage_ranges() -> dict[str, tuple[float, float]]:
    """The physical range of every voltage signal of the tool's database, by signal name
    (``V_A`` ... ``V_Z``): what its ADC can report at all, in volts."""
    return {
        s.name: (s.raw_min * s.scale + s.offset, s.raw_max * s.scale + s.offset)
        for m in mwd_database().messages.values()
        for s in m.signals
        if s.unit == "V"
    }
