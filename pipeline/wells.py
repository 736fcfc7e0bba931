"""Well files to positions and covariance under a named error model: what ``uncertainty`` and
``clearance`` share (cli.md, "Added: depth, deliverables, uncertainty and clearance").

The flags (``--model``, ``--azi-ref``, ``--convergence``, ``--cal`` and the references) and
:func:`well_from_file`, which reads a well file (:mod:`pipeline.files.well_file`) and evaluates
the model on it. ``--model tool`` is ISCWSA MWD Rev 5 with its sensor terms replaced by the
tool's own: the drift tracker's per-station sigmas where the survey CSV has them
(``b_A_mg_sigma`` ...), else the calibration's coefficient covariance (``--cal``, as
``pipeline calibrate`` writes it); it needs the survey CSV's toolface, G_L, H_L and dip.

A live run (``monitor``, ``replay``) takes offset wells and a model too (``--offsets``,
``--error-model``, :func:`pipeline.cliargs.add_offset_args`): :func:`live_clearance` reads
every offset file before the run starts (bad input names the file and row) and evaluates it
under the generic model (Rev 4 where ``--error-model rev4``, else Rev 5: an offset was surveyed
by another tool).

Grid azimuths (``--azi-ref grid``) give positions and covariance on the grid: the model is
evaluated in the grid frame with the magnetic azimuth ``AzG + convergence - declination``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, get_args

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import FloatArray
from estimators.errors import InputError, ReferenceValueError
from estimators.uncertainty import (
    ISCWSA_MODELS,
    STANDARD_GRAVITY_MS2,
    TOOL_BASE,
    CoefficientCovariance,
    ErrorModel,
    SourceTerms,
    StationAttitudes,
    SurveyReference,
    UncertainPath,
    WellUncertainty,
    calibration_sources,
    sensor_jacobian,
    tracker_sources,
    well_uncertainty,
)
from pipeline.cliargs import ERROR_MODELS, add_reference_args
from pipeline.files.calibration_file import load_calibration
from pipeline.files.well_file import AziRef, WellFile, read_well_file

MODELS = (*ISCWSA_MODELS, "tool")
TOOL_COLUMNS = ("gtf_deg", "gl_g", "hl_nt", "dip_deg")


def add_well_args(p: argparse.ArgumentParser) -> None:
    """The model, azimuth reference, calibration and reference flags of both commands."""
    p.add_argument(
        "--model",
        required=True,
        choices=MODELS,
        help="ISCWSA MWD Rev 4 or Rev 5 with their published magnitudes, or this tool's own "
        "(Rev 5 with the calibration's or the drift tracker's sensor errors)",
    )
    p.add_argument(
        "--azi-ref",
        choices=get_args(AziRef),
        default="true",
        help="north of the azimuths (default true; a survey CSV of ours: azi_true_deg)",
    )
    p.add_argument(
        "--convergence",
        type=float,
        default=0.0,
        metavar="DEG",
        help="grid convergence, deg: true azimuth = grid azimuth + convergence",
    )
    p.add_argument(
        "--cal",
        metavar="CAL.json",
        help="the calibration whose coefficient covariance --model tool uses "
        "(where the survey CSV has no drift tracker sigmas)",
    )
    add_reference_args(p)


@dataclass(frozen=True)
class Setting:
    """The model and references a command's flags name."""

    model_name: str
    azi_ref: AziRef
    reference: SurveyReference
    calibration: Calibration | None


def survey_reference(ref: Reference, declination_deg: float) -> SurveyReference:
    """The ISCWSA models need the field and dip: the reference flags give them."""
    if ref.field_nt is None or ref.dip_deg is None:
        raise ReferenceValueError(
            "the error models need the field and dip: --ref-field NT --ref-dip DEG, "
            "or --site LAT,LON --date YYYY-MM-DD"
        )
    return SurveyReference(
        ref.gravity_g * STANDARD_GRAVITY_MS2, ref.field_nt, ref.dip_deg, declination_deg
    )


def setting_from_args(args: argparse.Namespace, ref: Reference) -> Setting:
    offset = ref.declination_deg - (args.convergence if args.azi_ref == "grid" else 0.0)
    cal = load_calibration(args.cal) if args.cal else None
    return Setting(args.model, args.azi_ref, survey_reference(ref, offset), cal)


@dataclass(frozen=True)
class LiveClearance:
    """What a live run's clearance needs: the model's name (``MODELS``), the references, and
    each offset well by name (its file's, without the extension), in the order given."""

    model_name: str
    reference: SurveyReference
    offsets: dict[str, UncertainPath]


def live_clearance(args: argparse.Namespace, ref: Reference) -> LiveClearance | None:
    """``--offsets`` and ``--error-model`` read and checked (None where neither is given)."""
    if not args.offsets and args.error_model is None:
        return None
    model_name = ERROR_MODELS[args.error_model or "rev5"]
    reference = survey_reference(ref, ref.declination_deg)
    generic = model_name if model_name in ISCWSA_MODELS else "iscwsa-mwd-rev5"
    setting = Setting(generic, "true", reference, None)
    offsets: dict[str, UncertainPath] = {}
    for path in args.offsets:
        wf, well = well_from_file(path, setting, ref.declination_deg)
        if wf.name in offsets:
            raise InputError(f"two offset wells named {wf.name!r}: rename one", where=path)
        offsets[wf.name] = well.path()
    return LiveClearance(model_name, reference, offsets)


def well_from_file(
    path: str, setting: Setting, declination_deg: float
) -> tuple[WellFile, WellUncertainty]:
    """A well file and its well under the setting's model."""
    wf = read_well_file(path)
    azi = wf.azimuths(setting.azi_ref, declination_deg)
    model: ErrorModel
    extra: list[SourceTerms] = []
    if setting.model_name == "tool":
        model = TOOL_BASE
        extra = [_tool_sources(wf, azi, setting)]
    else:
        model = ISCWSA_MODELS[setting.model_name]
    return wf, well_uncertainty(
        wf.md_m, wf.inc_deg, azi, model, setting.reference, wf.tie_on_m, extra
    )


def _tool_sources(wf: WellFile, azi: FloatArray, setting: Setting) -> SourceTerms:
    """The tool's own sensor terms: the tracker's sigmas, else the calibration's covariance."""
    missing = [c for c in TOOL_COLUMNS if not wf.has(c)]
    if missing:
        raise InputError(
            f"--model tool needs a survey CSV with {', '.join(TOOL_COLUMNS)} "
            f"(this file has no {', '.join(missing)})",
            where=wf.path,
        )
    ours = wf.has("azi_true_deg") or setting.azi_ref == "magnetic"
    azi_mag = wf.azi_deg if ours else azi - setting.reference.declination_deg
    att = StationAttitudes.of(
        inc_deg=wf.inc_deg,
        azi_mag_deg=azi_mag,
        gtf_deg=wf.column("gtf_deg"),
        gl_g=wf.column("gl_g"),
        hl_nt=_filled(wf, "hl_nt", setting.reference.field_nt),
        dip_deg=_filled(wf, "dip_deg", setting.reference.dip_deg),
        temp_c=wf.column("temp_c") if wf.has("temp_c") else np.full(len(wf), np.nan),
    )
    jac = sensor_jacobian(
        att, setting.calibration, setting.reference.gravity_ms2 / STANDARD_GRAVITY_MS2
    )
    sigma = _tracker_sigmas(wf)
    if sigma is not None:
        # the survey CSV carries the sigmas alone: conservative (tracker_sources)
        return tracker_sources(jac, sigma[:, :, None] * np.eye(12) * sigma[:, None, :])
    cal = setting.calibration
    if cal is None:
        raise InputError(
            "--model tool needs the drift tracker's sigmas in the survey CSV "
            "(pipeline replay writes them) or --cal CAL.json with its coefficient covariance",
            where=wf.path,
        )
    return calibration_sources(jac, cal, _coefficient_covariances(cal), att.temp_c)


def _filled(wf: WellFile, name: str, value: float) -> FloatArray:
    """A survey column, the reference where it is empty (no magnetometers at a station)."""
    col = wf.column(name)
    return np.where(np.isnan(col), value, col)


def _tracker_sigmas(wf: WellFile) -> FloatArray | None:
    """The tracker's sigmas ``(n, 12)`` in g, nT and relative scale factor, or None."""
    from estimators.drift import BIAS_SCALE, SF_SCALE, STATE_NAMES  # noqa: PLC0415 - filterpy

    names = [f"{s}_sigma" for s in STATE_NAMES]
    if not wf.has(*names):
        return None
    sigma = np.stack([wf.column(n) for n in names], axis=1)
    empty = np.isnan(sigma).any(axis=1)
    if empty.any():
        k = int(np.flatnonzero(empty)[0])
        raise InputError("a drift tracker sigma is empty", where=wf.path, line=wf.lines[k])
    scale = np.concatenate([BIAS_SCALE, np.full(6, SF_SCALE)])
    out: FloatArray = sigma * scale
    return out


def _coefficient_covariances(cal: Calibration) -> list[CoefficientCovariance]:
    """The ``fit.<triad>.covariance`` of a calibration file (``pipeline calibrate``)."""
    fit: Any = cal.extra.get("fit")
    out = []
    for kind in ("accel", "mag"):
        cov = fit.get(kind, {}).get("covariance") if isinstance(fit, dict) else None
        if cov is None:
            continue
        try:
            out.append(
                CoefficientCovariance(
                    kind, tuple(cov["names"]), np.asarray(cov["matrix"], dtype=np.float64)
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"fit.{kind}.covariance is not usable: {exc}") from None
    if not out:
        raise InputError(
            "the calibration carries no coefficient covariance (fit.accel.covariance, "
            "written by pipeline calibrate): --model tool has no sensor errors to use"
        )
    return out


__all__ = [
    "MODELS",
    "LiveClearance",
    "Setting",
    "add_well_args",
    "live_clearance",
    "setting_from_args",
    "survey_reference",
    "well_from_file",
]
