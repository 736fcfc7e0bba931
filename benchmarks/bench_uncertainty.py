"""The error models and the separation factor against welleng on the same wells, in one run.

``uncertainty``: a well's positions and total north-east-vertical covariance at every station
(:func:`estimators.uncertainty.well_uncertainty`) against welleng's ``Survey`` with the same
ISCWSA model, at 48, 400 and 10,000 stations. ``clearance``: one reference well against 100
offset wells, the covariances of every well already computed on both sides (the clearance step
alone: :func:`estimators.uncertainty.separation` against welleng's ``IscwsaClearance``), at 48 and
400 stations a well. Equal results: Rev 4 (where welleng and we agree to rounding, Rev 5 differs
at the tie-on, ``tests/test_uncertainty_models.py``) gives the largest relative difference of
the covariance and of the separation factors, shown in each row's name.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable

import numpy as np
from welleng.clearance import IscwsaClearance
from welleng.survey import Survey, SurveyHeader

from benchmarks.harness import Row, best_of
from estimators.core.sensor_model import FloatArray
from estimators.uncertainty import (
    ISCWSA_MWD_REV4,
    ISCWSA_MWD_REV5,
    ClearanceRule,
    ErrorModel,
    SurveyReference,
    WellUncertainty,
    separation,
    well_uncertainty,
)

REFERENCE = SurveyReference(9.80665, 48000.0, 60.0, 3.0)
WELLENG_NAME = {ISCWSA_MWD_REV4.name: "ISCWSA MWD Rev4", ISCWSA_MWD_REV5.name: "ISCWSA MWD Rev5.11"}
RULE = ClearanceRule()  # k 3.5, surface margin 0.3 m, projection ahead 0.5 m, no radii
N_OFFSETS = 100
TOTAL_MD_M = 4000.0


def _header() -> SurveyHeader:
    return SurveyHeader(
        latitude=50.0,
        longitude=2.0,
        b_total=REFERENCE.field_nt,
        dip=REFERENCE.dip_deg,
        declination=REFERENCE.declination_deg,
        G=REFERENCE.gravity_ms2,
        azi_reference="true",
        deg=True,
    )


def _well(n: int, kick_m: float, azi0_deg: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Vertical to ``kick_m``, then building to 80 deg while turning: ``n`` stations to TD."""
    md = np.linspace(0.0, TOTAL_MD_M, n)
    inc = np.clip((md - kick_m) * (80.0 / 2000.0), 0.0, 80.0)
    azi = np.where(md < kick_m, 0.0, np.mod(azi0_deg + (md - kick_m) / 40.0, 360.0))
    return md, inc, azi


def _theirs(
    md: FloatArray,
    inc: FloatArray,
    azi: FloatArray,
    model: ErrorModel,
    tie_on_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Survey:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # welleng's own deprecation noise
        return Survey(
            md=md,
            inc=inc,
            azi=azi,
            header=_header(),
            error_model=WELLENG_NAME[model.name],
            start_nev=list(tie_on_m),
            radius=0.0,
        )


def _rel_diff(ours: FloatArray, theirs: FloatArray) -> float:
    """Largest difference relative to each station's largest element (the tie-on left out)."""
    scale = np.abs(theirs[1:]).reshape(len(theirs) - 1, -1).max(axis=1)
    diff = np.abs(ours[1:] - theirs[1:]).reshape(len(theirs) - 1, -1).max(axis=1)
    return float((diff / scale).max())


def _uncertainty_rows(n: int, model: ErrorModel, repeat: int) -> Iterable[Row]:
    md, inc, azi = _well(n, 500.0, 300.0)
    ours = well_uncertainty(md, inc, azi, model, REFERENCE)
    theirs = _theirs(md, inc, azi, model).cov_nev
    assert theirs is not None
    equal = f"; cov to {_rel_diff(ours.cov_nev, theirs):.0e}" if model is ISCWSA_MWD_REV4 else ""
    yield Row(
        f"uncertainty {model.name}, {n} stations{equal}",
        best_of(lambda: well_uncertainty(md, inc, azi, model, REFERENCE), repeat),
        "welleng Survey",
        best_of(lambda: _theirs(md, inc, azi, model), repeat),
        goal="< 1",
    )


def _offsets(n: int) -> list[tuple[tuple[float, float, float], FloatArray, FloatArray, FloatArray]]:
    """Offset wells on a ring of slots around the reference's, each kicking off and turning its
    own way."""
    wells = []
    for k in range(N_OFFSETS):
        a = 2.0 * np.pi * k / N_OFFSETS
        slot = (8.0 * np.cos(a), 8.0 * np.sin(a), 0.0)
        md, inc, azi = _well(n, 400.0 + 5.0 * k, 360.0 * k / N_OFFSETS)
        wells.append((slot, md, inc, azi))
    return wells


def _clearance_rows(n: int, repeat_theirs: int) -> Iterable[Row]:
    model = ISCWSA_MWD_REV4
    md, inc, azi = _well(n, 500.0, 45.0)
    ref = well_uncertainty(md, inc, azi, model, REFERENCE)
    ref_theirs = _theirs(md, inc, azi, model)
    offsets = _offsets(n)
    ours_wells = [well_uncertainty(m, i, a, model, REFERENCE, s) for s, m, i, a in offsets]
    theirs_wells = [_theirs(m, i, a, model, s) for s, m, i, a in offsets]

    def ours() -> list[FloatArray]:
        return [_sf(ref, w) for w in ours_wells]

    def theirs() -> list[FloatArray]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [
                np.asarray(
                    IscwsaClearance(  # type: ignore[no-untyped-call]
                        ref_theirs, w, k=RULE.k, sigma_pa=RULE.sigma_pa_m, Sm=RULE.surface_margin_m,
                        minimize_sf=False,
                    ).sf
                )
                for w in theirs_wells
            ]  # fmt: skip

    sf_ours, sf_theirs = np.array(ours()), np.array(theirs())
    equal = float((np.abs(sf_ours - sf_theirs) / np.abs(sf_theirs)).max())
    yield Row(
        f"clearance 1 reference x {N_OFFSETS} offsets, {n} stations each; SF to {equal:.0e}",
        best_of(ours, 3),
        "welleng IscwsaClearance",
        best_of(theirs, repeat_theirs),
        goal="< 1",
    )


def _sf(ref: WellUncertainty, offset: WellUncertainty) -> FloatArray:
    return separation(ref.position_m, ref.cov_nev, offset.path(), RULE).sf


def rows() -> Iterable[Row]:
    for n, repeat in ((48, 5), (400, 5), (10_000, 2)):
        yield from _uncertainty_rows(n, ISCWSA_MWD_REV4, repeat)
    yield from _uncertainty_rows(10_000, ISCWSA_MWD_REV5, 2)
    yield from _clearance_rows(48, 2)
    yield from _clearance_rows(400, 1)
