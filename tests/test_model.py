"""Sensor model, eqs (1)-(8): forward and inverse are exact inverses, for any coefficients."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from estimators.core.sensor_model import (
    DEFAULT_T_C,
    TriadCoefficients,
    coefficient_names,
    temperature_powers,
)
from estimators.core.sheets import SHEETS
from pipeline.sim.tool import draw_triad

ROUND_TRIP_RTOL = 1e-12


@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["accel", "mag"]),
    temp=st.floats(20.0, 130.0),
    subset=st.integers(0, 2**30 - 1),
)
def test_inverse_undoes_forward_for_any_subset(
    seed: int, kind: str, temp: float, subset: int
) -> None:
    """Any subset of the 30 coefficients (the rest 0, SF kept) round-trips."""
    rng = np.random.default_rng(seed)
    full = draw_triad(kind, rng).to_vector()  # type: ignore[arg-type]
    names = coefficient_names(kind)  # type: ignore[arg-type]
    keep = np.array([(subset >> i) & 1 == 1 or n.startswith("SF_") for i, n in enumerate(names)])
    coeffs = TriadCoefficients.from_vector(kind, np.where(keep, full, 0.0))  # type: ignore[arg-type]
    scale = SHEETS[kind].range / 2  # type: ignore[index]
    vec = rng.uniform(-scale, scale, (50, 3))
    volts = coeffs.to_volts(vec, np.full(50, temp))
    back = coeffs.to_vector_frame(volts, np.full(50, temp))
    np.testing.assert_allclose(back, vec, rtol=0, atol=ROUND_TRIP_RTOL * scale)


def test_eq3_to_eq5_by_hand() -> None:
    """The vectorised inverse equals eqs (3)-(5) written out term by term."""
    rng = np.random.default_rng(3)
    c = draw_triad("accel", rng)
    V = rng.uniform(-3, 3, (7, 3))
    T = rng.uniform(25, 80, 7)
    dT = T - DEFAULT_T_C
    p = np.stack([np.ones_like(dT), dT, dT**2, dT**3], axis=1)
    u = V / (p @ c.sf.T) - p @ c.bias.T
    m = c.m
    GA = u[:, 0] - m[0, 1] * u[:, 1] - m[0, 2] * u[:, 2]
    GB = u[:, 1] - m[1, 0] * u[:, 0] - m[1, 2] * u[:, 2]
    GC = -u[:, 2] + m[2, 0] * u[:, 0] + m[2, 1] * u[:, 1]
    np.testing.assert_allclose(
        c.to_vector_frame(V, T), np.column_stack([GA, GB, GC]), rtol=1e-14, atol=1e-15
    )


def test_vertical_tool_reads_plus_one_g_on_c_with_negative_voltage() -> None:
    c = TriadCoefficients.nominal("accel", 3.0)
    v = c.to_volts(np.array([[0.0, 0.0, 1.0]]), [30.0])
    assert v[0, 2] == pytest.approx(-3.0)


def test_vector_order_and_names_round_trip() -> None:
    rng = np.random.default_rng(9)
    c = draw_triad("mag", rng)
    again = TriadCoefficients.from_vector("mag", c.to_vector())
    assert np.array_equal(again.sf, c.sf)
    assert np.array_equal(again.m, c.m)
    d = c.as_dict()
    assert d["m_XY"] == c.m[0, 1]
    assert d["m_ZY"] == c.m[2, 1]
    assert d["SFT2_Y"] == c.sf[1, 2]
    assert d["BT3_Z"] == c.bias[2, 3]
    assert len(d) == 30


def test_temperature_powers() -> None:
    np.testing.assert_array_equal(temperature_powers([32.0], 30.0), [[1.0, 2.0, 4.0, 8.0]])


def test_nonzero_diagonal_rejected() -> None:
    with pytest.raises(ValueError, match="diagonal"):
        TriadCoefficients("accel", np.ones((3, 4)), np.zeros((3, 4)), np.eye(3))
