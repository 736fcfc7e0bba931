"""A bench fit's statistics as the calibration file stores them, and as the summary prints them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from estimators.bench.fit import TriadFit
from estimators.bench.newton import EPS_PAPER
from estimators.bench.outliers import Outlier
from estimators.core.sensor_model import coefficient_names

# residual name -> (what it is, how to show it: unit and factor from the residual's unit)
RESIDUALS: dict[str, tuple[str, str]] = {
    "g": ("e_g = |G|^2 - g^2 (eq 16)", "g"),
    "tilt": ("e_T = tilt - stand tilt (eq 17)", "deg"),
    "toolface": ("e_tf = (toolface - stand roll) sin(tilt)", "deg"),
    "field": ("e_H = |H|^2 - F^2", "nT"),
    "dip": ("e_dip = dip - reference dip", "deg"),
    "azimuth": ("e_azi = azimuth - stand heading", "deg"),
}
MODEL_TEXT = {
    12: "12-parameter (eqs 3-8: SF, B, m; no temperature terms)",
    30: "30-parameter (eqs 1-8: SF, B with cubic temperature terms, m)",
}
METHOD_TEXT = (
    "damped Newton-Raphson (eq 21) on E = E_g + E_T (+ ...) weighted by expected noise; "
    "Gauss-Newton Hessian (J^T J: positive definite, so every step descends; the neglected "
    "sum of residual x curvature terms is noise-sized at the solution); step length alpha <= 1 "
    f"by Armijo backtracking; stop on eq (22), every relative change < {EPS_PAPER:g}"
)


NOISE_SCALE_TEXT = (
    "held where the data, at noise_scale times their expected noise (the square root of the "
    "reduced chi-square, at least 1), determine a coefficient less well than the sheet; each "
    "prior then weighs noise_scale times as much as at the expected noise (MAP)"
)


def display(name: str, value: float, magnitude: float) -> float:
    """A residual in its display unit: G_L or H_L error from the squared form, radians to deg."""
    if name in ("g", "field"):
        return value / (2.0 * magnitude)
    return math.degrees(value)


def residual_rms(fit: TriadFit, magnitude: float) -> dict[str, float]:
    out = {}
    for name, raw in fit.station_raw.items():
        vals = raw[np.isfinite(raw)]
        unit = RESIDUALS[name][1]
        key = {"g": "gl_g", "field": "hl_nt"}.get(name, f"{name}_{unit}")
        out[key] = display(name, float(np.sqrt(np.mean(vals**2))), magnitude) if vals.size else 0
    return out


def noise_text(fit: TriadFit) -> str:
    if fit.kind == "accel":
        return f"accelerometer noise {fit.noise.vector:g} g per axis of one averaged reading"
    return (
        f"magnetometer noise {fit.noise.vector:g} nT and accelerometer noise "
        f"{fit.noise.gravity_g:g} g per axis of one averaged reading"
    )


def fit_mapping(
    fit: TriadFit,
    stations: Sequence[str],
    lines: Sequence[int],
    magnitude: float,
    outliers: Sequence[Outlier] = (),
    left_out: bool = False,
    start: str = "",
) -> dict[str, Any]:
    """The ``fit.<triad>`` section of the calibration file."""
    weights = {
        name: {
            "residual": RESIDUALS[name][0],
            "sigma": fit.sigma[name],
            "unit": fit.units[name],
            "from": noise_text(fit),
        }
        for name in fit.sigma
    }
    undetermined = None
    if fit.undetermined is not None:
        u = fit.undetermined
        undetermined = {
            "parameters": u.parameters,
            "held_at": "prior: the manufacturer's value, with the data sheet's tolerance as sigma",
            "prior": {name: {"value": v, "sigma": sd} for name, (v, sd) in u.prior.items()},
            "noise_scale": u.noise_scale,
            "judged": NOISE_SCALE_TEXT,
            "information_eigenvalues": u.eigenvalues,
            "positions_that_would_determine_them": u.suggested_positions,
            "those_positions_suffice": u.resolved_by_suggestion,
        }
    return {
        "model": MODEL_TEXT.get(fit.n_params, str(fit.n_params)),
        "method": METHOD_TEXT,
        "start": start,
        "positions": fit.n_positions,
        "references": list(fit.references),
        "converged": fit.converged,
        "iterations": fit.iterations,
        "stopped": fit.reason,
        "E": fit.E,
        "E_terms": fit.E_terms,
        "E_with_priors": fit.E_with_priors,
        "weights": weights,
        "chi2_reduced": fit.chi2_reduced,
        "residual_rms": residual_rms(fit, magnitude),
        "condition_number": fit.condition_number,
        "rank": f"{fit.rank} of {fit.n_fitted}",
        "gauge": [{"rotation_about": g.axis, "fixed_by": g.fixed_by} for g in fit.gauge],
        **({"sign_of_G": fit.sign_fixed_by} if fit.sign_fixed_by else {}),
        "std_errors": fit.std_dict,
        "covariance": _covariance(fit),
        "undetermined": undetermined,
        "outliers": [_outlier(o, stations, lines, magnitude, left_out) for o in outliers],
        "history": [
            {"E": h.E, "alpha": h.alpha, "max_relative_change": h.max_relative_change}
            for h in fit.history
        ],
    }


def _covariance(fit: TriadFit) -> dict[str, Any]:
    names = coefficient_names(fit.kind)
    idx = [names.index(n) for n in fit.fitted]
    return {
        "names": fit.fitted,
        "matrix": [[float(fit.covariance[i, j]) for j in idx] for i in idx],
    }


def _outlier(
    o: Outlier, stations: Sequence[str], lines: Sequence[int], magnitude: float, left_out: bool
) -> dict[str, Any]:
    unit = RESIDUALS[o.residual][1]
    return {
        "station": stations[o.position],
        "line": lines[o.position],
        "residual": o.residual,
        "value": display(o.residual, o.value, magnitude),
        "unit": unit,
        "sigmas": o.sigmas,
        "robust_score": o.score,
        "left_out": left_out,
    }


def outlier_text(
    o: Outlier,
    stations: Sequence[str],
    lines: Sequence[int],
    magnitude: float,
    stand_tilt_deg: float | None = None,
) -> str:
    unit = RESIDUALS[o.residual][1]
    value = display(o.residual, o.value, magnitude)
    what = {"tilt": "a misread tilt?", "toolface": "a misread roll position?"}.get(
        o.residual, "a gross error?"
    )
    if o.residual == "tilt" and stand_tilt_deg is not None:
        # a vertical row's tilt residual is a magnitude: say what the tool reads either way
        reads = stand_tilt_deg + value if 0.0 < stand_tilt_deg < 180.0 else abs(value)
        what = f"the tool reads {reads:.2f} deg where the row says {stand_tilt_deg:g}: {what}"
    return (
        f"station {stations[o.position]} (line {lines[o.position]}): {o.residual} residual "
        f"{value:+.4g} {unit} = {abs(o.sigmas):.0f} sigma at the fit without it ({what})"
    )


def summary_lines(fit: TriadFit, magnitude: float) -> list[str]:
    """What a sensor engineer reads after a fit."""
    terms = ", ".join(f"{k} {v['weighted']:.3g}" for k, v in fit.E_terms.items())
    sig = ", ".join(f"{k} {v:.3g} {fit.units[k]}" for k, v in fit.sigma.items())
    rms = ", ".join(f"{k} {v:.3g}" for k, v in residual_rms(fit, magnitude).items())
    gauge = "; ".join(f"{g.axis}: {g.fixed_by}" for g in fit.gauge)
    out = [
        f"{fit.kind}: {MODEL_TEXT.get(fit.n_params)} from {fit.n_positions} positions "
        f"({', '.join(fit.references)})",
        f"  converged in {fit.iterations} iterations ({fit.reason})",
        f"  E = {fit.E:.4g} ({terms}); reduced chi-square {fit.chi2_reduced:.3g}",
        f"  weights: sigma of {sig} (from {noise_text(fit)})",
        f"  residual RMS: {rms}",
        f"  condition number {fit.condition_number:.3g}; rank {fit.rank} of {fit.n_fitted}; "
        f"rotations: {gauge}",
    ]
    if fit.sign_fixed_by:
        out.append(f"  sign of G: {fit.sign_fixed_by}")
    if fit.undetermined is not None:
        u = fit.undetermined
        prior = ", ".join(f"{name} {v:g} +- {sd:.2g}" for name, (v, sd) in u.prior.items())
        at = "" if u.noise_scale == 1.0 else f" (the data at {u.noise_scale:.3g}x their noise)"
        out.append(
            f"  undetermined by these positions{at}, held at the data-sheet prior (MAP): {prior}"
        )
        if u.suggested_positions:
            pos = "; ".join(
                f"tilt {p['tilt_deg']:g} toolface {p['toolface_deg']:g} at {p['temp_c']:g} degC"
                + (f" x{int(p['count'])}" if p.get("count", 1) > 1 else "")
                for p in u.suggested_positions
            )
            done = "would" if u.resolved_by_suggestion else "would partly"
            out.append(f"  adding these positions {done} determine them: {pos}")
    out.append(f"  {'coefficient':<10} {'value':>15} {'std error':>11}")
    values = fit.coefficients.as_dict()
    for name, s in fit.std_dict.items():
        out.append(f"  {name:<10} {values[name]:>15.8g} {s:>11.3g}")
    return out
