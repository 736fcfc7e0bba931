"""Shocks and jar impacts in the raw sample stream.

An event is a run of samples where the shock channel reads at least ``shock_g`` (the peak since
the previous sample, can.md), or where an accelerometer overflows (status bit, or its voltage at
the rail). Samples closer than ``merge_s`` belong to one event. For each event:

- ``time_s``: the first sample over the threshold (the shock happened in the interval that
  sample closes);
- ``peak_g``: the largest shock reading;
- ``duration_s``: how long the shock stays above 5 % of its peak (three decay times of an
  exponentially ringing-down impact), at least one sample interval;
- ``saturated``: the accelerometers that overflowed during the event, and for how long.

An event is a ``jar`` impact when its peak reaches ``jar_g``, else a ``shock``. Overflow with no
shock reading at all (a shock sensor that missed it) is still reported, as ``saturation``,
when it is short; a channel that stays at its rail is a sensor fault, not an impact, and is
left to the channel checks. So is every later overflow of that channel: a sensor pinned at its
rail comes off it and back as the tool moves while drilling, and each of those is the same
fault, not a new event to judge the sensors after.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from estimators.core.samples import OVERFLOW_BITS, Samples
from estimators.core.sensor_model import SENSORS, FloatArray
from estimators.core.sheets import SEVERE_SHOCK_G
from estimators.core.stations import StationReading

ImpactKind = Literal["jar", "shock", "saturation"]


@dataclass(frozen=True)
class ImpactConfig:
    shock_g: float = 20.0  # well above drilling vibration peaks (a few g)
    jar_g: float = SEVERE_SHOCK_G
    merge_s: float = 0.5
    max_saturation_s: float = 5.0  # longer overflow without shock is a stuck rail, not a shock
    decay_fraction: float = 0.05


@dataclass(frozen=True)
class Impact:
    """One shock event. Times in seconds on the recording's clock."""

    time_s: float
    peak_g: float
    duration_s: float
    t_end_s: float
    kind: ImpactKind
    saturated: tuple[str, ...] = ()
    saturated_s: float = 0.0

    def to_mapping(self) -> dict[str, object]:
        return {
            "time_s": round(self.time_s, 4),
            "peak_g": round(self.peak_g, 1),
            "duration_s": round(self.duration_s, 4),
            "kind": self.kind,
            "saturated": list(self.saturated),
            "saturated_s": round(self.saturated_s, 4),
        }


def accel_overflow(samples: Samples, rail_v: FloatArray | None = None) -> NDArray[np.bool_]:
    """``(N, 3)``: accelerometer overflow per sample, from the status bits or the rail voltage."""
    bits = np.array([OVERFLOW_BITS[s] for s in SENSORS["accel"]], dtype=np.uint16)
    out = (samples.status[:, None] & bits[None, :]) != 0
    if rail_v is not None:
        out |= np.abs(samples.accel_v) >= 0.995 * np.abs(np.asarray(rail_v))[None, :]
    return np.asarray(out)


def _runs(index: NDArray[np.intp], t_s: FloatArray, gap_s: float) -> list[NDArray[np.intp]]:
    if index.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(t_s[index]) > gap_s) + 1
    return list(np.split(index, breaks))


def may_hold_impact(
    samples: Samples, rail_v: FloatArray | None = None, config: ImpactConfig = ImpactConfig()
) -> bool:
    """Whether any sample could be part of an event :func:`detect_impacts` reports: a shock at
    or over ``config.shock_g`` or an accelerometer overflow (long saturation runs included,
    which it drops later: this is the cheap test before the full one)."""
    shock = np.nan_to_num(samples.shock_g, nan=0.0)
    return bool((shock >= config.shock_g).any() or accel_overflow(samples, rail_v).any())


def pinned_channels(
    samples: Samples, rail_v: FloatArray | None = None, config: ImpactConfig = ImpactConfig()
) -> frozenset[str]:
    """The accelerometers held at their rail for longer than ``config.max_saturation_s`` at
    some point of the samples (a stuck rail: module docstring)."""
    flags = accel_overflow(samples, rail_v)
    longest = _longest_runs_s(flags, samples.t_s)
    return frozenset(
        s for j, s in enumerate(SENSORS["accel"]) if longest[j] > config.max_saturation_s
    )


def detect_impacts(
    samples: Samples,
    rail_v: FloatArray | None = None,
    config: ImpactConfig = ImpactConfig(),
    pinned: frozenset[str] = frozenset(),
) -> list[Impact]:
    """Every shock event in the samples, in time order (vectorised; no per-sample loop).

    ``rail_v`` (3,) is each accelerometer's full-scale voltage, ``|SF| x range``, when known;
    without it only the status bits tell saturation. ``pinned``: accelerometers already held at
    their rail before these samples (:func:`pinned_channels` of the samples before: a live
    scan's), whose overflow is no event.
    """
    if len(samples) == 0:
        return []
    t = samples.t_s
    shock = np.nan_to_num(samples.shock_g, nan=0.0)
    over = _drop_long_runs(accel_overflow(samples, rail_v), t, config.max_saturation_s, pinned)
    any_over = over.any(axis=1)
    hit = (shock >= config.shock_g) | any_over
    dt_typ = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    events = []
    for run in _runs(np.flatnonzero(hit), t, config.merge_s):
        lo, hi = int(run[0]), int(run[-1])
        peak_i = lo + int(np.argmax(shock[lo : hi + 1]))
        peak = float(shock[peak_i])
        sat = over[lo : hi + 1]
        sat_any = sat.any(axis=1)
        sat_s = _covered_s(t[lo : hi + 1][sat_any], dt_typ)
        if peak < config.shock_g:
            if sat_s > config.max_saturation_s:
                continue
            kind: ImpactKind = "saturation"
            onset = lo + int(np.argmax(sat_any))
        else:
            kind = "jar" if peak >= config.jar_g else "shock"
            onset = lo + int(np.argmax(shock[lo : hi + 1] >= config.shock_g))
        level = max(config.shock_g, config.decay_fraction * peak)
        strong = np.flatnonzero(shock[lo : hi + 1] >= level) + lo
        last = int(strong[-1]) if strong.size else onset
        step = float(t[onset] - t[onset - 1]) if onset > 0 else dt_typ
        duration = max(float(t[last] - t[onset]), step)
        names = tuple(s for j, s in enumerate(SENSORS["accel"]) if sat[:, j].any())
        events.append(
            Impact(
                time_s=float(t[onset]),
                peak_g=peak,
                duration_s=duration,
                t_end_s=float(t[hi]),
                kind=kind,
                saturated=names,
                saturated_s=sat_s,
            )
        )
    return events


def _run_bounds(flags: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Starts and ends (exclusive) of the runs of one channel's flags."""
    edges = np.diff(flags.astype(np.int8), prepend=0, append=0)
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _longest_runs_s(flags: NDArray[np.bool_], t_s: FloatArray) -> FloatArray:
    """Per channel, how long its longest run of flags lasts, s (0 without one)."""
    out = np.zeros(flags.shape[1])
    for j in range(flags.shape[1]):
        lo, hi = _run_bounds(flags[:, j])
        if lo.size:
            out[j] = float(np.max(t_s[hi - 1] - t_s[lo]))
    return out


def _drop_long_runs(
    flags: NDArray[np.bool_],
    t_s: FloatArray,
    longest_s: float,
    pinned: frozenset[str] = frozenset(),
) -> NDArray[np.bool_]:
    """Clear each channel's flags from its first run lasting longer than ``longest_s`` on, and
    all of a ``pinned`` channel's: a channel held at its rail is a sensor fault for the channel
    checks, not part of a shock, and so is its clipping after (module docstring)."""
    out = flags.copy()
    for j, name in enumerate(SENSORS["accel"][: flags.shape[1]]):
        if name in pinned:
            out[:, j] = False
            continue
        for lo, hi in zip(*_run_bounds(flags[:, j]), strict=True):
            if t_s[hi - 1] - t_s[lo] > longest_s:
                out[lo:, j] = False
                break
    return out


def _covered_s(times: FloatArray, dt_typ: float) -> float:
    """Time covered by flagged samples: their count times their own spacing."""
    if times.size == 0:
        return 0.0
    if times.size == 1:
        return dt_typ
    spacing = np.diff(times)
    step = float(np.median(spacing))
    return float(np.minimum(spacing, 2 * step).sum() + step)


def impacts_from_readings(
    stations: Sequence[StationReading], config: ImpactConfig = ImpactConfig()
) -> list[Impact]:
    """Shocks known only from station readings (mud-pulse surveys carry the largest shock since
    the previous station): one event before each station whose ``shock_max_g`` is high, timed
    half-way between that station and the one before (it happened somewhere in between)."""
    out = []
    for k, st in enumerate(stations):
        if st.shock_max_g < config.shock_g:
            continue
        t0 = 0.5 * (stations[k - 1].t_end_s + st.t_start_s) if k > 0 else st.t_start_s
        kind: ImpactKind = "jar" if st.shock_max_g >= config.jar_g else "shock"
        out.append(Impact(t0, float(st.shock_max_g), 0.0, t0, kind))
    return out
