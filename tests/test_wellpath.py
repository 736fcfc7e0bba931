"""Minimum curvature against the ISCWSA example well #1 and against welleng over every station."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from estimators.core.wellpath import minimum_curvature

TD_TOL_M = 0.01
WELLENG_TOL_M = 1e-6


def _iscwsa(public_data: Path) -> dict[str, list[float]]:
    data: dict[str, list[float]] = json.loads(
        (public_data / "iscwsa" / "iscwsa1_mwd_rev5.json").read_text()
    )["survey"]
    return data


def test_iscwsa_well_1_at_td(public_data: Path) -> None:
    s = _iscwsa(public_data)
    p = minimum_curvature(s["md"], s["inc"], s["azi"])
    assert p.md_m[-1] == 8000.0
    assert p.north_m[-1] == pytest.approx(1530.73, abs=TD_TOL_M)
    assert p.east_m[-1] == pytest.approx(5712.75, abs=TD_TOL_M)
    assert p.tvd_m[-1] == pytest.approx(3521.06, abs=TD_TOL_M)


def test_matches_welleng_at_every_station(public_data: Path) -> None:
    welleng_survey = pytest.importorskip("welleng.survey")
    s = _iscwsa(public_data)
    ours = minimum_curvature(s["md"], s["inc"], s["azi"])
    theirs = welleng_survey.Survey(
        md=np.array(s["md"]), inc=np.array(s["inc"]), azi=np.array(s["azi"]), deg=True
    )
    np.testing.assert_allclose(ours.north_m, theirs.n, atol=WELLENG_TOL_M)
    np.testing.assert_allclose(ours.east_m, theirs.e, atol=WELLENG_TOL_M)
    np.testing.assert_allclose(ours.tvd_m, theirs.tvd, atol=WELLENG_TOL_M)


def test_circular_arc_is_exact() -> None:
    """A constant build in a vertical plane is a circle: positions are known in closed form."""
    radius = 1000.0
    theta = np.linspace(0, np.pi / 2, 31)
    p = minimum_curvature(radius * theta, np.degrees(theta), np.zeros_like(theta))
    np.testing.assert_allclose(p.north_m, radius * (1 - np.cos(theta)), atol=1e-9)
    np.testing.assert_allclose(p.tvd_m, radius * np.sin(theta), atol=1e-9)
    dls = np.degrees(theta[1] - theta[0]) / (radius * (theta[1] - theta[0])) * 30
    np.testing.assert_allclose(p.dls_deg_per_30m[1:], dls, rtol=1e-9)


def test_straight_hole_and_undefined_azimuth() -> None:
    p = minimum_curvature([0, 100, 200], [0, 0, 0], [np.nan, np.nan, np.nan])
    np.testing.assert_allclose(p.tvd_m, [0, 100, 200])
    np.testing.assert_allclose(p.north_m, 0)
    assert np.isfinite(p.east_m).all()
