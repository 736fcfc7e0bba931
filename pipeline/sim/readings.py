"""Station readings straight from a simulated run's static windows (no transport in between)."""

from __future__ import annotations

import numpy as np

from estimators.core.samples import Samples
from estimators.core.stations import StationReading
from pipeline.sim.run import SimulatedRun


def station_readings(run: SimulatedRun, stream: str = "") -> list[StationReading]:
    """One ``StationReading`` per static station, as station detection would make it.

    Means and scatter of the window's samples, the OR of their status words, and the largest
    shock peak since the end of the previous station (the first: since the start).
    """
    s = run.samples
    out = []
    t_prev_end = -np.inf
    for k, st in enumerate(run.stations):
        m = run.station_mask(k)
        since = (s.t_s >= t_prev_end) & (s.t_s < st.t_end_s)
        out.append(
            StationReading(
                stream=stream,
                t_start_s=st.t_start_s,
                t_end_s=st.t_end_s,
                v=s.v[m].mean(axis=0),
                temp_c=float(s.temp_c[m].mean()),
                n_samples=int(m.sum()),
                v_std=s.v[m].std(axis=0, ddof=1),
                status=int(np.bitwise_or.reduce(s.status[m])),
                shock_max_g=float(s.shock_g[since].max()),
                source="sim",
                seq=k,
            )
        )
        t_prev_end = st.t_end_s
    return out


def drilling_samples(run: SimulatedRun) -> list[Samples]:
    """The samples of each drilling stretch: after station k, before station k + 1."""
    s = run.samples
    return [
        s.select((s.t_s >= a.t_end_s) & (s.t_s < b.t_start_s))
        for a, b in zip(run.stations[:-1], run.stations[1:], strict=True)
    ]
