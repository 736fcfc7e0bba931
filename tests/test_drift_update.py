"""The guarded update and the smoother against filterpy on linear problems."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter, rts_smoother

from estimators.core.sensor_model import FloatArray
from estimators.drift.smoothing import rts_smooth
from estimators.drift.update import ensure_positive_definite, innovation, schmidt_joseph_update

ORACLE_RTOL = 1e-10


def _random_problem(seed: int, n: int = 12, m: int = 3) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    P = A @ A.T + n * np.eye(n)
    H = rng.standard_normal((m, n))
    B = rng.standard_normal((m, m))
    R = B @ B.T + np.eye(m)
    x = rng.standard_normal(n)
    z = rng.standard_normal(m)
    return x, P, H, R, z


def test_update_without_consider_states_is_filterpys_ekf_update() -> None:
    for seed in range(5):
        x, P, H, R, z = _random_problem(seed)
        ekf = ExtendedKalmanFilter(dim_x=12, dim_z=3)
        ekf.x, ekf.P = x.copy(), P.copy()
        ekf.update(z, HJacobian=lambda _x, H=H: H, Hx=lambda s, H=H: H @ s, R=R)
        x_post, P_post, K = schmidt_joseph_update(x, P, H, R, z - H @ x)
        np.testing.assert_allclose(x_post, ekf.x, rtol=ORACLE_RTOL)
        np.testing.assert_allclose(P_post, ekf.P, rtol=ORACLE_RTOL, atol=1e-12)
        np.testing.assert_allclose(K, ekf.K, rtol=ORACLE_RTOL)
        inn = innovation(P, H, R, z - H @ x)
        assert abs(inn.nis - ekf.mahalanobis**2) <= 1e-9 * max(1.0, inn.nis)


def test_consider_states_do_not_move_and_keep_an_honest_covariance() -> None:
    x, P, H, R, z = _random_problem(11)
    consider = np.zeros(12, dtype=bool)
    consider[[2, 7]] = True
    y = z - H @ x
    x_post, P_post, K = schmidt_joseph_update(x, P, H, R, y, consider)
    assert np.all(x_post[consider] == x[consider])
    assert np.all(K[consider] == 0.0)
    assert np.array_equal(P_post, P_post.T)
    np.linalg.cholesky(P_post)
    # Joseph form is the true error covariance for any gain: check it by Monte Carlo
    rng = np.random.default_rng(0)
    Lp, Lr = np.linalg.cholesky(P), np.linalg.cholesky(R)
    err = Lp @ rng.standard_normal((12, 200_000))
    noise = Lr @ rng.standard_normal((3, 200_000))
    post_err = err - K @ (H @ err + noise)  # x+ - x_true, with x_true = x - err
    emp = post_err @ post_err.T / post_err.shape[1]
    np.testing.assert_allclose(np.diag(emp), np.diag(P_post), rtol=0.02)
    # consider states' variances are never reduced by the update
    assert np.all(np.diag(P_post)[consider] >= np.diag(P)[consider] * (1 - 1e-12))


def test_excitation_is_the_share_of_innovation_variance() -> None:
    P = np.diag([4.0, 1e-6, 1.0])
    H = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    R = np.eye(2)
    inn = innovation(P, H, R, np.zeros(2))
    np.testing.assert_allclose(inn.excitation, [4.0 / 5.000001, 1e-6 / 5.000001, 0.5])


def test_positive_definite_repair() -> None:
    P = np.diag([1.0, 2.0, 3.0])
    same, repaired = ensure_positive_definite(P)
    assert not repaired
    assert np.array_equal(same, P)
    bad = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3, -1
    fixed, repaired = ensure_positive_definite(bad)
    assert repaired
    np.linalg.cholesky(fixed)
    assert np.array_equal(fixed, fixed.T)


def test_rts_matches_filterpy_on_a_linear_constant_velocity_case() -> None:
    rng = np.random.default_rng(4)
    kf = KalmanFilter(dim_x=2, dim_z=1)
    dt = 1.0
    kf.F = np.array([[1.0, dt], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.Q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]) * 0.01
    kf.R *= 4.0
    kf.x = np.array([0.0, 1.0])
    kf.P *= 10.0
    zs = np.arange(60) + rng.normal(0, 2, 60)
    xs, Ps, _, _ = kf.batch_filter(zs)
    Fs = np.array([kf.F] * 60)
    Qs = np.array([kf.Q] * 60)
    x_ref, P_ref, _, _ = rts_smoother(xs, Ps, Fs, Qs)
    x_s, P_s, _ = rts_smooth(xs, Ps, Fs, Qs)
    np.testing.assert_allclose(x_s, x_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P_s, P_ref, rtol=1e-9, atol=1e-12)


def test_rts_matches_filterpy_on_a_random_walk_with_varying_steps() -> None:
    """The drift tracker's own case: F = I, Q growing with uneven station spacing."""
    rng = np.random.default_rng(9)
    n, dim = 40, 4
    H = rng.standard_normal((2, dim))
    R = np.eye(2) * 0.5
    x: FloatArray = np.zeros(dim)
    P: FloatArray = np.eye(dim) * 3.0
    Qs = np.array([np.diag(rng.uniform(0.01, 0.2, dim)) for _ in range(n)])
    xs, Ps = [], []
    for k in range(n):
        if k:
            P = P + Qs[k - 1]
        z = rng.standard_normal(2)
        x, P, _ = schmidt_joseph_update(x, P, H, R, z - H @ x)
        xs.append(x)
        Ps.append(P)
    Fs = np.array([np.eye(dim)] * n)
    x_ref, P_ref, _, _ = rts_smoother(np.array(xs), np.array(Ps), Fs, Qs)
    x_s, P_s, _ = rts_smooth(xs, Ps, Fs, Qs)
    np.testing.assert_allclose(x_s, x_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P_s, P_ref, rtol=1e-9, atol=1e-12)


RTS_RTOL = 1e-9  # ours against filterpy's: the same algebra, solve against inverse
N_STEPS = (48, 400)


def _schmidt_filtered(
    n: int, seed: int, random_walk: bool
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A 12-state filtered run as the tracker makes one: Schmidt updates holding consider
    states that change from step to step, a different ``Q`` (and ``F`` unless a random walk)
    every step. Returns ``xs, Ps, Fs, Qs`` with ``Fs[k]``, ``Qs[k]`` taking step k to k+1."""
    rng = np.random.default_rng(seed)
    dim = 12
    Qs = np.array([np.diag(rng.uniform(0.01, 0.5, dim)) for _ in range(n)])
    if random_walk:
        Fs = np.array([np.eye(dim)] * n)
    else:
        Fs = np.eye(dim) + 0.05 * rng.standard_normal((n, dim, dim))
    R = np.eye(3) * 0.3
    x: FloatArray = np.zeros(dim)
    P: FloatArray = np.eye(dim) * 4.0
    xs, Ps = [], []
    for k in range(n):
        if k:
            x, P = Fs[k - 1] @ x, Fs[k - 1] @ P @ Fs[k - 1].T + Qs[k - 1]
        H = rng.standard_normal((3, dim))
        consider = rng.uniform(size=dim) < 0.2
        z = rng.standard_normal(3)
        x, P, _ = schmidt_joseph_update(x, P, H, R, z - H @ x, consider)
        xs.append(x)
        Ps.append(P)
    return np.array(xs), np.array(Ps), Fs, Qs


@pytest.mark.parametrize("n", N_STEPS)
@pytest.mark.parametrize("random_walk", [True, False])
def test_rts_is_filterpys_kalman_filter_rts_smoother(n: int, random_walk: bool) -> None:
    """The same x, P, F, Q through ours and ``KalmanFilter.rts_smoother`` (which takes
    ``Fs[k+1]``, ``Qs[k+1]`` to step k to k+1): equal to RTS_RTOL of each result's size."""
    xs, Ps, Fs, Qs = _schmidt_filtered(n, seed=n, random_walk=random_walk)
    kf = KalmanFilter(dim_x=12, dim_z=3)
    x_ref, P_ref, C_ref, _ = kf.rts_smoother(xs, Ps, np.roll(Fs, 1, axis=0), np.roll(Qs, 1, axis=0))
    x_s, P_s, C = rts_smooth(xs, Ps, Fs, Qs)
    for ours, ref in ((x_s, x_ref), (P_s, P_ref), (C, C_ref)):
        np.testing.assert_allclose(ours, ref, rtol=RTS_RTOL, atol=RTS_RTOL * np.abs(ref).max())
    assert not np.allclose(x_s, xs)  # the pass moved the estimates: there was something to match
