"""A simple static-station finder for the doctor: pumps off and a still tool.

This is the doctor's stand-in until the station detection of ``estimators.stations`` (issue 4)
lands; it produces the same ``StationReading`` values, so swapping it out changes one call.

A station is a run of samples with the flow bit clear, no shock and a still tool (the median
over the accelerometers of each channel's standard deviation below ``still_v``: the median so
that one broken, noisy channel does not hide a station), lasting at least ``min_s`` after
``settle_s`` is trimmed from both ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.samples import Samples
from estimators.stations import StationReading


@dataclass(frozen=True)
class QuietConfig:
    min_s: float = 15.0
    settle_s: float = 2.0
    still_v: float = 0.03  # ~10 mg at 3 V/g: sensor noise passes, drilling vibration does not
    gap_s: float = 2.0
    shock_g: float = 20.0


def quiet_stations(
    samples: Samples, config: QuietConfig = QuietConfig(), stream: str = ""
) -> list[StationReading]:
    """Static stations found in the samples, in time order."""
    if len(samples) == 0:
        return []
    t = samples.t_s
    quiet = ~samples.flow & (np.nan_to_num(samples.shock_g) < config.shock_g)
    edges = np.diff(quiet.astype(np.int8), prepend=0, append=0)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out: list[StationReading] = []
    shock_since = 0.0
    last_end = 0
    for lo, hi in zip(starts, ends, strict=True):
        # split a pumps-off stretch at gaps in the data (lost frames, a cut in the log)
        gaps = np.flatnonzero(np.diff(t[lo:hi]) > config.gap_s) + lo + 1
        for a, b in zip([lo, *gaps], [*gaps, hi], strict=True):
            keep = (
                np.flatnonzero(
                    (t[a:b] >= t[a] + config.settle_s) & (t[a:b] < t[b - 1] - config.settle_s)
                )
                + a
            )
            if keep.size < 2 or t[keep[-1]] - t[keep[0]] < config.min_s:
                continue
            v = samples.v[keep]
            std = v.std(axis=0)
            if float(np.median(std[:3])) > config.still_v:
                continue
            shock_since = float(np.nan_to_num(samples.shock_g[last_end : keep[-1] + 1]).max())
            last_end = int(keep[-1]) + 1
            out.append(
                StationReading(
                    stream=stream,
                    t_start_s=float(t[keep[0]]),
                    t_end_s=float(t[keep[-1]]),
                    v=v.mean(axis=0),
                    temp_c=float(samples.temp_c[keep].mean()),
                    n_samples=int(keep.size),
                    v_std=std,
                    status=int(np.bitwise_or.reduce(samples.status[keep])),
                    shock_max_g=shock_since,
                    source="can",
                )
            )
    return out
