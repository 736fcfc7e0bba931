"""Mud-pulse frames: fields in physical units <-> nibbles, CRC included (mudpulse.md).

A frame is a type nibble, a SEQ nibble, the payload fields most significant nibble first (signed
ones in two's complement) and the CRC-8 in two nibbles. Each field is ``raw * scale + offset``
in physical units; encoding rounds to the nearest step and saturates at the field's range.

Decoded frames are plain JSON-ready dicts: ``type``, ``seq``, ``valid``, ``error`` (None, "crc",
"timing", "truncated"), the payload fields (None where their nibbles never arrived) and
``nibbles`` (hex, one character a nibble) so that anyone downstream can check the CRC again.
A type nibble that names no known frame gives ``type`` "unknown".
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from transports.mudpulse.crc import nibble_crc

CRC_NIBBLES = 2
TF_KINDS = ("gravity", "magnetic")


@dataclass(frozen=True)
class Field:
    """One payload field: ``nibbles`` wide, physical value ``raw * scale + offset``."""

    name: str
    nibbles: int
    signed: bool = False
    scale: float = 1.0
    offset: float = 0.0

    @property
    def bits(self) -> int:
        return 4 * self.nibbles

    @property
    def raw_range(self) -> tuple[int, int]:
        if self.signed:
            return -(1 << (self.bits - 1)), (1 << (self.bits - 1)) - 1
        return 0, (1 << self.bits) - 1

    def to_raw(self, value: float) -> int:
        lo, hi = self.raw_range
        if not np.isfinite(value):
            raise ValueError(f"{self.name} = {value!r} is not a finite number")
        return int(np.clip(round((value - self.offset) / self.scale), lo, hi))

    def to_physical(self, raw: int) -> float | int:
        if self.scale == 1.0 and self.offset == 0.0:
            return raw
        return raw * self.scale + self.offset


@dataclass(frozen=True)
class Layout:
    """A frame type: its type nibble, name and fields after SEQ."""

    code: int
    name: str
    fields: tuple[Field, ...]

    @property
    def payload_nibbles(self) -> int:
        """Nibbles from the type nibble through the last payload nibble (what the CRC covers)."""
        return 2 + sum(f.nibbles for f in self.fields)

    @property
    def total_nibbles(self) -> int:
        return self.payload_nibbles + CRC_NIBBLES


_V_ACC = 0.4e-3  # V/bit
_V_MAG = 0.16e-3
SURVEY = Layout(
    0x1,
    "survey",
    (
        Field("v_a", 4, True, _V_ACC),
        Field("v_b", 4, True, _V_ACC),
        Field("v_c", 4, True, _V_ACC),
        Field("v_x", 4, True, _V_MAG),
        Field("v_y", 4, True, _V_MAG),
        Field("v_z", 4, True, _V_MAG),
        Field("temp_c", 3, False, 0.05, -20.0),
        Field("status", 1),
    ),
)
TOOLFACE = Layout(0x2, "toolface", (Field("tf_deg", 2, False, 360.0 / 256.0), Field("tf_kind", 1)))
SHOCK = Layout(0x3, "shock", (Field("peak_g", 2, False, 4.0), Field("count", 2)))
LAYOUTS: dict[int, Layout] = {lay.code: lay for lay in (SURVEY, TOOLFACE, SHOCK)}
BY_NAME: dict[str, Layout] = {lay.name: lay for lay in LAYOUTS.values()}
FRAME_TYPES: tuple[str, ...] = tuple(BY_NAME)  # survey, toolface, shock
SURVEY_STATUS_SHOCK, SURVEY_STATUS_OVERFLOW, SURVEY_STATUS_LOW_BATTERY = 1, 2, 4


def _raw_to_nibbles(raw: int, n: int) -> list[int]:
    u = raw & ((1 << (4 * n)) - 1)  # two's complement for negative values
    return [(u >> (4 * (n - 1 - i))) & 0xF for i in range(n)]


def _nibbles_to_raw(nibbles: Sequence[int], signed: bool) -> int:
    u = 0
    for v in nibbles:
        u = (u << 4) | int(v)
    bits = 4 * len(nibbles)
    if signed and u >= 1 << (bits - 1):
        u -= 1 << bits
    return u


def encode_frame(kind: str, seq: int, values: Mapping[str, float | int | str]) -> NDArray[np.uint8]:
    """The nibbles of one frame, CRC included.

    ``values`` holds every payload field of the type in physical units (volts, degC, deg, g);
    ``tf_kind`` may be given as 0/1 or "gravity"/"magnetic".
    """
    layout = BY_NAME[kind]
    out = [layout.code, int(seq) & 0xF]
    for f in layout.fields:
        value = values[f.name]
        if f.name == "tf_kind" and isinstance(value, str):
            value = TF_KINDS.index(value)
        out += _raw_to_nibbles(f.to_raw(float(value)), f.nibbles)
    crc = nibble_crc(out)
    out += [crc >> 4, crc & 0xF]
    return np.array(out, dtype=np.uint8)


def frame_length(type_nibble: int) -> int | None:
    """Total nibbles of a frame that starts with this type nibble, None for an unknown type."""
    layout = LAYOUTS.get(int(type_nibble))
    return None if layout is None else layout.total_nibbles


def _nibble_hex(nibbles: Sequence[int]) -> str:
    return "".join(f"{int(v):x}" for v in nibbles)


def parse_frame(nibbles: ArrayLike, error: str | None = None) -> dict[str, Any]:
    """A frame's dict from the nibbles received; ``error`` from the timing layer if any.

    Complete frames of a known type have their CRC checked (error "crc" on mismatch). Fields
    whose nibbles did not all arrive are None. Never raises on any nibble sequence.
    """
    nib = [int(v) & 0xF for v in np.asarray(nibbles, dtype=np.int64).ravel()]
    layout = LAYOUTS.get(nib[0]) if nib else None
    out: dict[str, Any] = {
        "type": layout.name if layout else "unknown",
        "seq": nib[1] if len(nib) > 1 else None,
    }
    if layout is None:
        out["type_nibble"] = nib[0] if nib else None
    else:
        pos = 2
        for f in layout.fields:
            chunk = nib[pos : pos + f.nibbles]
            out[f.name] = (
                f.to_physical(_nibbles_to_raw(chunk, f.signed)) if len(chunk) == f.nibbles else None
            )
            pos += f.nibbles
        kind = out.get("tf_kind")
        if isinstance(kind, int) and kind < len(TF_KINDS):
            out["tf_kind"] = TF_KINDS[kind]
    if error is None:
        error = _check(nib, layout)
    out["valid"] = error is None
    out["error"] = error
    out["nibbles"] = _nibble_hex(nib)
    return out


def _check(nib: list[int], layout: Layout | None) -> str | None:
    """None for a complete frame whose CRC matches, else what is wrong."""
    if layout is None:
        # unknown type: the sync-delimited nibbles can still carry a correct CRC (a frame type
        # newer than this decoder); it is unusable either way, so it is never valid
        if len(nib) > CRC_NIBBLES and nibble_crc(nib[:-2]) == (nib[-2] << 4 | nib[-1]):
            return "type"
        return "crc" if len(nib) > CRC_NIBBLES else "truncated"
    if len(nib) < layout.total_nibbles:
        return "truncated"
    if len(nib) > layout.total_nibbles:
        return "timing"
    body = nib[: layout.payload_nibbles]
    crc = nib[layout.payload_nibbles] << 4 | nib[layout.payload_nibbles + 1]
    return None if nibble_crc(body) == crc else "crc"


def nibbles_from_hex(text: str) -> list[int] | None:
    """Inverse of the ``nibbles`` field; None if it is not a hex string."""
    try:
        return [int(c, 16) for c in text]
    except (TypeError, ValueError):
        return None


def frame_json(frame: Mapping[str, Any]) -> bytes:
    """A decoded frame as published and recorded: compact JSON, no NaN."""
    return json.dumps(frame, separators=(",", ":"), allow_nan=False).encode()
