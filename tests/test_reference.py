"""Geomagnetic reference from IGRF-14 against the published example of conventions.md."""

from __future__ import annotations

import datetime as dt

import pytest

from estimators.core.reference import Reference, Tolerances, normal_gravity_g, qc_flags, qc_text
from pipeline.geomag import reference_for_site
from tests.conftest import run_cli

FIELD_TOL_NT = 50.0
ANGLE_TOL_DEG = 0.05


def test_igrf_at_the_shared_site() -> None:
    ref = reference_for_site(31.32, 48.68, 0.0, dt.date(2026, 12, 1))
    assert ref.field_nt == pytest.approx(46639.0, abs=FIELD_TOL_NT)
    assert ref.dip_deg == pytest.approx(49.01, abs=ANGLE_TOL_DEG)
    assert ref.declination_deg == pytest.approx(4.09, abs=ANGLE_TOL_DEG)


def test_normal_gravity() -> None:
    # WGS84: 9.7803253 m/s^2 at the equator, 9.8321849 at the poles
    assert normal_gravity_g(0.0) * 9.80665 == pytest.approx(9.7803253, abs=1e-6)
    assert normal_gravity_g(90.0) * 9.80665 == pytest.approx(9.8321849, abs=1e-6)


def test_cli_reference_flags() -> None:
    r = run_cli("reference", "--site", "31.32,48.68", "--date", "2026-12-01", "--json")
    assert r.returncode == 0, r.stderr
    assert '"field_nt": 46638.9' in r.stdout
    r = run_cli("reference", "--ref-field", "46639", "--ref-dip", "49", "--declination", "4")
    assert r.returncode == 0
    assert "46639 nT" in r.stdout
    r = run_cli("reference", "--site", "31.32,48.68")
    assert r.returncode == 2
    assert "--date" in r.stderr
    assert "Traceback" not in r.stderr
    r = run_cli("reference", "--ref-field", "46.6")
    assert r.returncode == 2
    assert "nT" in r.stderr


def test_qc_flags() -> None:
    ref = Reference(1.0, 46639.0, 49.0, 0.0)
    flags = qc_flags(
        [1.0, 1.004, 1.0], [46639, 46639, 46000], [49.0, 49.0, 49.5], ref, Tolerances()
    )
    assert qc_text(flags) == ["pass", "gl", "hl;dip"]
    assert "hl" not in qc_flags([1.0], [1.0], [1.0], Reference())
