"""Survey maths against the forward model: attitude, vectors, voltages, vectors, attitude."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.sensor_model import temperature_powers
from estimators.core.survey import (
    azimuth_rad,
    compute_surveys,
    dip_rad,
    gravity_toolface_rad,
    inclination_rad,
    magnetic_toolface_rad,
    total,
    true_azimuth_deg,
    wrap_deg,
)
from pipeline.sim.tool import draw_tool

ROUND_TRIP_DEG = 1e-9
FIELD_NT, DIP_DEG = 46639.0, 49.01


def _angle_err_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(wrap_deg(np.degrees(a) - np.degrees(b)))


def test_round_trip_through_voltages_thousands_of_attitudes() -> None:
    rng = np.random.default_rng(2026)
    n = 5000
    inc = np.arccos(rng.uniform(-1, 1, n))  # uniform over the sphere: 0..180 deg
    inc[:4] = np.radians([1e-4, 179.9999, 90.0, 45.0])
    azi = rng.uniform(0, 2 * np.pi, n)
    tf = rng.uniform(0, 2 * np.pi, n)
    temp = rng.uniform(20, 130, n)
    tool = draw_tool(7)
    G, H = tool_vectors(inc, azi, tf, 1.0, earth_field_ned(FIELD_NT, DIP_DEG))
    va = tool.accel.to_volts(G, temp)
    vm = tool.mag.to_volts(H, temp)
    G2 = tool.accel.to_vector_frame(va, temp)
    H2 = tool.mag.to_vector_frame(vm, temp)
    assert _angle_err_deg(inclination_rad(G2), inc).max() < ROUND_TRIP_DEG
    # azimuth and toolface are conditioned as 1/sin(inc): exact to 1e-9 deg away from vertical,
    # and to machine precision over sin(inc) within 1e-3 of it
    defined = np.sin(inc) > 1e-3
    near = ~defined
    assert (_angle_err_deg(azimuth_rad(G2, H2), azi)[near] * np.sin(inc[near])).max() < 1e-11
    assert _angle_err_deg(azimuth_rad(G2, H2), azi)[defined].max() < ROUND_TRIP_DEG
    assert _angle_err_deg(gravity_toolface_rad(G2), tf)[defined].max() < ROUND_TRIP_DEG
    assert np.abs(np.degrees(dip_rad(G2, H2)) - DIP_DEG).max() < ROUND_TRIP_DEG


@given(
    inc=st.floats(0.0, 180.0),
    azi=st.floats(0.0, 359.999),
    tf=st.floats(0.0, 359.999),
    g=st.floats(0.5, 2.0),
    f=st.floats(20000, 65000),
    dip=st.floats(-85, 85),
)
def test_survey_inverts_attitude(
    inc: float, azi: float, tf: float, g: float, f: float, dip: float
) -> None:
    G, H = tool_vectors(
        np.radians([inc]), np.radians([azi]), np.radians([tf]), g, earth_field_ned(f, dip)
    )
    sv = compute_surveys(G, H, min_inc_deg=1e-6)
    assert sv.inc_deg[0] == pytest.approx(inc, abs=1e-9)
    assert sv.gl_g[0] == pytest.approx(g, rel=1e-12)
    assert sv.hl_nt[0] == pytest.approx(f, rel=1e-12)
    assert sv.dip_deg[0] == pytest.approx(dip, abs=1e-9)
    if min(inc, 180 - inc) <= 1e-6 - 1e-9:
        # azimuth and gravity toolface do not exist there: NaN, never a number made of noise
        # (within the 1e-9 deg the inclination is good to, either side of 1e-6 may be said)
        assert np.isnan(sv.azi_deg[0])
        assert np.isnan(sv.gtf_deg[0])
    elif min(inc, 180 - inc) > 1e-3:
        assert abs(wrap_deg(sv.azi_deg[0] - azi)) < 1e-8
        assert abs(wrap_deg(sv.gtf_deg[0] - tf)) < 1e-8


@given(scale_g=st.floats(1e-3, 1e3), scale_h=st.floats(1e-3, 1e3), seed=st.integers(0, 10**6))
def test_angles_do_not_depend_on_vector_lengths(scale_g: float, scale_h: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    G, H = rng.normal(size=(1, 3)), rng.normal(size=(1, 3))
    a, b = compute_surveys(G, H), compute_surveys(G * scale_g, H * scale_h)
    for name in ("inc_deg", "azi_deg", "gtf_deg", "mtf_deg", "dip_deg"):
        x, y = getattr(a, name)[0], getattr(b, name)[0]
        assert abs(wrap_deg(x - y)) < 1e-9, name


def test_vertical_and_upward_tools_have_no_azimuth_or_gravity_toolface() -> None:
    H = np.array([[20000.0, 5000.0, 40000.0], [20000.0, 5000.0, -40000.0]])
    G = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    sv = compute_surveys(G, H)
    np.testing.assert_array_equal(sv.inc_deg, [0.0, 180.0])
    assert np.isnan(sv.azi_deg).all()
    assert np.isnan(sv.gtf_deg).all()
    # magnetic toolface still says where the tool faces: what a driller steers by near vertical
    assert np.isfinite(sv.mtf_deg).all()


def test_near_vertical_threshold_is_explicit() -> None:
    G, H = tool_vectors(np.radians([0.02]), [1.0], [2.0], 1.0, earth_field_ned(FIELD_NT, DIP_DEG))
    assert np.isfinite(compute_surveys(G, H).azi_deg[0])
    assert np.isnan(compute_surveys(G, H, min_inc_deg=0.05).azi_deg[0])


def test_field_along_gravity_has_no_azimuth() -> None:
    assert np.isnan(azimuth_rad([[0.3, 0.2, 0.9]], [[0.3, 0.2, 0.9]])[0])


def test_horizontal_tool_exact() -> None:
    G, H = tool_vectors(
        np.radians([90.0]), np.radians([90.0]), [0.0], 1.0, earth_field_ned(FIELD_NT, DIP_DEG)
    )
    sv = compute_surveys(G, H)
    assert sv.inc_deg[0] == pytest.approx(90.0, abs=1e-12)
    assert sv.azi_deg[0] == pytest.approx(90.0, abs=1e-12)
    assert sv.gtf_deg[0] == pytest.approx(0.0, abs=1e-12)


def test_magnetic_toolface_is_azimuth_plus_gravity_toolface_at_vertical() -> None:
    _, H = tool_vectors(
        [0.0], np.radians([30.0]), np.radians([100.0]), 1.0, earth_field_ned(FIELD_NT, DIP_DEG)
    )
    assert np.degrees(magnetic_toolface_rad(H)[0]) == pytest.approx(130.0, abs=1e-9)


def test_true_azimuth_wraps() -> None:
    np.testing.assert_allclose(true_azimuth_deg([358.0, 10.0], 4.09), [2.09, 14.09])
    np.testing.assert_allclose(true_azimuth_deg([1.0], -4.0), [357.0])


def test_a_station_s_solution_depends_on_that_station_alone() -> None:
    """A file brings the survey stage several stations at once, a live bus one at a time:
    each row of ``compute_surveys`` is bit for bit the row computed alone."""
    rng = np.random.default_rng(11)
    G = rng.normal(0.0, 0.6, (257, 3))
    H = rng.normal(0.0, 3e4, (257, 3))
    whole = compute_surveys(G, H, 0.05)
    for k in range(len(G)):
        alone = compute_surveys(G[k : k + 1], H[k : k + 1], 0.05)
        for name in ("inc_deg", "azi_deg", "gtf_deg", "mtf_deg", "gl_g", "hl_nt", "dip_deg"):
            got, want = getattr(alone, name)[0], getattr(whole, name)[k]
            assert got == want or (np.isnan(got) and np.isnan(want)), (k, name)


def test_one_station_is_a_view_of_the_solution() -> None:
    rng = np.random.default_rng(12)
    sv = compute_surveys(rng.normal(0.0, 0.6, (5, 3)), rng.normal(0.0, 3e4, (5, 3)))
    one = sv.station(3)
    assert len(one) == 1
    assert len(sv.station(-1)) == 1
    for name in ("G", "H", "inc_deg", "azi_deg", "dip_deg"):
        assert np.shares_memory(getattr(one, name), getattr(sv, name)), name
        np.testing.assert_array_equal(getattr(one, name)[0], getattr(sv, name)[3])
    np.testing.assert_array_equal(sv.station(-1).G[0], sv.G[4])
    assert len(sv.select(np.array([0, 2, 4]))) == 3


def test_totals_dip_and_temperature_powers_are_numpys_to_the_bit() -> None:
    """``total``, ``dip_rad`` and ``temperature_powers`` skip numpy's general-purpose wrappers
    (norm, cross, stack: most of their cost on the few rows a live station has) and give
    their numbers exactly, one row or many, at every scale."""
    rng = np.random.default_rng(15)
    for n, scale in ((1, 1.0), (3, 1e-3), (50, 1.0), (400, 5e4)):
        a, b = rng.normal(size=(n, 3)) * scale, rng.normal(size=(n, 3)) * 5e4
        np.testing.assert_array_equal(total(a), np.linalg.norm(a, axis=1))
        np.testing.assert_array_equal(total(a[0]), np.linalg.norm(a[:1], axis=1))
        across = np.linalg.norm(np.cross(a, b), axis=1)
        np.testing.assert_array_equal(
            dip_rad(a, b), np.arctan2(np.einsum("ij,ij->i", a, b), across)
        )
        temp_c = 25.0 + rng.normal(size=n) * 30.0
        dT = temp_c - 25.0
        powers = np.stack([np.ones_like(dT), dT, dT**2, dT**3], axis=-1)
        np.testing.assert_array_equal(temperature_powers(temp_c, 25.0), powers)
