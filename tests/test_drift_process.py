"""The drift's process model (:class:`estimators.drift.model.DriftProcess`): its ``F`` and ``Q``
against Van Loan's discretisation, and the tracker with drift rates consistent on runs made to
that model.

A run made to the model: the stations' times, attitudes and temperatures of a simulated run,
their true G and H, and a drift drawn from the process itself (``F``, ``Q`` from the prior),
the readings those vectors give through the deviated sensor model plus the sheets' averaged
noise; so the filter's every assumption holds, and NEES and NIS must sit in their bands.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg

from estimators.core.sensor_model import SIGN, FloatArray, axes_to_volts, vector_to_axes
from estimators.core.stations import StationReading
from estimators.drift.model import (
    BIAS_SCALE,
    N_STATES,
    SF_SCALE,
    DriftModel,
    DriftProcess,
    axis_noise,
    process_noise,
    state_names,
    walk_sigma_per_sqrt_h,
)
from estimators.drift.tracker import DriftTracker, ReferenceSigma, TrackerConfig
from pipeline.sim.run import simulate_run
from tests.drift_helpers import nees_in_band, nis_band, rms, scenario

Report = Callable[[str], None]

TAU_S = 200.0
VAN_LOAN_RTOL = 1e-9  # two exact discretisations, the closed form against expm
EXPM_ATOL = 1e-11  # expm's round-off where the exact F has a zero (F = O(1))
LONG_TERM_RTOL = 1e-2  # Q_xx / dt at dt = 10^3 tau: the walk's rate, less tau/dt of it
CONSISTENCY_RUNS = 30
NEES_IN_BAND_MIN = 0.90
GATED_MAX_FRACTION = 0.03  # a 99 % gate on a consistent filter: 1 % expected
SECONDS_PER_HOUR = 3600.0


def _van_loan(walk: float, tau_s: float, dt_s: float) -> tuple[FloatArray, FloatArray]:
    """``F`` and ``Q`` of one state and its rate by Van Loan's method: ``A = [[0, 1], [0,
    -1/tau]]``, the white noise ``q = walk^2 / tau^2`` on the rate, hours throughout (``M``
    made for a unit walk, ``Q`` being linear in ``q``: expm is accurate on a balanced ``M``)."""
    tau_h, dt_h = tau_s / SECONDS_PER_HOUR, dt_s / SECONDS_PER_HOUR
    A = np.array([[0.0, 1.0], [0.0, -1.0 / tau_h]])
    GqG = np.diag([0.0, 1.0 / tau_h**2])
    M = np.block([[-A, GqG], [np.zeros((2, 2)), A.T]]) * dt_h
    E = scipy.linalg.expm(M)
    F = E[2:, 2:].T
    return F, walk**2 * (F @ E[:2, 2:])


# steps up to 6 tau: further, expm of Van Loan's M (both e^a and e^-a in it) loses digits
@pytest.mark.parametrize("dt_s", [1.0, 60.0, 200.0, 360.0, 600.0])
@pytest.mark.parametrize("tau_s", [100.0, 600.0])
def test_transition_is_van_loans(dt_s: float, tau_s: float) -> None:
    """Each state's 2x2 block of ``F`` and ``Q`` (the state, its rate) is Van Loan's, the
    blocks of different states apart (zero cross terms)."""
    walk = walk_sigma_per_sqrt_h()
    process = DriftProcess(walk, tau_s)
    F, Q = process.transition(dt_s)
    assert F.shape == Q.shape == (2 * N_STATES, 2 * N_STATES)
    for i in range(N_STATES):
        idx = np.array([i, N_STATES + i])
        F_vl, Q_vl = _van_loan(float(walk[i]), tau_s, dt_s)
        np.testing.assert_allclose(F[np.ix_(idx, idx)], F_vl, rtol=VAN_LOAN_RTOL, atol=EXPM_ATOL)
        np.testing.assert_allclose(
            Q[np.ix_(idx, idx)], Q_vl, rtol=VAN_LOAN_RTOL, atol=1e-12 * Q_vl.max()
        )
    off = np.ones_like(Q, dtype=bool)
    for i in range(N_STATES):
        off[np.ix_([i, N_STATES + i], [i, N_STATES + i])] = False
    assert not np.any(F[off] - np.eye(2 * N_STATES)[off])
    assert not np.any(Q[off])
    np.linalg.cholesky(Q)  # positive definite


def test_long_term_walk_and_the_random_walk_without_rates() -> None:
    """Over times far longer than tau a state walks at the sheets' rate; the rate's prior is
    its stationary variance (a step from it stays at it); without rates ``F = I`` and ``Q`` is
    the random walk's, bit for bit."""
    walk = walk_sigma_per_sqrt_h()
    process = DriftProcess(walk, TAU_S)
    dt_s = 1e3 * TAU_S
    _, Q = process.transition(dt_s)
    per_h = np.diag(Q)[:N_STATES] / (dt_s / SECONDS_PER_HOUR)
    np.testing.assert_allclose(per_h, walk**2, rtol=LONG_TERM_RTOL)
    F, Q = process.transition(360.0)
    P = np.diag(np.concatenate([np.zeros(N_STATES), process.rate_prior() ** 2]))
    stepped = F @ P @ F.T + Q
    r = slice(N_STATES, None)
    np.testing.assert_allclose(np.diag(stepped[r, r]), process.rate_prior() ** 2, rtol=1e-12)
    F, Q = DriftProcess(walk).transition(360.0)
    assert np.array_equal(F, np.eye(N_STATES))
    assert np.array_equal(Q, process_noise(360.0, walk))
    assert state_names(2 * N_STATES)[N_STATES:] == tuple(
        f"rate_{n}_per_h" for n in state_names(N_STATES)
    )


def _model_run(
    seed: int, config: TrackerConfig
) -> tuple[DriftTracker, list[StationReading], FloatArray]:
    """A run made to the tracker's model (the module docstring): the tracker, the readings and
    the true reported states at each station ``(K, 12)``."""
    run = simulate_run(scenario(seed, n_stations=24).without_drift())
    bench = run.tool.calibration()
    process = config.process()
    rng = np.random.default_rng([seed, 20])
    P0 = np.diag(np.concatenate([config.prior() ** 2, process.rate_prior() ** 2]))
    x = np.linalg.cholesky(P0) @ rng.standard_normal(process.n_states)
    model = DriftModel(bench, drift_rates=True)
    readings, truth, t_last = [], [], None
    for st in run.stations:
        t_mid = st.t_mid_s
        if t_last is not None:
            F, Q = process.transition(t_mid - t_last)
            x = F @ x + np.linalg.cholesky(Q + 1e-30 * np.eye(Q.shape[0])) @ rng.standard_normal(
                x.size
            )
        t_last = t_mid
        temp = np.array([st.temp_c])
        terms = model.terms(np.zeros((1, 6)), temp)
        u = np.concatenate(
            [
                vector_to_axes(st.G[None, :], model.accel.m, SIGN["accel"])[0],
                vector_to_axes(st.H[None, :], model.mag.m, SIGN["mag"])[0],
            ]
        )
        sigma_u = axis_noise(terms, np.full((1, 6), np.nan), 0)[0]
        u = u + sigma_u * rng.standard_normal(6)
        sf = terms.sf_star[0] * (1.0 + SF_SCALE * x[6:N_STATES])
        b = terms.bias_star[0] + BIAS_SCALE * x[:6]
        v = axes_to_volts(u, sf, b)
        readings.append(StationReading("", st.t_start_s, st.t_end_s, v, st.temp_c))
        truth.append(x[:N_STATES].copy())
    return DriftTracker(bench, run.reference, config), readings, np.array(truth)


def test_drift_rates_are_consistent_on_runs_made_to_the_model(report: Report) -> None:
    """NEES of the observed states in its 95 % band at >= 90 % of stations, filtered and
    smoothed, and the mean NIS in its band, over runs whose drift is the Gauss-Markov rate
    process; the references exact (a tiny white part: the simulator's stations share them)."""
    config = TrackerConfig(drift_rate_tau_s=TAU_S, reference_sigma=ReferenceSigma(1e-9, 1e-6, 1e-9))
    nis: list[float] = []
    in_band: dict[str, list[bool]] = {"filtered": [], "smoothed": []}
    err_rw: list[FloatArray] = []
    err_gm: list[FloatArray] = []
    rejected = 0
    for seed in range(CONSISTENCY_RUNS):
        tracker, readings, truth = _model_run(seed, config)
        filtered = [tracker.update(r) for r in readings]
        smoothed = tracker.smooth()
        rejected += sum(not r.accepted for r in filtered)
        rw = DriftTracker(
            tracker.model.bench,
            tracker.reference,
            dataclasses.replace(config, drift_rate_tau_s=None),
        )
        rw_filtered = [rw.update(r) for r in readings]
        for which, recs in (("filtered", filtered), ("smoothed", smoothed)):
            for rec, x_true in zip(recs, truth, strict=True):
                if (ok := nees_in_band(rec, x_true)) is not None:
                    in_band[which].append(ok)
        nis += [r.nis for r in filtered]
        err_gm.append(np.array([r.x for r in filtered]) - truth)
        err_rw.append(np.array([r.x for r in rw_filtered]) - truth)
    mean_nis, lo, hi = nis_band(nis)
    frac = {k: float(np.mean(v)) for k, v in in_band.items()}
    gain = rms(np.concatenate(err_gm)[:, :6]) / rms(np.concatenate(err_rw)[:, :6])
    report(
        f"drift rates (tau {TAU_S:g} s), {CONSISTENCY_RUNS} runs made to the model, "
        f"{len(nis)} stations: NEES in its 95 % band {100 * frac['filtered']:.1f} % filtered, "
        f"{100 * frac['smoothed']:.1f} % smoothed; mean NIS {mean_nis:.3f} in [{lo:.3f}, "
        f"{hi:.3f}]; {rejected} stations gated (99 %); bias error RMS x{gain:.2f} a random-walk "
        f"tracker's on the same readings"
    )
    assert min(frac.values()) >= NEES_IN_BAND_MIN
    assert lo <= mean_nis <= hi
    assert rejected <= GATED_MAX_FRACTION * len(nis)
