"""CRC-8/SMBUS over a frame's nibbles (mudpulse.md).

Polynomial x^8 + x^2 + x + 1 (0x07), initial value 0x00, no reflection, no final xor; the check
value of ``b"123456789"`` is 0xF4. The nibbles are packed two per byte with the first nibble in
the high half; an odd count leaves a lone last nibble, padded with a low zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

POLY = 0x07


def _table() -> NDArray[np.uint8]:
    table = np.zeros(256, dtype=np.uint8)
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table[byte] = crc
    return table


_TABLE = _table()


def crc8_smbus(data: bytes | Sequence[int]) -> int:
    """CRC-8/SMBUS of a byte string."""
    crc = 0
    for byte in bytes(data):
        crc = int(_TABLE[crc ^ byte])
    return crc


def pack_nibbles(nibbles: ArrayLike) -> bytes:
    """Nibbles (0..15) two per byte, first nibble high; a lone last nibble padded low."""
    n = np.asarray(nibbles, dtype=np.uint8)
    if n.size % 2:
        n = np.concatenate([n, np.zeros(1, dtype=np.uint8)])
    return bytes((n[0::2] << 4) | n[1::2])


def nibble_crc(nibbles: ArrayLike) -> int:
    """The CRC a frame carries: over its nibbles from the type nibble to the last payload one."""
    return crc8_smbus(pack_nibbles(nibbles))
