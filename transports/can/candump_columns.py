"""Thousands of candump lines parsed at once with numpy: the fast path of the candump reader.

A memory dump is half a million lines of one shape, ``(1796083200.000200) can0 110#0011223344556677
R``; parsing them one by one in Python is most of a replay's time. Here lines are grouped by
length and by where their ``)`` and ``#`` fall, every character of a group is checked against
that layout at once, and the fields are read column-wise. Only *regular* lines are taken: a
decimal timestamp, a channel of printable ASCII, a standard 3-digit identifier, 0-8 data bytes,
``R`` or ``T``, ``\\n``. Each gives exactly what :func:`transports.can.candump.parse_line` gives
for it (numpy's text-to-float conversion rounds as ``float`` does); every other line (extended,
remote, CAN FD, error frames, ``\\r\\n``, garbage, the cut end of a file) is left to it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from transports.base import FLAG_TX

_HEX = np.full(256, 16, dtype=np.uint8)  # 16: not a hexadecimal digit
for _k, _c in enumerate(b"0123456789abcdef"):
    _HEX[_c] = _HEX[ord(chr(_c).upper())] = _k
_DIGIT = np.zeros(256, dtype=bool)
_DIGIT[np.frombuffer(b"0123456789", dtype=np.uint8)] = True
_CHANNEL = np.zeros(256, dtype=bool)  # what str.split() never splits and "replace" never makes
_CHANNEL[0x21:0x7F] = True
_CHANNEL[ord("?")] = False
_OPEN, _CLOSE, _HASH, _SPACE, _DOT, _NL = b"()# .\n"
_SHORTEST = len("(0.0) c 000# R\n")
_LONGEST = 128  # longer lines go to parse_line (the same result): the windows stay narrow
_EXACT_INT = 2**53  # integers below it are exact in a float64


@dataclass
class RegularLines:
    """The regular lines of a batch (``ok``) and their fields; rows of other lines are 0."""

    ok: NDArray[np.bool_]
    t_s: NDArray[np.float64]
    channel: NDArray[np.intp]  # index into ``channels``
    channels: list[str]  # as written (``can0``, ``0`` ...)
    can_id: NDArray[np.uint32]
    dlc: NDArray[np.uint8]
    data: NDArray[np.uint8]  # (N, 8)
    flags: NDArray[np.uint8]


def regular_lines(lines: list[str]) -> RegularLines:
    """Parse the regular lines of ``lines`` (each with its line end, as a text file gives them)."""
    lengths = np.fromiter(map(len, lines), dtype=np.intp, count=len(lines))
    text = np.frombuffer("".join(lines).encode("ascii", "replace"), dtype=np.uint8)
    return regular_lines_of(text, np.cumsum(lengths) - lengths, lengths)


def regular_lines_of(
    text: NDArray[np.uint8], starts: NDArray[np.intp], lengths: NDArray[np.intp]
) -> RegularLines:
    """Parse the regular lines among the bytes ``text``, line ``k`` being ``lengths[k]`` bytes
    from ``starts[k]`` (no byte of a regular line is outside ASCII: others make it irregular)."""
    n = len(lengths)
    out = RegularLines(
        np.zeros(n, dtype=bool),
        np.zeros(n),
        np.zeros(n, dtype=np.intp),
        [],
        np.zeros(n, dtype=np.uint32),
        np.zeros(n, dtype=np.uint8),
        np.zeros((n, 8), dtype=np.uint8),
        np.zeros(n, dtype=np.uint8),
    )
    taken = lengths[(lengths >= _SHORTEST) & (lengths <= _LONGEST)]
    if not taken.size:
        return out
    # every line as a row of a fixed width: a window of the text at its start (one copy)
    width = int(taken.max())
    padded = np.concatenate([text, np.zeros(width, dtype=np.uint8)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, width)
    for length in np.unique(taken).tolist():
        rows = np.flatnonzero(lengths == length)
        chars = windows[starts[rows], :length]
        close = np.argmax(chars == _CLOSE, axis=1)
        hash_ = np.argmax(chars == _HASH, axis=1)
        layouts, which = np.unique(close * length + hash_, return_inverse=True)
        for k, key in enumerate(layouts.tolist()):
            mine = which == k
            _read_layout(out, rows[mine], chars[mine], key // length, key % length)
    return out


def _read_layout(
    out: RegularLines, rows: NDArray[np.intp], chars: NDArray[np.uint8], close: int, hash_: int
) -> None:
    """Lines of one length with ``)`` at ``close`` and ``#`` at ``hash_``: the regular ones."""
    length = chars.shape[1]
    ident, data_end = hash_ - 3, length - 3  # 3-digit identifier; data up to " R\n"
    n_data = data_end - hash_ - 1
    if close < 2 or ident - close < 4 or n_data < 0 or n_data % 2 or n_data > 16:
        return
    # every column's bytes against what the layout allows there, in one lookup
    ok = ((_CLASS[chars] & _allowed(length, close, hash_)) != 0).all(axis=1)
    stamp = chars[:, 1:close]
    ok &= ((stamp == _DOT).sum(axis=1) == 1) & (stamp[:, 0] != _DOT) & (stamp[:, -1] != _DOT)
    if not ok.any():
        return
    if not ok.all():
        rows, chars, stamp = rows[ok], chars[ok], stamp[ok]
    nibbles = _HEX[chars[:, ident:hash_]]
    data = _HEX[chars[:, hash_ + 1 : data_end]]
    direction = chars[:, data_end + 1]
    out.ok[rows] = True
    out.t_s[rows] = _stamps(stamp)
    channel = chars[:, close + 2 : ident - 1]
    if (channel == channel[0]).all():  # the usual case: one bus
        out.channel[rows] = _channel_code(out.channels, channel[0].tobytes().decode("ascii"))
    else:
        names, index = np.unique(
            np.ascontiguousarray(channel).view(f"S{ident - close - 3}")[:, 0], return_inverse=True
        )
        codes = [_channel_code(out.channels, name.decode("ascii")) for name in names.tolist()]
        out.channel[rows] = np.array(codes, dtype=np.intp)[index]
    nib = nibbles.astype(np.uint32)
    out.can_id[rows] = (nib[:, 0] << 8) | (nib[:, 1] << 4) | nib[:, 2]
    out.dlc[rows] = n_data // 2
    out.data[rows, : n_data // 2] = (data[:, 0::2] << 4) | data[:, 1::2]
    out.flags[rows] = np.where((direction == ord("T")) | (direction == ord("t")), FLAG_TX, 0)


# classes of bytes, one bit each: what a column of a regular line may hold is a set of them
_IS_DIGIT, _IS_DOT, _IS_HEX, _IS_CHANNEL, _IS_SPACE = 1, 2, 4, 8, 16
_IS_OPEN, _IS_CLOSE, _IS_HASH, _IS_DIRECTION, _IS_NL = 32, 64, 128, 256, 512
_CLASS = np.zeros(256, dtype=np.uint16)
for _bit, _where in (
    (_IS_DIGIT, _DIGIT),
    (_IS_HEX, _HEX < 16),
    (_IS_CHANNEL, _CHANNEL),
):
    _CLASS[_where] |= _bit
for _bit, _chars in (
    (_IS_DOT, b"."),
    (_IS_SPACE, b" "),
    (_IS_OPEN, b"("),
    (_IS_CLOSE, b")"),
    (_IS_HASH, b"#"),
    (_IS_DIRECTION, b"RTrt"),
    (_IS_NL, b"\n"),
):
    _CLASS[np.frombuffer(_chars, dtype=np.uint8)] |= _bit


@functools.cache
def _allowed(length: int, close: int, hash_: int) -> NDArray[np.uint16]:
    """The classes of byte a regular line of this layout may hold, column by column."""
    ident, data_end = hash_ - 3, length - 3
    need = np.zeros(length, dtype=np.uint16)
    need[0] = _IS_OPEN
    need[1:close] = _IS_DIGIT | _IS_DOT  # one dot, not at an end: checked apart
    need[close] = _IS_CLOSE
    need[close + 1] = _IS_SPACE
    need[close + 2 : ident - 1] = _IS_CHANNEL
    need[ident - 1] = _IS_SPACE
    need[ident:hash_] = _IS_HEX
    need[hash_] = _IS_HASH
    need[hash_ + 1 : data_end] = _IS_HEX
    need[data_end] = _IS_SPACE
    need[data_end + 1] = _IS_DIRECTION
    need[length - 1] = _IS_NL
    return need


def _channel_code(channels: list[str], name: str) -> int:
    if name not in channels:
        channels.append(name)
    return channels.index(name)


def _stamps(stamp: NDArray[np.uint8]) -> NDArray[np.float64]:
    """Timestamps (rows of digits with one ``.``) as ``float`` reads them.

    Where the digits, read as one integer ``N``, are below 2^53, ``N / 10^k`` (``k`` the digits
    after the point): both are exact in a float64, so the division's one rounding is the
    correctly rounded value of the decimal, which is what ``float`` gives. Longer ones go
    through numpy's text-to-float conversion, which rounds the same way, at several times the
    cost.
    """
    n = stamp.shape[1]
    out = np.empty(len(stamp))
    slow = np.ones(len(stamp), dtype=bool)
    if n - 1 <= 18:  # the integer fits an int64
        dot = np.argmax(stamp == _DOT, axis=1)
        powers = 10 ** np.arange(n - 2, -1, -1, dtype=np.int64)
        for p in np.unique(dot).tolist():
            mine = np.flatnonzero(dot == p)
            digits = np.delete(stamp[mine], p, axis=1).astype(np.int64) - ord("0")
            value = digits @ powers
            exact = value < _EXACT_INT
            out[mine[exact]] = value[exact] / 10.0 ** (n - 1 - p)
            slow[mine[exact]] = False
    if slow.any():
        out[slow] = np.ascontiguousarray(stamp[slow]).view(f"S{n}")[:, 0].astype(np.float64)
    return out
