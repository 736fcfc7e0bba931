"""The stand-free check (`--no-stand`): still intervals and the magnitude-only fit.

Against imu_tk's public Xsens data and the figures in tests/data/README.md, and against a
synthetic series of a simulated tool whose coefficients are known.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimators.bench.stand_free import StillSearch, stand_free_fit
from estimators.bench.static_intervals import moving_variance_norm, static_intervals
from estimators.core.attitude import tool_vectors
from estimators.core.reference import STANDARD_GRAVITY_MS2
from estimators.core.sensor_model import FloatArray
from pipeline.sim.tool import draw_tool

# tests/data/README.md
XSENS_G_MS2 = 9.81744  # what imu_tk uses
XSENS_SCALE = np.array([414.4, 412.1, 414.5])  # counts per m/s^2
XSENS_BIAS = np.array([33124.0, 33275.0, 32364.0])  # counts
XSENS_RESIDUAL_MS2 = 0.00098
# The test's assumption about the converter, to work in volts as the pipeline does: a bipolar
# 16-bit ADC over +-5 V, V = (counts - 32768) * 10 / 65536. Any affine map gives the same counts.
ZERO_COUNTS = 32768.0
VOLTS_PER_COUNT = 10.0 / 65536.0


def xsens_volts(public_data: Path) -> tuple[FloatArray, FloatArray]:
    d = np.loadtxt(public_data / "imu_tk" / "xsens_acc.mat")
    return d[:, 0], (d[:, 1:] - ZERO_COUNTS) * VOLTS_PER_COUNT


@pytest.fixture(scope="module")
def xsens(public_data: Path) -> tuple[FloatArray, FloatArray]:
    return xsens_volts(public_data)


def test_moving_variance_matches_direct_computation() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 3)) * [1.0, 2.0, 3.0] + 30000.0
    v = moving_variance_norm(x, 11)
    i = 100
    direct = np.linalg.norm(np.var(x[i - 5 : i + 6], axis=0, ddof=1))
    assert v[i] == pytest.approx(direct, rel=1e-9)
    assert np.isnan(v[:5]).all()
    assert np.isnan(v[-5:]).all()


def test_xsens_reproduces_the_published_figures(xsens: tuple[FloatArray, FloatArray]) -> None:
    _, v = xsens
    g = XSENS_G_MS2 / STANDARD_GRAVITY_MS2
    r = stand_free_fit(v, "accel", g)
    c = r.fit.coefficients
    sf, b = c.sf[:, 0], c.bias[:, 0]
    scale = sf / VOLTS_PER_COUNT / STANDARD_GRAVITY_MS2  # counts per m/s^2
    bias = ZERO_COUNTS + sf * b / VOLTS_PER_COUNT  # counts at zero g
    residual = r.residual_rms * STANDARD_GRAVITY_MS2
    print(
        f"\n{len(r.intervals)} intervals (multiplier {r.multiplier}), scale {scale.round(2)}, "
        f"bias {bias.round(1)}, residual {residual:.3g} m/s^2, {r.fit.iterations} iterations"
    )
    assert 38 <= len(r.intervals) <= 40
    np.testing.assert_allclose(scale, XSENS_SCALE, rtol=1e-3)
    np.testing.assert_allclose(bias, XSENS_BIAS, atol=3.0)
    assert residual == pytest.approx(XSENS_RESIDUAL_MS2, rel=0.2)
    assert r.fit.n_fitted == 9
    assert [gx.fixed_by.split()[0] for gx in r.fit.gauge] == ["convention"] * 3


def _synthetic_series(n_pos: int, seed: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A simulated tool held still in ``n_pos`` orientations (3 s each) with moves between."""
    tool = draw_tool(seed)
    rng = np.random.default_rng(seed)
    rate = 100
    inc = np.degrees(np.arccos(rng.uniform(-1, 1, n_pos)))
    tf = rng.uniform(0, 360, n_pos)
    G, _ = tool_vectors(np.radians(inc), 0.0, np.radians(tf), 1.0, np.array([1.0, 0, 0]))
    chunks = [np.repeat(G[:1], 20 * rate, axis=0)]  # 20 s still at the start
    for k in range(1, n_pos):
        s = np.linspace(0, 1, rate)[:, None]
        move = (1 - s) * G[k - 1] + s * G[k] + rng.normal(0, 0.05, (rate, 3))  # handling
        chunks += [move, np.repeat(G[k : k + 1], 3 * rate, axis=0)]
    g = np.concatenate(chunks) + rng.normal(0, 2e-4, (sum(len(c) for c in chunks), 3))
    volts = tool.accel.to_volts(g, 30.0, tool.T_C)
    return volts, tool.accel.sf[:, 0], tool.accel.bias[:, 0]


def test_synthetic_series_recovers_the_tools_scale_and_bias() -> None:
    volts, sf, bias = _synthetic_series(24, 11)
    r = stand_free_fit(volts, "accel", 1.0, search=StillSearch(n_init=1000))
    assert len(r.intervals) == 24
    c = r.fit.coefficients
    sd = r.fit.std_errors
    # B is the same in every gauge; SF differs between gauges only at second order in m (1e-6)
    assert np.all(np.abs(c.bias[:, 0] - bias) < 4 * sd[[4, 12, 20]])
    assert np.all(np.abs(c.sf[:, 0] - sf) < 4 * sd[[0, 8, 16]] + 1e-5 * sf)


def test_still_intervals_need_enough_samples() -> None:
    x = np.zeros((1000, 3))
    x[400:420] += np.random.default_rng(1).normal(0, 5, (20, 3))
    found = static_intervals(x + np.random.default_rng(2).normal(0, 1e-3, x.shape), 1e-4, 21, 100)
    assert len(found) == 2
    assert found[0][0] == 10
    assert found[-1][1] == 990
