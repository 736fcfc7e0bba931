"""The surface decoder: standpipe pressure (or leading-edge times) in, frames out.

:class:`MudpulseDecoder` chains the streaming :class:`PulseDetector` and the
:class:`FrameAssembler`; it gives the same frames however the pressure is split into blocks.
SURVEY frames also carry ``pumps_off_s``: the last pumps-off stretch the decoder saw before the
frame began (the tool surveys while the pumps are off, so that is when the survey was taken),
or None if it saw none within ``PUMPS_OFF_LOOKBACK_S``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from transports.mudpulse.detect import DetectorConfig, PulseDetector
from transports.mudpulse.timing import FrameAssembler

PUMPS_OFF_LOOKBACK_S = 900.0


@dataclass
class MudpulseDecoder:
    """Push pressure blocks (psi, uniformly sampled from ``t_start_s``), get decoded frames."""

    rate_hz: float
    t_start_s: float = 0.0
    config: DetectorConfig = field(default_factory=DetectorConfig)

    def __post_init__(self) -> None:
        self.detector = PulseDetector(self.rate_hz, self.t_start_s, self.config)
        self.assembler = FrameAssembler()
        self.n_pulses = 0

    def push(self, pressure_psi: ArrayLike) -> list[dict[str, Any]]:
        edges = self.detector.push(pressure_psi)
        frames = self._frames(edges)
        # no later pulse can precede the settled time by more than a pulse gap
        frames += self.assembler.advance(self.detector.done_s - self.config.pulse_width_s)
        return self._annotate(frames)

    def flush(self) -> list[dict[str, Any]]:
        frames = self._frames(self.detector.flush())
        return self._annotate(frames + self.assembler.flush())

    def _frames(self, edges: ArrayLike) -> list[dict[str, Any]]:
        e = np.asarray(edges, dtype=np.float64)
        self.n_pulses += e.size
        return self.assembler.feed(e)

    def _annotate(self, frames: list[dict[str, Any]]) -> list[dict[str, Any]]:
        for f in frames:
            if f["type"] == "survey":
                f["pumps_off_s"] = self._pumps_off_before(float(f["t_first_s"]))
        return frames

    def _pumps_off_before(self, t_s: float) -> list[float] | None:
        for w in reversed(self.detector.pump_windows):
            if w.t_end_s is not None and w.t_end_s <= t_s:
                return [w.t_start_s, w.t_end_s] if t_s - w.t_end_s <= PUMPS_OFF_LOOKBACK_S else None
        return None


def decode_pressure(
    pressure_psi: ArrayLike,
    rate_hz: float,
    t_start_s: float = 0.0,
    config: DetectorConfig | None = None,
) -> list[dict[str, Any]]:
    """Every frame in a whole pressure record."""
    dec = MudpulseDecoder(rate_hz, t_start_s, config or DetectorConfig())
    return dec.push(pressure_psi) + dec.flush()
