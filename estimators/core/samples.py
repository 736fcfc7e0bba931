"""Raw samples of the tool as arrays: what every transport decodes into.

One sample is the six sensor voltages, temperature, shock peak and status word at one instant
(can.md). Columns of ``v`` are A, B, C, X, Y, Z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.sensor_model import ALL_SENSORS, FloatArray

# STATUS bits (can.md / mwd.dbc comment on AUX.STATUS)
OVERFLOW_BITS: dict[str, int] = {s: 1 << i for i, s in enumerate(ALL_SENSORS)}
POWER_GOOD = 1 << 6
FLOW = 1 << 7


@dataclass
class Samples:
    """A block of samples, vectorised.

    Attributes
    ----------
    t_s : (N,) seconds since the run's first message (``time_s`` of conventions.md; what the
        decoders make, never the source's clock)
    v : (N, 6) volts, columns A, B, C, X, Y, Z
    temp_c : (N,) degC
    shock_g : (N,) peak shock since the previous sample, g
    status : (N,) status word (bits as ``OVERFLOW_BITS``, ``POWER_GOOD``, ``FLOW``)
    """

    t_s: FloatArray
    v: FloatArray
    temp_c: FloatArray
    shock_g: FloatArray
    status: NDArray[np.uint16]

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if self.v.shape != (n, 6) or not (
            len(self.temp_c) == len(self.shock_g) == len(self.status) == n
        ):
            raise ValueError("Samples arrays disagree in length")

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def accel_v(self) -> FloatArray:
        return self.v[:, :3]

    @property
    def mag_v(self) -> FloatArray:
        return self.v[:, 3:]

    @property
    def flow(self) -> NDArray[np.bool_]:
        return np.asarray((self.status & FLOW) != 0, dtype=np.bool_)

    def overflow(self, sensor: str) -> NDArray[np.bool_]:
        return np.asarray((self.status & OVERFLOW_BITS[sensor]) != 0, dtype=np.bool_)

    def select(self, index: slice | NDArray[np.bool_] | NDArray[np.intp]) -> Samples:
        return Samples(
            self.t_s[index],
            self.v[index],
            self.temp_c[index],
            self.shock_g[index],
            self.status[index],
        )

    @classmethod
    def concatenate(cls, blocks: list[Samples]) -> Samples:
        if not blocks:
            return cls.empty()
        return cls(
            np.concatenate([b.t_s for b in blocks]),
            np.concatenate([b.v for b in blocks]),
            np.concatenate([b.temp_c for b in blocks]),
            np.concatenate([b.shock_g for b in blocks]),
            np.concatenate([b.status for b in blocks]),
        )

    @classmethod
    def empty(cls) -> Samples:
        return cls(
            np.zeros(0), np.zeros((0, 6)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.uint16)
        )
