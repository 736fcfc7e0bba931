"""Gaps in a recording: stretches with no samples (a dropped chunk, a log cut and rejoined).

A gap is found from the sample times alone: a step between two consecutive samples longer than
``factor`` times the recording's typical step and at least ``min_s``. It starts at the last
sample before it and lasts until the first sample after it.

What a gap means to the judgement, and so what the doctor does with it (the why of each rule):

- **Nothing is known of what happened in it**, a shock included: the shock channel's samples
  are lost with the rest. A gap is therefore never evidence of a change; the stations either
  side are judged as they are (the drift random walk the residual sigma carries already grows
  with the time between them, gap or not).
- **The stations it hid are lost evidence, not a reason to reach farther.** The residual fit
  looks at the stations nearest the change, ``max_before`` before and ``max_after`` after, so
  that hours of drift are not mixed into the size of the change. Counted station by station, a
  gap would pull in stations farther off (more drift, and the drift tracker's rejected stations
  with it) in place of those it hid: the gap would *make* evidence. So the window is counted in
  station slots, and a gap takes the slots of the stations it would have held
  (:func:`hidden_stations`, from the recording's own cadence): the fit sees fewer stations,
  i.e. weaker evidence, never others.
- **A rotating stretch does not run across a gap.** The circle the cross-axis magnetometers
  trace is fitted per stretch of continuous rotation; joined across a gap, two stretches at
  different inclinations (and toolface unwrapped across the hole) would read as a sheared or
  shifted circle. A gap splits a stretch in two, and a piece too short to fit is dropped.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimators.core.sensor_model import FloatArray

GAP_FACTOR = 10.0  # times the typical sample step
GAP_MIN_S = 1.0  # the monitor's CAN batching and log timestamps jitter well below this


@dataclass(frozen=True)
class Gap:
    """No samples from ``start_s`` (the last sample before) for ``length_s`` seconds."""

    start_s: float
    length_s: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.length_s

    def to_mapping(self) -> dict[str, float]:
        return {"start_s": round(self.start_s, 3), "length_s": round(self.length_s, 3)}

    def text(self) -> str:
        return f"{self.length_s:.1f} s from {self.start_s:.1f} s"


def find_gaps(
    t_s: FloatArray,
    factor: float = GAP_FACTOR,
    min_s: float = GAP_MIN_S,
    typical_step_s: float | None = None,
) -> tuple[Gap, ...]:
    """Every gap in time-ordered sample times (see the module docstring), against their own
    typical step, or ``typical_step_s`` (the recording's, for a piece of it too short to
    tell)."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size < (2 if typical_step_s is not None else 3):
        return ()
    step = np.diff(t)
    typical = float(np.median(step)) if typical_step_s is None else typical_step_s
    threshold = max(min_s, factor * typical)
    return tuple(Gap(float(t[i]), float(step[i])) for i in np.flatnonzero(step > threshold))


def station_cadence_s(t_start_s: FloatArray, gaps: Sequence[Gap] = ()) -> float:
    """The typical time from one station's start to the next's, over pairs with no gap between
    them (inf with fewer than two such pairs: no cadence to count hidden stations by)."""
    t = np.sort(np.asarray(t_start_s, dtype=np.float64))
    if t.size < 2:
        return float("inf")
    clear = [
        b - a
        for a, b in itertools.pairwise(t)
        if not any(a < g.end_s and g.start_s < b for g in gaps)
    ]
    return float(np.median(clear)) if clear else float("inf")


def hidden_stations(gap: Gap, cadence_s: float) -> int:
    """How many stations a gap would have held at the recording's cadence."""
    if not np.isfinite(cadence_s) or cadence_s <= 0:
        return 0
    return round(gap.length_s / cadence_s)


def station_slots(
    times_s: FloatArray, origin_s: float, gaps: Sequence[Gap], cadence_s: float
) -> FloatArray:
    """The slot of each station counted from ``origin_s`` outwards (0 for the nearest), where
    every gap between a station and the origin takes the slots of the stations it hid.

    ``times_s`` are the stations' times on one side of the origin, nearest first.
    """
    t = np.asarray(times_s, dtype=np.float64)
    lo, hi = np.minimum(t, origin_s), np.maximum(t, origin_s)
    hidden = np.zeros(t.size)
    for g in gaps:
        n = hidden_stations(g, cadence_s)
        if n:
            hidden += n * ((g.start_s >= lo) & (g.end_s <= hi))
    return np.arange(t.size) + hidden
