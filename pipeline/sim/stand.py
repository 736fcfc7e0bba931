"""A simulated calibration stand: static readings at known tilt, roll, heading and temperature."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.reference import Reference
from estimators.core.sensor_model import FloatArray
from pipeline.sim.forward_model import (
    earth_field_ned_nt,
    earth_vectors_in_tool,
    tool_to_ned,
    triad_volts,
)
from pipeline.sim.tool import SimulatedTool


@dataclass(frozen=True)
class StandPositions:
    """Where the stand holds the tool, one entry per position: tilt (inclination), roll
    (gravity toolface) and heading (magnetic azimuth) in deg, temperature in degC.

    Scalars are broadcast against the arrays: ``StandPositions(tilts, rolls, 30.0, 30.0)``.
    """

    tilt_deg: FloatArray
    toolface_deg: FloatArray
    azimuth_deg: FloatArray
    temp_c: FloatArray

    def __init__(
        self,
        tilt_deg: ArrayLike,
        toolface_deg: ArrayLike,
        azimuth_deg: ArrayLike,
        temp_c: ArrayLike,
    ) -> None:
        arrays = np.broadcast_arrays(tilt_deg, toolface_deg, azimuth_deg, temp_c)
        names = ("tilt_deg", "toolface_deg", "azimuth_deg", "temp_c")
        for name, a in zip(names, arrays, strict=True):
            object.__setattr__(self, name, np.atleast_1d(np.array(a, dtype=np.float64)))

    def __len__(self) -> int:
        return len(self.tilt_deg)


@dataclass(frozen=True)
class StandRows:
    """One row per stand position, columns named as bench-csv.md."""

    tilt_deg: FloatArray
    toolface_deg: FloatArray
    azimuth_deg: FloatArray
    temp_c: FloatArray
    v: FloatArray  # (N, 6) volts A, B, C, X, Y, Z
    g_ref: FloatArray

    def __len__(self) -> int:
        return len(self.tilt_deg)

    def columns(self) -> dict[str, FloatArray]:
        cols = {
            "station": np.arange(1, len(self) + 1, dtype=np.float64),
            "tilt_deg": self.tilt_deg,
            "azimuth_deg": self.azimuth_deg,
            "toolface_deg": self.toolface_deg,
            "temp_c": self.temp_c,
        }
        for j, name in enumerate(("v_a", "v_b", "v_c", "v_x", "v_y", "v_z")):
            cols[name] = self.v[:, j]
        cols["g_ref"] = self.g_ref
        return cols


def stand_grid(
    tilts_deg: ArrayLike = (0, 45, 90, 135),
    n_rolls: int = 12,
    temps_c: ArrayLike = (25, 36, 47, 58, 69, 80),
    azimuth_deg: float = 30.0,
) -> StandPositions:
    """Every tilt x roll x temperature, rolls evenly spaced, at one heading."""
    tilt, roll, temp = np.meshgrid(
        np.asarray(tilts_deg, float),
        np.arange(n_rolls) * 360.0 / n_rolls,
        np.asarray(temps_c, float),
        indexing="ij",
    )
    return StandPositions(tilt.ravel(), roll.ravel(), azimuth_deg, temp.ravel())


def random_attitudes(
    n: int,
    seed: int = 0,
    temp_range_c: tuple[float, float] = (24.0, 81.0),
) -> StandPositions:
    """Attitudes uniform over the sphere (any roll, any heading), temperatures uniform in range.

    For validation sets independent of any stand grid.
    """
    rng = np.random.default_rng([seed, 0xA771])
    tilt = np.degrees(np.arccos(rng.uniform(-1.0, 1.0, n)))
    roll = rng.uniform(0.0, 360.0, n)
    azi = rng.uniform(0.0, 360.0, n)
    temp = rng.uniform(temp_range_c[0], temp_range_c[1], n)
    return StandPositions(tilt, roll, azi, temp)


def simulate_stand(
    tool: SimulatedTool,
    positions: StandPositions,
    reference: Reference,
    noise_g: float = 20e-6,
    noise_nt: float = 3.0,
    seed: int = 0,
) -> StandRows:
    """Averaged stand readings with white noise of the given size on each axis (g, nT)."""
    if reference.field_nt is None or reference.dip_deg is None:
        raise ValueError("a stand simulation needs the field and dip at the lab")
    p = positions
    rng = np.random.default_rng([seed, 0x57A9D])
    attitude = tool_to_ned(
        np.radians(p.tilt_deg), np.radians(p.azimuth_deg), np.radians(p.toolface_deg)
    )
    G, H = earth_vectors_in_tool(
        attitude, reference.gravity_g, earth_field_ned_nt(reference.field_nt, reference.dip_deg)
    )
    G = G + rng.standard_normal(G.shape) * noise_g
    H = H + rng.standard_normal(H.shape) * noise_nt
    v = np.column_stack(
        [
            triad_volts(tool.accel, G, p.temp_c, tool.T_C),
            triad_volts(tool.mag, H, p.temp_c, tool.T_C),
        ]
    )
    return StandRows(
        p.tilt_deg, p.toolface_deg, p.azimuth_deg, p.temp_c, v, np.full(len(p), reference.gravity_g)
    )
