"""The simulated well: stations along a build-and-turn profile, and depth along time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.core.wellpath import minimum_curvature
from pipeline.sim.scenario import Scenario


@dataclass(frozen=True)
class Trajectory:
    md_m: FloatArray
    inc_deg: FloatArray
    azi_deg: FloatArray
    tvd_m: FloatArray

    def at_md(self, md: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Inclination, azimuth (deg) and TVD (m) at any measured depth, by interpolation."""
        return (
            np.interp(md, self.md_m, self.inc_deg),
            np.interp(md, self.md_m, self.azi_deg),
            np.interp(md, self.md_m, self.tvd_m),
        )


def build_trajectory(sc: Scenario) -> Trajectory:
    k = np.arange(sc.n_stations)
    md = sc.md_start_m + sc.stand_m * k
    frac = k / (sc.n_stations - 1)
    inc = sc.station_inc_deg
    azi = np.mod(sc.azi_start_deg + (sc.azi_end_deg - sc.azi_start_deg) * frac, 360.0)
    # vertical down to the first station, then minimum curvature through the stations
    path = minimum_curvature(md, inc, azi, tvd0_m=sc.md_start_m)
    return Trajectory(md, inc, azi, path.tvd_m)
