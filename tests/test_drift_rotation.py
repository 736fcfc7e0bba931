"""Rotating-stretch statistics: the circle centre is the lateral magnetometer bias deviation."""

from __future__ import annotations

import numpy as np

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.calibration import Calibration
from estimators.core.samples import FLOW, POWER_GOOD, Samples
from estimators.core.sensor_model import FloatArray
from estimators.drift.model import N_STATES
from estimators.drift.rotation_circle import CENTRE_FLOOR_NT, rotation_reading
from pipeline.sim.tool import draw_tool
from tests.drift_helpers import perturbed

BIAS_ATOL_NT = 0.5  # noise-free circle: the centre is the bias to well under a nT


def _stretch(
    tool: Calibration,
    tf_deg: FloatArray,
    inc_deg: FloatArray,
    noise_nt: float = 0.0,
    seed: int = 0,
) -> Samples:
    n = tf_deg.size
    t = np.arange(n) / 10.0
    G, H = tool_vectors(
        np.radians(inc_deg), np.radians(60.0), np.radians(tf_deg), 1.0,
        earth_field_ned(46639.0, 49.0),
    )  # fmt: skip
    H = H + np.random.default_rng(seed).standard_normal(H.shape) * noise_nt
    temp = np.full(n, 70.0)
    v = np.concatenate(
        [
            tool.require("accel").to_volts(G, temp, tool.T_C),
            tool.require("mag").to_volts(H, temp, tool.T_C),
        ],
        axis=1,
    )
    status = np.full(n, POWER_GOOD | FLOW, dtype=np.uint16)
    return Samples(t, v, temp, np.zeros(n), status)


def _uneven_turns(n: int) -> FloatArray:
    tau = np.arange(n) / 10.0
    return 360.0 * (100.0 / 60.0 * tau + 0.25 * np.sin(2 * np.pi * 0.2 * tau))  # stick-slip


def test_centre_is_the_bias_deviation_despite_stick_slip_and_a_building_hole() -> None:
    tool = draw_tool(2).calibration()
    e = np.zeros(N_STATES)
    e[3:6] = [150.0, -90.0, 60.0]
    e[9:12] = [300.0, -250.0, 200.0]
    bench = perturbed(tool, e)
    n = 3000
    rot = rotation_reading(_stretch(tool, _uneven_turns(n), np.linspace(30.0, 31.5, n)), bench)
    assert rot is not None
    M = np.eye(3) - bench.require("mag").m
    expected = M[:2] @ (e[3:6] + 1e-6 * e[9:12] * rot.lever_nt)
    np.testing.assert_allclose(rot.centre_nt, expected, atol=BIAS_ATOL_NT)
    assert rot.turns > 400
    assert rot.n_samples == n


def test_centre_covariance_is_calibrated() -> None:
    tool = draw_tool(4).calibration()
    n = 600
    z2, z2_fit = [], []
    floor = np.eye(2) * CENTRE_FLOOR_NT**2
    for trial in range(300):
        s = _stretch(tool, _uneven_turns(n) + 17 * trial, np.full(n, 40.0), 20.0, seed=trial)
        rot = rotation_reading(s, tool)
        assert rot is not None
        c = rot.centre_nt
        z2.append(float(c @ np.linalg.solve(rot.centre_cov, c)))
        z2_fit.append(float(c @ np.linalg.solve(rot.centre_cov - floor, c)))
    # the fit's own covariance: chi-square with 2 dof, mean 2 (300 trials: +-0.23 at 2 sigma)
    assert 1.75 < np.mean(z2_fit) < 2.25
    # the floor for what the simulator does not have (whirl) can only make it smaller
    assert np.mean(z2) < np.mean(z2_fit)


def test_sliding_and_pumps_off_give_nothing() -> None:
    tool = draw_tool(1).calibration()
    n = 3000
    tau = np.arange(n) / 10.0
    sliding = _stretch(tool, 120.0 + 5.0 * np.sin(2 * np.pi * tau / 120.0), np.full(n, 20.0))
    assert rotation_reading(sliding, tool) is None
    rotating = _stretch(tool, _uneven_turns(n), np.full(n, 20.0))
    pumps_off = Samples(
        rotating.t_s, rotating.v, rotating.temp_c, rotating.shock_g,
        np.full(n, POWER_GOOD, dtype=np.uint16),
    )  # fmt: skip
    assert rotation_reading(pumps_off, tool) is None
    few_turns = rotating.select(slice(0, 8))
    assert rotation_reading(few_turns, tool) is None
