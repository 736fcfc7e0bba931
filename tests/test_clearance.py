"""The ISCWSA separation factor: hand-worked cases and welleng's ``IscwsaClearance``.

Hand-worked: two parallel vertical wells (the covariance of one systematic inclination error,
worked out by hand), two crossing wells (the closest point and its distance by geometry, the
covariance of the depth reference error alone, exactly 0.35 m along the vertical well), and an
offset sharing the surface location (centres together: no direction, SF from the margins alone).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from welleng.clearance import IscwsaClearance
from welleng.survey import Survey

from estimators.core.sensor_model import FloatArray
from estimators.core.wellpath import minimum_curvature
from estimators.uncertainty import (
    ISCWSA_MWD_REV4,
    ISCWSA_MWD_REV5,
    ClearanceRule,
    ErrorModel,
    PathGeometry,
    SurveyReference,
    closest_points,
    separation,
    well_uncertainty,
)
from estimators.uncertainty.closest_approach import _arcs
from tests.welleng_oracle import welleng_header

REFERENCE = SurveyReference(9.80665, 48000.0, 60.0, 3.0)
RULE = ClearanceRule()  # k 3.5, margin 0.3 m, projection ahead 0.5 m
ONLY_DRFR = ISCWSA_MWD_REV4.without([c for c in ISCWSA_MWD_REV4.codes if c != "DRFR"], "DRFR")
ONLY_XYM3 = ISCWSA_MWD_REV4.without([c for c in ISCWSA_MWD_REV4.codes if c != "XYM3"], "XYM3")
XYM3_RAD = math.radians(0.1)
EXACT = 1e-12


def _vertical(md: FloatArray) -> tuple[FloatArray, FloatArray]:
    return np.zeros(md.size), np.zeros(md.size)


def test_parallel_vertical_wells() -> None:
    """10 m apart, both with one systematic inclination error of 0.1 deg (XYM3 at vertical,
    azimuth 0): it tilts each well north, so at MD D the north sigma is 0.1 deg x (D - 15 m)
    (Rev 4: the first 30 m interval takes half of it, its tie-on end being exact)."""
    md = np.arange(0.0, 1501.0, 30.0)
    inc, azi = _vertical(md)
    ref = well_uncertainty(md, inc, azi, ONLY_XYM3, REFERENCE)
    off = well_uncertainty(md, inc, azi, ONLY_XYM3, REFERENCE, tie_on_m=(10.0, 0.0, 0.0))
    rule = ClearanceRule(reference_radius_m=0.1, offset_radius_m=0.2)
    sep = separation(ref.position_m, ref.cov_nev, off.path(), rule)
    sigma_n = XYM3_RAD * np.maximum(md - 15.0, 0.0)
    np.testing.assert_allclose(np.sqrt(ref.cov_nev[:, 0, 0]), sigma_n, rtol=1e-12, atol=1e-15)
    want = (10.0 - 0.1 - 0.2 - 0.3) / (3.5 * np.sqrt(2 * sigma_n**2 + 0.5**2))
    np.testing.assert_allclose(sep.sf, want, rtol=EXACT)
    np.testing.assert_allclose(sep.ctc_m, 10.0, rtol=EXACT)
    np.testing.assert_allclose(sep.offset_md_m, md, atol=1e-9)


def test_crossing_wells() -> None:
    """A horizontal offset running north through the vertical reference at TVD 500 m: from a
    reference station at TVD d its closest point is the crossing, |d - 500| away; the depth
    reference error (0.35 m, random) is along each well, so across the line between them only
    the vertical reference's counts."""
    md_r = np.arange(0.0, 1001.0, 50.0)
    inc_r, azi_r = _vertical(md_r)
    ref = well_uncertainty(md_r, inc_r, azi_r, ONLY_DRFR, REFERENCE)
    md_o = np.arange(0.0, 1001.0, 50.0)
    off = well_uncertainty(
        md_o,
        np.full(md_o.size, 90.0),
        np.zeros(md_o.size),
        ONLY_DRFR,
        REFERENCE,
        (-400.0, 0.0, 500.0),
    )
    sep = separation(ref.position_m, ref.cov_nev, off.path(), RULE)
    d = np.abs(md_r - 500.0)
    away = d > 0
    np.testing.assert_allclose(sep.ctc_m, d, atol=1e-9)
    np.testing.assert_allclose(sep.offset_md_m, 400.0, atol=1e-9)
    sigma_v = np.where(md_r > 0, 0.35, 0.0)  # the tie-on is exact
    want = (d - 0.3) / (3.5 * np.sqrt(sigma_v**2 + 0.25))
    np.testing.assert_allclose(sep.sf[away], want[away], rtol=EXACT)
    assert sep.sf[~away] == pytest.approx(-0.3 / (3.5 * 0.5))


def test_an_offset_sharing_the_surface_location() -> None:
    """Both from one slot; the offset kicks off at 300 m. Where the centres coincide there is
    no direction: SF = -(margin) / (k sigma_pa); below the kick-off the wells part."""
    md = np.arange(0.0, 1201.0, 30.0)
    inc, azi = _vertical(md)
    inc_o = np.clip((md - 300.0) / 10.0, 0.0, 40.0)
    ref = well_uncertainty(md, inc, azi, ISCWSA_MWD_REV5, REFERENCE)
    off = well_uncertainty(md, inc_o, np.full(md.size, 120.0), ISCWSA_MWD_REV5, REFERENCE)
    sep = separation(ref.position_m, ref.cov_nev, off.path(), RULE)
    shared = md <= 300.0
    np.testing.assert_allclose(sep.ctc_m[shared], 0.0, atol=1e-9)
    np.testing.assert_allclose(sep.offset_md_m[shared], md[shared], atol=1e-9)
    np.testing.assert_allclose(sep.sf[shared], -0.3 / 1.75, rtol=EXACT)
    assert np.all(np.diff(sep.ctc_m[~shared]) > 0)  # parting
    assert sep.sf[-1] > 1.0


def test_the_closest_point_of_an_arc_is_found_between_stations() -> None:
    """A quarter circle of radius 100 m in the north-vertical plane, from straight down to due
    north, centre (100, 0, 0): from the centre every point is 100 m away; from a point beyond the
    arc, the closest point is where the ray from the centre crosses it."""
    md = np.array([0.0, 50.0 * np.pi])  # a quarter of a 100 m circle
    path = PathGeometry.of(md, [[0.0, 0.0, 0.0], [100.0, 0.0, 100.0]], [0.0, np.pi / 2], [0.0, 0.0])
    # the arc is centre + 100 (-cos a, 0, sin a), MD 100 a; a point 200 m out on that ray
    q = np.array([[100.0 - 200.0 * np.cos(a), 0.0, 200.0 * np.sin(a)] for a in (0.3, 0.9)])
    cp = closest_points(path, np.vstack([q, [[100.0, 0.0, 0.0]]]))
    want_md = 100.0 * np.array([0.3, 0.9])
    np.testing.assert_allclose(cp.md_m[:2], want_md, atol=1e-9)
    np.testing.assert_allclose(cp.distance_m, [100.0, 100.0, 100.0], atol=1e-9)


def test_the_pruned_search_finds_what_trying_every_interval_finds() -> None:
    """Oracle: the closest point over every interval of a wandering well (uneven course
    lengths, doglegs to 12 deg, a long tangent) for points near it, far from it and beyond its
    ends; the interval, MD and distance must be the same."""
    rng = np.random.default_rng(7)
    dmd = rng.uniform(5.0, 60.0, 300)
    dmd[120] = 900.0  # one long tangent widens the candidate ball, never loses the answer
    md = np.concatenate([[0.0], np.cumsum(dmd)])
    inc = np.clip(np.cumsum(rng.normal(0.0, 4.0, md.size)) + 30.0, 0.0, 120.0)
    azi = np.mod(np.cumsum(rng.normal(0.0, 6.0, md.size)), 360.0)
    p = minimum_curvature(md, inc, azi)
    pos = np.stack([p.north_m, p.east_m, p.tvd_m], axis=1)
    path = PathGeometry.of(md, pos, np.radians(inc), np.radians(azi))
    near = pos[rng.integers(0, md.size, 150)] + rng.normal(0.0, 20.0, (150, 3))
    far = rng.uniform(-5000.0, 5000.0, (100, 3))
    points = np.vstack([near, far, pos[0] - [0, 0, 300.0], pos[-1] + 300.0 * path.tangent[-1]])
    got = closest_points(path, points)
    x, d2 = _arcs(path, points, np.arange(md.size - 1))
    best = np.argmin(d2, axis=1)
    np.testing.assert_allclose(got.distance_m, np.sqrt(d2[np.arange(len(points)), best]), atol=1e-6)
    same = got.interval == best  # a tie between intervals may pick either: same distance
    np.testing.assert_allclose(got.md_m[same], md[best[same]] + x[same, best[same]], atol=1e-6)
    assert same.mean() > 0.95


# Rev 4: the same covariances to rounding, so the same factors. Rev 5: welleng 0.30 (ISCWSA
# definition 5.13) gives the tie-on's DRFR a variance, which its linear interpolation carries
# into the offset's first interval (and rounds the XCL tortuosity): within 1e-3.
@pytest.mark.parametrize(
    ("model", "name", "rtol"),
    [(ISCWSA_MWD_REV4, "ISCWSA MWD Rev4", 1e-10), (ISCWSA_MWD_REV5, "ISCWSA MWD Rev5.11", 1e-3)],
)
def test_against_wellengs_iscwsa_clearance(model: ErrorModel, name: str, rtol: float) -> None:
    md = np.arange(0.0, 2401.0, 30.0)
    inc_r, azi_r = np.clip((md - 500.0) / 15.0, 0.0, 60.0), np.full(md.size, 45.0)
    inc_o = np.clip((md - 800.0) / 20.0, 0.0, 50.0)
    azi_o = np.where(md < 800.0, 0.0, np.mod(60.0 + (md - 800.0) / 30.0, 360.0))
    tie = (40.0, -25.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = Survey(
            md=md,
            inc=inc_r,
            azi=azi_r,
            header=welleng_header(REFERENCE),
            error_model=name,
            radius=0.0,
        )
        o = Survey(
            md=md,
            inc=inc_o,
            azi=azi_o,
            header=welleng_header(REFERENCE),
            error_model=name,
            start_nev=list(tie),
            radius=0.0,
        )
        theirs = IscwsaClearance(  # type: ignore[no-untyped-call]
            r, o, k=3.5, sigma_pa=0.5, Sm=0.3, minimize_sf=False
        )
    ref = well_uncertainty(md, inc_r, azi_r, model, REFERENCE)
    off = well_uncertainty(md, inc_o, azi_o, model, REFERENCE, tie)
    ours = separation(ref.position_m, ref.cov_nev, off.path(), RULE)
    np.testing.assert_allclose(ours.ctc_m, theirs.distance_cc, atol=1e-9)
    np.testing.assert_allclose(ours.offset_md_m, theirs.off.md, atol=1e-6)
    np.testing.assert_allclose(ours.sf, theirs.sf, rtol=rtol)
    assert ours.sf.min() < 25.0  # the wells come close enough for the factor to matter
