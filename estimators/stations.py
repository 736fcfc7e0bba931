"""Static survey stations: one averaged reading of a still tool.

A station comes either from the raw sample stream (station detection over CAN samples) or
ready-made from the tool (a mud-pulse SURVEY frame holds the averages of its static readings).
Everything downstream (surveys, drift tracking, QC, doctor) works on ``StationReading``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.model import FloatArray


@dataclass(frozen=True)
class StationReading:
    """The averaged raw reading of one static station.

    Attributes
    ----------
    stream : which tool ("" for a single-tool source)
    t_start_s, t_end_s : the static window, seconds on the recording's clock
    v : (6,) mean volts A, B, C, X, Y, Z
    temp_c : mean temperature, degC
    n_samples : how many samples were averaged (0 when the tool averaged them itself)
    v_std : (6,) standard deviation of the samples, volts (NaN when unknown)
    status : OR of the status words over the window
    shock_max_g : largest shock peak since the previous station, g
    source : "can" (detected in samples) or "mudpulse" (a SURVEY frame)
    seq : the tool's sequence number for the station where it has one, else -1
    """

    stream: str
    t_start_s: float
    t_end_s: float
    v: FloatArray
    temp_c: float
    n_samples: int = 0
    v_std: FloatArray | None = None
    status: int = 0
    shock_max_g: float = 0.0
    source: str = "can"
    seq: int = -1

    @property
    def t_mid_s(self) -> float:
        return 0.5 * (self.t_start_s + self.t_end_s)

    def __post_init__(self) -> None:
        v = np.asarray(self.v, dtype=np.float64)
        if v.shape != (6,):
            raise ValueError(f"a station holds 6 mean voltages, not shape {v.shape}")
        object.__setattr__(self, "v", v)
        std = np.full(6, np.nan) if self.v_std is None else np.asarray(self.v_std, np.float64)
        object.__setattr__(self, "v_std", std)
