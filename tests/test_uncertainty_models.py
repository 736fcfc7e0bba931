"""The ISCWSA MWD error models against ISCWSA's own example, welleng, and independent checks.

- Rev 5: every source and the total of ISCWSA example well 1 at every depth the example lists,
  within 1e-6 relative (1e-9 m^2 where the value is near zero).
- Rev 4: the Rev 4 example's diagnostic data (given to 4 decimals) and welleng's Rev 4 on a well
  of our own, source by source.
- The propagation itself against a Monte Carlo of the same error sources through minimum
  curvature; station by station against the batch; the HLA frame against a rotation.
- The tool's own sensor terms (through the project's survey maths) against ISCWSA's published
  toolface-independent weighting functions: equal at every toolface for the biases, equal on
  average over toolface for the scale factors, as ISCWSA derived them.
"""

from __future__ import annotations

import json
import warnings
from typing import Any

import numpy as np
import pytest

from estimators.core.sensor_model import FloatArray
from estimators.core.wellpath import minimum_curvature
from estimators.uncertainty import (
    ISCWSA_MWD_REV4,
    ISCWSA_MWD_REV5,
    ErrorModel,
    IncrementalCovariance,
    SourceTerms,
    StationAttitudes,
    Stations,
    SurveyReference,
    evaluate,
    hla_sigmas,
    nev_to_hla,
    position_covariance,
    sensor_jacobian,
    source_covariances,
    total_covariance,
    tracker_sources,
    well_uncertainty,
)
from estimators.uncertainty.models import SENSOR_SOURCES
from tests.conftest import ROOT

DATA = ROOT / "tests" / "data" / "iscwsa"
REL_TOL = 1e-6  # the issue's: every source and the total
NEAR_ZERO_M2 = 1e-9
ROUNDED_ABS_M2 = 5e-5  # the Rev 4 data's 4 decimals
ROUNDED_REL = 1e-3
WELLENG_REL = 1e-9
# welleng's XCL tortuosity is 0.000572615 rad/m, the workbooks' 1 deg / 100 ft rounded (7e-7)
WELLENG_XCL_REL = 1e-6
ELEMENTS = ("nn", "ee", "vv", "ne", "nv", "ev")
_IJ = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _example(name: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((DATA / name).read_text())
    return data


def _reference(header: dict[str, Any]) -> SurveyReference:
    return SurveyReference(
        header["G"],
        header["b_total"],
        float(np.degrees(header["dip"])),
        float(np.degrees(header["declination"])),
    )


def _example_covariances(
    model: ErrorModel, example: dict[str, Any], total: str
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Every source's covariance on the example well, the TVD as its workbook has it."""
    s = example["survey"]
    ref = _reference(example["header"])
    # the workbooks' well-path sheet gives TVD to 0.01 m
    tvd = np.round(minimum_curvature(s["md"], s["inc"], s["azi"]).tvd_m, 2)
    v = evaluate(model, Stations.build(s["md"], s["inc"], s["azi"], tvd, ref), ref)
    by_source = dict(zip(v.terms.codes, source_covariances(v), strict=True))
    by_source[total] = total_covariance(v)
    return np.asarray(s["md"], dtype=np.float64), by_source


def _compare(
    example: dict[str, Any], md: FloatArray, cov: dict[str, FloatArray]
) -> tuple[list[str], float]:
    """(cells beyond tolerance, worst relative error) against the example's diagnostics."""
    vd, bad, worst = example["vd"], [], 0.0
    for row, (depth, source) in enumerate(zip(vd["md"], vd["source"], strict=True)):
        c = cov[source][int(np.flatnonzero(md == depth)[0])]
        for name, (i, j) in zip(ELEMENTS, _IJ, strict=True):
            want, got = float(vd[name][row]), float(c[i, j])
            if abs(want) <= NEAR_ZERO_M2:
                ok = abs(got - want) <= NEAR_ZERO_M2
            else:
                rel = abs(got - want) / abs(want)
                worst = max(worst, rel)
                ok = rel <= REL_TOL
            if not ok:
                bad.append(f"MD {depth} {source} {name}: {got!r} against {want!r}")
    return bad, worst


def test_rev5_reproduces_every_source_of_iscwsa_example_1(report: Any) -> None:
    example = _example("iscwsa1_mwd_rev5.json")
    md, cov = _example_covariances(ISCWSA_MWD_REV5, example, "TOTAL")
    bad, worst = _compare(example, md, cov)
    sources = sorted(set(example["vd"]["source"]) - {"TOTAL"})
    assert sources == sorted(ISCWSA_MWD_REV5.codes)
    report(
        f"ISCWSA MWD Rev 5, example well 1: {len(sources)} sources and the total at "
        f"{len(set(example['vd']['md']))} depths, worst relative error {worst:.1e} "
        f"(tolerance {REL_TOL:g})"
    )
    assert not bad, "\n".join(bad[:10])


def test_rev4_reproduces_the_rev4_example_to_its_four_decimals() -> None:
    example = _example("iscwsa1_mwd_rev4.json")
    md, cov = _example_covariances(ISCWSA_MWD_REV4, example, "Totals")
    vd = example["vd"]
    assert sorted(set(vd["source"]) - {"Totals"}) == sorted(ISCWSA_MWD_REV4.codes)
    bad = []
    for row, (depth, source) in enumerate(zip(vd["md"], vd["source"], strict=True)):
        c = cov[source][int(np.flatnonzero(md == depth)[0])]
        for name, (i, j) in zip(ELEMENTS, _IJ, strict=True):
            want, got = float(vd[name][row]), float(c[i, j])
            if abs(got - want) > ROUNDED_ABS_M2 and abs(got - want) > ROUNDED_REL * abs(want):
                bad.append(f"MD {depth} {source} {name}: {got!r} against {want!r}")
    assert not bad, "\n".join(bad[:10])


def _well_of_our_own() -> tuple[FloatArray, FloatArray, FloatArray]:
    """Vertical to 600 m, then building to 85 deg while turning through north and past 90 deg."""
    md = np.arange(0.0, 3001.0, 30.0)
    inc = np.clip((md - 600.0) / 20.0, 0.0, 85.0)
    azi = np.where(md < 600.0, 0.0, np.mod(300.0 + (md - 600.0) / 12.0, 360.0))
    return md, inc, azi


REFERENCE = SurveyReference(9.80665, 48000.0, 60.0, 3.0)


@pytest.mark.parametrize(
    ("model", "welleng_name"),
    [(ISCWSA_MWD_REV4, "ISCWSA MWD Rev4"), (ISCWSA_MWD_REV5, "ISCWSA MWD Rev5.11")],
)
def test_every_source_matches_welleng_on_a_well_of_our_own(
    model: ErrorModel, welleng_name: str
) -> None:
    """Station 0 left out: welleng 0.30 (ISCWSA definition 5.13) gives the tie-on DRFR's
    variance, where the ISCWSA example workbooks, which we follow, hold the tie-on exact."""
    from welleng.survey import Survey

    from tests.welleng_oracle import welleng_header

    md, inc, azi = _well_of_our_own()
    header = welleng_header(REFERENCE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = Survey(md=md, inc=inc, azi=azi, header=header, error_model=welleng_name)
    ours = well_uncertainty(md, inc, azi, model, REFERENCE)
    np.testing.assert_allclose(
        ours.position_m, np.c_[theirs.n, theirs.e, theirs.tvd], rtol=0, atol=1e-9
    )
    v = evaluate(model, ours.stations, REFERENCE)
    ours_by_source = dict(zip(v.terms.codes, source_covariances(v), strict=True))
    assert theirs.err is not None
    theirs_by_source = {k: e.cov_NEV for k, e in theirs.err.errors.errors.items()}
    assert set(theirs_by_source) == set(ours_by_source)
    for code, c in theirs_by_source.items():
        tol = WELLENG_XCL_REL if code.startswith("XCL") else WELLENG_REL
        scale = float(np.abs(c[1:]).max())
        np.testing.assert_allclose(
            ours_by_source[code][1:], c[1:], rtol=0, atol=tol * scale, err_msg=code
        )


def _draw_errors(
    model: ErrorModel, st: Stations, ref: SurveyReference, rng: np.random.Generator, n: int
) -> FloatArray:
    """Survey errors (dD, dI, dA) ``(n, k, 3)`` drawn from the model's own sources."""
    terms = SourceTerms.of_model(model, st, ref)
    z = rng.standard_normal((n, len(terms.codes), len(st)))
    z[:, ~terms.random] = z[:, ~terms.random, :1]  # systematic: one draw over the well
    dp: FloatArray = np.einsum("dsk,skc->dkc", z, terms.w)
    dp[:, :, 2] /= np.sin(st.inc_rad)  # back from sin(I) dA
    dp[:, 0] = 0.0  # the tie-on
    return dp


def test_the_propagation_agrees_with_a_monte_carlo_of_its_sources() -> None:
    """Errors drawn from the model's survey sources (not XCL, which act on the position),
    applied to the stations and the well recomputed by minimum curvature: the sample covariance
    at the last station is the model's within the sampling error."""
    model = ISCWSA_MWD_REV5.without(("XCLA", "XCLH"), "Rev 5 survey sources")
    md = np.arange(0.0, 2101.0, 30.0)
    inc = np.clip(5.0 + md / 30.0, 0.0, 75.0)
    azi = np.mod(40.0 + md / 40.0, 360.0)
    st = Stations.build(md, inc, azi, minimum_curvature(md, inc, azi).tvd_m, REFERENCE)
    rng = np.random.default_rng(14)
    draws = 4000
    dp = _draw_errors(model, st, REFERENCE, rng, draws)
    base = minimum_curvature(md, inc, azi)
    ends = []
    for d in dp:
        p = minimum_curvature(md + d[:, 0], inc + np.degrees(d[:, 1]), azi + np.degrees(d[:, 2]))
        ends.append(
            [
                p.north_m[-1] - base.north_m[-1],
                p.east_m[-1] - base.east_m[-1],
                p.tvd_m[-1] - base.tvd_m[-1],
            ]
        )
    sample = np.cov(np.asarray(ends).T)
    model_cov = position_covariance(model, st, REFERENCE)[-1]
    # each variance within 4 standard errors (sqrt(2 / N) relative) of the sample's
    for i in range(3):
        assert abs(sample[i, i] / model_cov[i, i] - 1.0) < 4 * np.sqrt(2.0 / draws)
    sd = np.sqrt(np.diag(model_cov))
    corr_gap = np.abs(sample / np.outer(sd, sd) - model_cov / np.outer(sd, sd))
    assert corr_gap.max() < 4 * np.sqrt(1.0 / draws) * 2


@pytest.mark.parametrize("model", [ISCWSA_MWD_REV4, ISCWSA_MWD_REV5])
def test_station_by_station_equals_the_batch(model: ErrorModel) -> None:
    md, inc, azi = _well_of_our_own()
    tvd = minimum_curvature(md, inc, azi).tvd_m
    st = Stations.build(md, inc, azi, tvd, REFERENCE)
    rng = np.random.default_rng(3)
    att = StationAttitudes.of(
        inc_deg=inc,
        azi_mag_deg=azi - REFERENCE.declination_deg,
        gtf_deg=rng.uniform(0, 360, md.size),
        gl_g=np.ones(md.size),
        hl_nt=np.full(md.size, REFERENCE.field_nt),
        dip_deg=np.full(md.size, REFERENCE.dip_deg),
        temp_c=np.full(md.size, 30.0),
    )
    sigma = np.abs(rng.normal(1.0, 0.2, (md.size, 12))) * np.r_[[4e-4] * 3, [50.0] * 3, [5e-4] * 6]
    tool = tracker_sources(sensor_jacobian(att), sigma[:, :, None] * np.eye(12) * sigma[:, None, :])
    batch = position_covariance(model, st, REFERENCE, [tool])
    live = IncrementalCovariance(model, REFERENCE)
    one_by_one = np.array(
        [
            live.add(
                m,
                i,
                a,
                t,
                SourceTerms(tool.codes, tool.propagation, tool.acts_on, tool.w[:, k : k + 1]),
            )
            for k, (m, i, a, t) in enumerate(zip(md, inc, azi, tvd, strict=True))
        ]
    )
    np.testing.assert_allclose(one_by_one, batch, rtol=1e-12, atol=1e-12 * np.abs(batch).max())
    assert live.count == md.size


def test_hla_sigmas_are_the_covariance_in_the_borehole_frame() -> None:
    rng = np.random.default_rng(5)
    inc, azi = rng.uniform(0, np.pi, 50), rng.uniform(0, 2 * np.pi, 50)
    sig = rng.uniform(0.5, 9.0, (50, 3))
    T = nev_to_hla(inc, azi)
    assert np.allclose(np.einsum("nij,nkj->nik", T, T), np.eye(3))  # orthonormal
    # the along-hole axis is the borehole's direction, highside is up the hole's plane
    t = np.stack([np.sin(inc) * np.cos(azi), np.sin(inc) * np.sin(azi), np.cos(inc)], axis=-1)
    assert np.allclose(T[:, 2], t)
    assert np.all(T[:, 0, 2] <= 1e-12)  # highside points up (V is down)
    cov = np.einsum("nai,na,naj->nij", T, sig**2, T)  # HLA-diagonal covariance in NEV
    np.testing.assert_allclose(hla_sigmas(cov, inc, azi), sig, rtol=1e-12)


def _attitudes(inc: FloatArray, azi: FloatArray, tf: FloatArray) -> StationAttitudes:
    n = inc.size
    return StationAttitudes.of(
        inc_deg=inc,
        azi_mag_deg=azi,
        gtf_deg=tf,
        gl_g=np.ones(n),
        hl_nt=np.full(n, 46639.0),
        dip_deg=np.full(n, 49.01),
        temp_c=np.full(n, 30.0),
    )


SITE = SurveyReference(9.80665, 46639.0, 49.01, 0.0)
BIAS_TERMS = {
    "accelerometer": (("ABXY-TI1S", "ABXY-TI2S", "ABZ"), slice(0, 3), 0.004 / 9.80665),
    "magnetometer": (("MBXY-TI1S", "MBXY-TI2S", "MBZ"), slice(3, 6), 70.0),
}
SCALE_TERMS = {
    "accelerometer": (("ASXY-TI1S", "ASXY-TI2S", "ASXY-TI3S", "ASZ"), slice(6, 9), 0.0005),
    "magnetometer": (("MSXY-TI1S", "MSXY-TI2S", "MSXY-TI3S", "MSZ"), slice(9, 12), 0.0016),
}
JACOBIAN_REL = 1e-7  # central differences in the survey maths


def _iscwsa_angles(codes: tuple[str, ...], st: Stations) -> FloatArray:
    """The (dI, dA) covariance ``(n, 2, 2)`` of ISCWSA's terms at each station."""
    out = np.zeros((len(st), 2, 2))
    for s in SENSOR_SOURCES:
        if s.code in codes:
            w = s.magnitude * s.weighting(st, SITE)[:, 1:]
            w[:, 1] /= np.sin(st.inc_rad)
            out += w[:, :, None] * w[:, None, :]
    return out


def _tool_angles(att: StationAttitudes, states: slice, sigma: float) -> FloatArray:
    J = sensor_jacobian(att).J[:, :, states] * sigma
    out: FloatArray = np.einsum("nai,nbi->nab", J, J)
    return out


@pytest.mark.parametrize("triad", list(BIAS_TERMS))
def test_the_tools_bias_terms_are_iscwsas_at_every_toolface(triad: str) -> None:
    codes, states, sigma = BIAS_TERMS[triad]
    rng = np.random.default_rng(11)
    n = 500
    inc, azi, tf = rng.uniform(3, 177, n), rng.uniform(0, 360, n), rng.uniform(0, 360, n)
    st = Stations.build(np.arange(n) * 30.0, inc, azi, np.zeros(n), SITE)
    want, got = _iscwsa_angles(codes, st), _tool_angles(_attitudes(inc, azi, tf), states, sigma)
    np.testing.assert_allclose(got, want, rtol=0, atol=JACOBIAN_REL * np.abs(want).max())


@pytest.mark.parametrize("triad", list(SCALE_TERMS))
def test_the_tools_scale_factor_terms_average_to_iscwsas_over_toolface(triad: str) -> None:
    codes, states, sigma = SCALE_TERMS[triad]
    rng = np.random.default_rng(12)
    tf = np.linspace(0.0, 360.0, 360, endpoint=False)
    for inc0, azi0 in rng.uniform((3, 0), (177, 360), (6, 2)):
        inc, azi = np.full(tf.size, inc0), np.full(tf.size, azi0)
        st = Stations.build(np.arange(tf.size) * 30.0, inc, azi, np.zeros(tf.size), SITE)
        want = _iscwsa_angles(codes, st).mean(axis=0)
        got = _tool_angles(_attitudes(inc, azi, tf), states, sigma)
        np.testing.assert_allclose(
            got.mean(axis=0), want, rtol=0, atol=JACOBIAN_REL * np.abs(want).max()
        )
        # and at one toolface it is not the average: the tool's terms know the toolface
        assert np.abs(got - want).max() > 0.1 * np.abs(want).max()
