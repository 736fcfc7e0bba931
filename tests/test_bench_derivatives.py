"""The fit's analytic derivatives against central differences, and the gauge algebra."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from estimators.bench import observability as obs
from estimators.bench import residuals as res
from estimators.bench.triad_jacobian import vectors, vectors_and_jacobian
from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind
from pipeline.sim.tool import draw_tool

# central differences of smooth functions at these steps agree with exact derivatives to ~1e-7
FD_RTOL = 1e-6


def _fd(f: Callable[[FloatArray], FloatArray], x: FloatArray, h: FloatArray) -> FloatArray:
    cols = []
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = h[j]
        cols.append((f(x + d) - f(x - d)) / (2 * h[j]))
    return np.stack(cols, axis=-1)


def _coeffs(kind: TriadKind) -> FloatArray:
    tool = draw_tool(3)
    return (tool.accel if kind == "accel" else tool.mag).to_vector()


@pytest.mark.parametrize("kind", ["accel", "mag"])
def test_model_jacobian_matches_central_differences(kind: TriadKind) -> None:
    rng = np.random.default_rng(0)
    x = _coeffs(kind)
    c = TriadCoefficients.from_vector(kind, x)
    scale = 1.0 if kind == "accel" else 40000.0
    truth_vec = rng.normal(size=(20, 3)) * scale
    temp = rng.uniform(20, 85, 20)
    volts = c.to_volts(truth_vec, temp, 30.0)
    G, J = vectors_and_jacobian(kind, x, volts, temp, 30.0)
    np.testing.assert_allclose(G, truth_vec, rtol=1e-12, atol=1e-12 * scale)
    h = np.abs(x) * 1e-4  # every drawn coefficient is nonzero
    assert np.all(h > 0)
    J_fd = _fd(lambda p: vectors(kind, p, volts, temp, 30.0), x, h)
    np.testing.assert_allclose(J, J_fd, rtol=FD_RTOL, atol=FD_RTOL * np.abs(J).max())


def _vectors(n: int, seed: int) -> tuple[FloatArray, FloatArray]:
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(n, 3))
    G /= np.linalg.norm(G, axis=1)[:, None]
    H = rng.normal(size=(n, 3)) * 30000.0
    return G, H


def test_tilt_and_toolface_gradients() -> None:
    G, _ = _vectors(30, 1)
    tilt = np.arccos(G[:, 2]) + 0.01
    tf = np.arctan2(G[:, 1], -G[:, 0]) - 0.02
    fns: list[Callable[[FloatArray], tuple[FloatArray, FloatArray]]] = [
        lambda g: res.tilt(g, tilt),
        lambda g: res.toolface(g, tf, tilt),
        lambda g: res.magnitude_sq(g, 1.0),
    ]
    for fn in fns:
        _, grad = fn(G)
        for j in range(3):
            d = np.zeros(3)
            d[j] = 1e-6
            fd = (fn(G + d)[0] - fn(G - d)[0]) / 2e-6
            np.testing.assert_allclose(grad[:, j], fd, rtol=FD_RTOL, atol=1e-9)


def test_vertical_tilt_is_smooth_and_matches_eq17_to_third_order() -> None:
    rng = np.random.default_rng(2)
    G = np.column_stack([rng.normal(0, 1e-3, 20), rng.normal(0, 1e-3, 20), np.ones(20)])
    e, grad = res.tilt_vertical(G)
    eq17, _ = res.tilt(G, np.zeros(20))
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), np.sin(eq17), rtol=1e-12)
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1e-7
        fd = (res.tilt_vertical(G + d)[0] - res.tilt_vertical(G - d)[0]) / 2e-7
        np.testing.assert_allclose(grad[:, :, j], fd, rtol=FD_RTOL, atol=1e-9)


@pytest.mark.parametrize("which", ["dip", "azimuth"])
def test_dip_and_azimuth_gradients_in_both_vectors(which: str) -> None:
    G, H = _vectors(30, 4)

    def f(g: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        if which == "dip":
            return res.dip(g, h, 0.5)
        return res.azimuth(g, h, np.zeros(len(g)))

    _, dH, dG = f(G, H)
    for j in range(3):
        for v, grad, step in ((H, dH, 1e-3), (G, dG, 1e-7)):
            d = np.zeros(3)
            d[j] = step
            if v is H:
                fd = (f(G, H + d)[0] - f(G, H - d)[0]) / (2 * step)
            else:
                fd = (f(G + d, H)[0] - f(G - d, H)[0]) / (2 * step)
            fd = (fd + np.pi / step) % (2 * np.pi / step) - np.pi / step  # wrapped differences
            np.testing.assert_allclose(grad[:, j], fd, rtol=1e-5, atol=1e-9 / step)


@pytest.mark.parametrize("kind", ["accel", "mag"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_rotating_the_coefficients_rotates_the_output_exactly(kind: TriadKind, axis: int) -> None:
    x = _coeffs(kind)
    rng = np.random.default_rng(5)
    temp = rng.uniform(20, 85, 10)
    volts = rng.normal(size=(10, 3))
    R = obs.rotation_matrix(axis, 0.01)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    x_rot = obs.rotate_coefficients(kind, x, R)
    G = vectors(kind, x, volts, temp, 30.0)
    G_rot = vectors(kind, x_rot, volts, temp, 30.0)
    np.testing.assert_allclose(G_rot, G @ R.T, rtol=1e-12, atol=1e-14)
    # and the analytic tangent is the derivative of that family
    eps = 1e-4  # rounding, not truncation, limits smaller steps on coefficients of ~100 nT
    fd = (
        obs.rotate_coefficients(kind, x, obs.rotation_matrix(axis, eps))
        - obs.rotate_coefficients(kind, x, obs.rotation_matrix(axis, -eps))
    ) / (2 * eps)
    t = obs.rotation_tangent(kind, x, axis)
    np.testing.assert_allclose(t, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
