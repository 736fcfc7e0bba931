"""PNG evidence for ``pipeline doctor --plot DIR`` (matplotlib, Agg: no display needed).

- ``residuals.png``: G_L, H_L and dip against the references at every station, the impacts
  marked, the QC tolerance band shaded, and the residuals with the fitted corrections applied;
- ``noise.png``: each channel's noise before and after each impact, and its spectrum;
- ``degraded.png``: the survey without the failed sensor, with its error bars and where it
  holds (only when there is one).

Each figure is written through ``place(path)``, a context manager yielding the path to write
to: the command's ``pipeline.files.outputs.replacing_path``, so that a figure is whole or not
there (this room writes no file on its own terms).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from estimators.core.reference import Tolerances
from estimators.core.sensor_model import ALL_SENSORS, FloatArray
from estimators.doctor.diagnosis import Diagnosis

PLOT_NAMES = ("residuals.png", "noise.png", "degraded.png")  # every file --plot may write
Place = Callable[[Path], AbstractContextManager[Path]]


def write_plots(
    d: Diagnosis, folder: Path, place: Place, tol: Tolerances | None = None
) -> list[Path]:
    tol = tol or Tolerances()
    folder.mkdir(parents=True, exist_ok=True)
    figures = [("residuals.png", _residuals(d, tol)), ("noise.png", _noise(d))]
    if d.degraded is not None:
        figures.append(("degraded.png", _degraded(d)))
    out = []
    for name, fig in figures:
        with place(folder / name) as path:
            fig.savefig(path, dpi=90, format="png")
        plt.close(fig)
        out.append(folder / name)
    return out


def _mark_impacts(ax: Axes, d: Diagnosis) -> None:
    for imp in d.impacts:
        ax.axvline(imp.time_s, color="tab:red", lw=1.0, ls="--")


def _residuals(d: Diagnosis, tol: Tolerances) -> Figure:
    t = d.station_t_s
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    specs = [
        ("G_L - g (mg)", 1e3, tol.gl_g * 1e3),
        ("H_L - F (nT)", 1.0, tol.hl_nt),
        ("dip - reference (deg)", 1.0, tol.dip_deg),
    ]
    for n, (ax, (label, scale, band)) in enumerate(zip(axes, specs, strict=True)):
        ax.axhspan(-band, band, color="0.92", label="QC tolerance")
        ax.plot(t, d.residuals[:, n] * scale, "-", color="tab:blue", lw=0.8)
        for ep in d.episodes:
            ax.plot(
                t[ep.before],
                d.residuals[ep.before, n] * scale,
                "o",
                color="tab:blue",
                label="before" if ep is d.episodes[0] else None,
            )
            ax.plot(
                t[ep.after],
                d.residuals[ep.after, n] * scale,
                "o",
                color="tab:orange",
                label="after" if ep is d.episodes[0] else None,
            )
        if d.corrections:
            ax.plot(
                t, d.compensated_residuals[:, n] * scale, "s--", mfc="none", color="tab:green",
                label="with the fitted corrections",
            )  # fmt: skip
        _mark_impacts(ax, d)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s); dashed red: impacts")
    flagged = ", ".join(f"{s} {d.sensors[s].fault}" for s in d.flagged) or "none"
    fig.suptitle(
        f"station residuals (bench calibration): verdict {d.verdict}; flagged: {flagged}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def _noise(d: Diagnosis) -> Figure:
    cal = d.compensated
    sf = np.abs(np.concatenate([cal.require("accel").sf[:, 0], cal.require("mag").sf[:, 0]]))
    # physical units: mg for the accelerometers, nT for the magnetometers
    to_unit = np.concatenate([1e3 / sf[:3], 1.0 / sf[3:]])
    fig, axes = plt.subplots(3, 1, figsize=(9, 10))
    _noise_ratios(axes[0], d, to_unit)
    _spectra((axes[1], axes[2]), d, to_unit)
    axes[2].set_xlabel("frequency (Hz); dotted: before the last impact")
    fig.tight_layout()
    return fig


def _noise_ratios(ax: Axes, d: Diagnosis, to_unit: FloatArray) -> None:
    """Each channel's station noise after each impact against before, labelled with its level."""
    ch = d.channels
    x = np.arange(6)
    w = 0.8 / max(len(d.episodes), 1)
    floor = 0.01
    units = ["mg"] * 3 + ["nT"] * 3
    for n, ep in enumerate(d.episodes):
        if not len(ep.after):
            continue
        after = np.nanmedian(ch.noise_v[ep.after], axis=0)
        if len(ep.before):
            before = np.nanmedian(ch.noise_v[ep.before], axis=0)
        else:  # no station before: against the other two channels of the triad
            before = np.concatenate(
                [np.full(3, np.nanmedian(after[:3])), np.full(3, np.nanmedian(after[3:]))]
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(before > 0, after / before, np.nan)
        xs = x - 0.4 + w * (n + 0.5)
        ax.bar(xs, np.maximum(np.nan_to_num(ratio), floor), w, label=f"impact {n + 1}")
        for xi, r, a, u, unit in zip(xs, ratio, after, to_unit, units, strict=True):
            label = "pinned" if np.isfinite(r) and r < 0.05 else f"{a * u:.2g} {unit}"
            ax.text(xi, max(np.nan_to_num(r), floor) * 1.15, label, ha="center", fontsize=7)
    ax.axhline(2.5, color="tab:red", ls="--", lw=1, label="noisy above")
    ax.axhline(0.05, color="tab:purple", ls=":", lw=1, label="pinned below")
    ax.set_xticks(x, list(ALL_SENSORS))
    ax.set_yscale("log")
    ax.set_ylim(floor * 0.8, None)
    ax.set_ylabel("noise after / before")
    ax.set_title("station noise per sample (labels: level after the impact)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")


def _spectra(axes: tuple[Axes, Axes], d: Diagnosis, to_unit: FloatArray) -> None:
    """The noise spectrum of each channel at the stations after the last impact (and before)."""
    ch = d.channels
    last = d.episodes[-1] if d.episodes else None
    for ax, cols, unit in ((axes[0], range(3), "mg"), (axes[1], range(3, 6), "nT")):
        if last is None or not ch.psd.shape[1] or not len(last.after):
            ax.text(0.5, 0.5, "no raw samples at the stations: no spectrum", ha="center")
            continue
        for j in cols:
            scale = to_unit[j] ** 2
            after = np.nanmean(ch.psd[last.after, :, j], axis=0) * scale
            if not np.any(after > 1e-20 * scale):
                ax.plot([], [], label=f"{ALL_SENSORS[j]}: no noise at all (pinned)")
                continue
            line = ax.loglog(ch.psd_freq_hz, after, label=f"{ALL_SENSORS[j]} after")
            if len(last.before):
                before = np.nanmean(ch.psd[last.before, :, j], axis=0) * scale
                ax.loglog(ch.psd_freq_hz, before, ls=":", color=line[0].get_color())
        ax.set_ylabel(f"spectrum ({unit}^2/Hz)")
        ax.legend(fontsize=7, ncol=3)
        ax.grid(alpha=0.3, which="both")


def _degraded(d: Diagnosis) -> Figure:
    g = d.degraded
    assert g is not None
    t = d.station_t_s[d.degraded_stations]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, val, err, label in (
        (axes[0], g.inc_deg, g.inc_err_deg, "inclination (deg)"),
        (axes[1], g.azi_deg, g.azi_err_deg, "azimuth (deg)"),
    ):
        ks = g.k_sigma
        ax.errorbar(t[g.holds], val[g.holds], ks * err[g.holds], fmt="o", label="holds")
        ax.errorbar(
            t[~g.holds], val[~g.holds], ks * err[~g.holds], fmt="x", color="tab:red",
            label="does not hold",
        )  # fmt: skip
        _mark_impacts(ax, d)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel(f"time (s); error bars {g.k_sigma:g} sigma")
    fig.suptitle(f"survey without {g.sensor}: {g.method}", fontsize=9)
    fig.tight_layout()
    return fig
