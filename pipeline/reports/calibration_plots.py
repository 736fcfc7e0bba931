"""PNG figures of a bench calibration, like the paper's figures 5-8, and their magnetometer kin.

Per station, the absolute error before calibration (the manufacturer's values the fit started
from) and after: G_L and tilt for the accelerometers (figs 5-6 for 12 parameters, 7-8 for 30);
H_L, dip and azimuth for the magnetometers. Where the stand ran at several temperatures, the
same errors against temperature show what the temperature terms buy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from estimators.bench.stand import AZIMUTH_MIN_SIN
from estimators.core.reference import Reference
from estimators.core.sensor_model import FloatArray
from estimators.core.survey import compute_surveys, inclination_rad, wrap_deg


@dataclass(frozen=True)
class StandReadings:
    """The stand's own columns the figures plot against, one entry per row: temperature
    (degC), and where the file has them the stand's tilt and heading (deg)."""

    temp_c: FloatArray
    tilt_deg: FloatArray | None = None
    azimuth_deg: FloatArray | None = None


def _pair(
    path: Path,
    x: ArrayLike,
    before: FloatArray,
    after: FloatArray,
    title: str,
    xlabel: str,
    ylabel: str,
    scatter: bool = False,
) -> Path:
    # the Agg canvas directly, not pyplot: files only, no display, no global backend state
    fig = Figure(figsize=(8, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    style = {"linestyle": "none"} if scatter else {"linewidth": 0.8}
    floor = 1e-12
    ax.plot(x, np.maximum(before, floor), marker="o", markersize=3, label="before", **style)
    ax.plot(x, np.maximum(after, floor), marker="s", markersize=3, label="after", **style)
    ax.set_yscale("log")
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_accel(
    folder: Path,
    stand: StandReadings,
    G_before: FloatArray,
    G_after: FloatArray,
    gravity_g: FloatArray,
    n_params: int,
) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    tilt_deg, temp_c = stand.tilt_deg, stand.temp_c
    k = np.arange(1, len(G_after) + 1)
    label = f"{n_params}-parameter calibration"
    fig_gl, fig_tilt = ("5", "6") if n_params == 12 else ("7", "8")
    out = []
    gl_b = np.abs(np.linalg.norm(G_before, axis=1) - gravity_g)
    gl_a = np.abs(np.linalg.norm(G_after, axis=1) - gravity_g)
    out.append(
        _pair(
            folder / "accel_gl_error.png",
            k,
            gl_b,
            gl_a,
            f"Absolute error of G_L, before and after {label} (cf. paper fig. {fig_gl})",
            "station",
            "|G_L - g| (g)",
        )
    )
    series = [("gl", "G_L", "|G_L - g| (g)", gl_b, gl_a)]
    if tilt_deg is not None:
        inc_b = np.abs(np.degrees(inclination_rad(G_before)) - tilt_deg)
        inc_a = np.abs(np.degrees(inclination_rad(G_after)) - tilt_deg)
        out.append(
            _pair(
                folder / "accel_tilt_error.png",
                k,
                inc_b,
                inc_a,
                f"Absolute error of tilt, before and after {label} (cf. paper fig. {fig_tilt})",
                "station",
                "|tilt - stand tilt| (deg)",
            )
        )
        series.append(("tilt", "tilt", "|tilt - stand tilt| (deg)", inc_b, inc_a))
    if np.ptp(temp_c) > 1.0:
        for key, name, ylabel, b, a in series:
            out.append(
                _pair(
                    folder / f"accel_{key}_error_vs_temperature.png",
                    temp_c,
                    b,
                    a,
                    f"Absolute error of {name} against temperature, {label}",
                    "tool temperature (degC)",
                    ylabel,
                    scatter=True,
                )
            )
    return out


def plot_mag(
    folder: Path,
    stand: StandReadings,
    G: FloatArray,
    H_before: FloatArray,
    H_after: FloatArray,
    ref: Reference,
    n_params: int,
) -> list[Path]:
    """The magnetometer figures; ``ref`` must hold the total field (its dip where given)."""
    if ref.field_nt is None:
        raise ValueError("the magnetometer figures need the total field reference")
    folder.mkdir(parents=True, exist_ok=True)
    field_nt, dip_deg = ref.field_nt, ref.dip_deg
    temp_c, tilt_deg, azimuth_deg = stand.temp_c, stand.tilt_deg, stand.azimuth_deg
    k = np.arange(1, len(H_after) + 1)
    label = f"{n_params}-parameter magnetometer calibration"
    sb, sa = compute_surveys(G, H_before), compute_surveys(G, H_after)
    series = [
        ("hl", "H_L", "|H_L - F| (nT)", np.abs(sb.hl_nt - field_nt), np.abs(sa.hl_nt - field_nt))
    ]
    if dip_deg is not None:
        series.append(
            (
                "dip",
                "dip",
                "|dip - reference dip| (deg)",
                np.abs(wrap_deg(sb.dip_deg - dip_deg)),
                np.abs(wrap_deg(sa.dip_deg - dip_deg)),
            )
        )
    if azimuth_deg is not None:
        ok = np.isfinite(sb.azi_deg) & np.isfinite(sa.azi_deg)
        if tilt_deg is not None:  # azimuth means nothing at vertical: left out, as in the fit
            ok &= np.abs(np.sin(np.radians(tilt_deg))) > AZIMUTH_MIN_SIN
        series.append(
            (
                "azimuth",
                "azimuth",
                "|azimuth - stand heading| (deg)",
                np.where(ok, np.abs(wrap_deg(sb.azi_deg - azimuth_deg)), np.nan),
                np.where(ok, np.abs(wrap_deg(sa.azi_deg - azimuth_deg)), np.nan),
            )
        )
    out = []
    for key, name, ylabel, b, a in series:
        out.append(
            _pair(
                folder / f"mag_{key}_error.png",
                k,
                b,
                a,
                f"Absolute error of {name}, before and after {label}",
                "station",
                ylabel,
            )
        )
        if np.ptp(temp_c) > 1.0:
            out.append(
                _pair(
                    folder / f"mag_{key}_error_vs_temperature.png",
                    temp_c,
                    b,
                    a,
                    f"Absolute error of {name} against temperature, {label}",
                    "tool temperature (degC)",
                    ylabel,
                    scatter=True,
                )
            )
    return out
