"""One station's scalar survey (:mod:`estimators.core.survey_one`) against the vectorised path.

The oracle is ``compute_surveys`` over a batch (numpy's vectorised maths); each row computed
alone goes the scalar way. They agree to the bit: ``ROUND_OFF_ULP`` is 0, every quantity, on
tens of thousands of random stations at every scale, and at the edges where a quantity is
undefined (vertical, the threshold, no field across gravity, no magnetometers).
"""

from __future__ import annotations

import numpy as np
import pytest

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.survey import Surveys, compute_surveys
from estimators.drift.model import _dz_dvectors, np_measure

ROUND_OFF_ULP = 0  # units in the last place allowed between the scalar and vectorised paths
QUANTITIES = ("inc_deg", "azi_deg", "gtf_deg", "mtf_deg", "gl_g", "hl_nt", "dip_deg")


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Units in the last place between ``a`` and ``b`` (0 where both are NaN)."""
    both_nan = np.isnan(a) & np.isnan(b)
    ia = np.where(a < 0, -(a.view(np.int64) & 0x7FFFFFFFFFFFFFFF), a.view(np.int64))
    ib = np.where(b < 0, -(b.view(np.int64) & 0x7FFFFFFFFFFFFFFF), b.view(np.int64))
    out = np.abs(ia - ib)
    out[np.isnan(a) != np.isnan(b)] = np.iinfo(np.int64).max
    return np.where(both_nan, 0, out)


def _assert_rows_equal(G: np.ndarray, H: np.ndarray, min_inc_deg: float) -> None:
    whole = compute_surveys(G, H, min_inc_deg)
    alone = [compute_surveys(G[k : k + 1], H[k : k + 1], min_inc_deg) for k in range(len(G))]
    for name in QUANTITIES:
        got = np.concatenate([getattr(s, name) for s in alone])
        worst = int(_ulps(got, getattr(whole, name)).max())
        assert worst <= ROUND_OFF_ULP, (name, worst)


@pytest.mark.parametrize("min_inc_deg", [0.0, 0.05, 3.0])
@pytest.mark.parametrize("g_scale", [1e-3, 1.0, 7.0])
def test_random_stations_agree_with_the_vectorised_path(min_inc_deg: float, g_scale: float) -> None:
    rng = np.random.default_rng(int(1000 * g_scale + 10 * min_inc_deg))
    n = 4000
    G = rng.normal(0.0, g_scale, (n, 3))
    H = rng.normal(0.0, 3e4, (n, 3))
    _assert_rows_equal(G, H, min_inc_deg)


def test_real_attitudes_agree_with_the_vectorised_path() -> None:
    """Unit gravity and an earth field, over the sphere, near vertical and at the threshold."""
    rng = np.random.default_rng(19)
    n = 6000
    inc = np.arccos(rng.uniform(-1, 1, n))
    inc[:6] = np.radians([0.0, 1e-6, 0.05, 0.0500001, 179.97, 180.0])
    G, H = tool_vectors(
        inc, rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), 1.0,
        earth_field_ned(46639.0, 49.01),
    )  # fmt: skip
    _assert_rows_equal(G, H, 0.05)


def test_edges_agree_with_the_vectorised_path() -> None:
    """Where a quantity is undefined: NaN in both paths, and the rest the same."""
    G = np.array(
        [
            [0.0, 0.0, 1.0],  # vertical
            [0.0, 0.0, -1.0],  # upward
            [0.0, 0.0, 0.0],  # no gravity at all
            [0.3, 0.2, 0.9],  # the field along gravity (H below)
            [-0.0, 0.0, 1.0],
            [0.5, 0.5, 0.7],  # no magnetometers (H NaN)
            [0.5, 0.5, 0.7],  # no lateral field
            [1e-300, 1e-300, 1.0],
            [np.inf, 0.0, 1.0],
        ]
    )
    H = np.array(
        [
            [2e4, 5e3, 4e4],
            [2e4, 5e3, -4e4],
            [2e4, 5e3, 4e4],
            [0.3, 0.2, 0.9],
            [2e4, -0.0, 4e4],
            [np.nan, np.nan, np.nan],
            [0.0, 0.0, 4e4],
            [2e4, 5e3, 4e4],
            [2e4, 5e3, 4e4],
        ]
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        _assert_rows_equal(G, H, 0.05)
        _assert_rows_equal(G, H, 0.0)


def test_one_station_is_a_surveys_of_one_row() -> None:
    sv = compute_surveys([0.1, 0.2, 0.97], [2e4, 5e3, 4e4])
    assert isinstance(sv, Surveys)
    assert len(sv) == 1
    assert sv.G.shape == sv.H.shape == (1, 3)
    for name in QUANTITIES:
        assert getattr(sv, name).shape == (1,), name


def test_the_drift_models_measurement_of_one_station_is_the_vectorised_one() -> None:
    """The tracker's ``h(x)`` and ``dz/d(G, H)`` of one station go the scalar way too
    (:func:`estimators.core.survey_one.totals_and_dip`): the same bits as over many rows."""
    rng = np.random.default_rng(23)
    n = 3000
    inc = np.arccos(rng.uniform(-0.999, 0.999, n))
    G, H = tool_vectors(
        inc, rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), 1.0,
        earth_field_ned(46639.0, 49.01),
    )  # fmt: skip
    G = G * rng.uniform(0.9, 1.1, (n, 1))
    z, (dG, dH) = np_measure(G, H), _dz_dvectors(G, H)
    for k in range(n):
        one = slice(k, k + 1)
        assert int(_ulps(np_measure(G[one], H[one]), z[one]).max()) <= ROUND_OFF_ULP, k
        dG1, dH1 = _dz_dvectors(G[one], H[one])
        assert int(_ulps(dG1, dG[one]).max()) <= ROUND_OFF_ULP, k
        assert int(_ulps(dH1, dH[one]).max()) <= ROUND_OFF_ULP, k
