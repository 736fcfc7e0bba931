"""A second shot's pair as a measurement: exact against conditioning on both shots at once,
carried across a restart between the shots, and told in the run's rows, lines and events.

The pair (:mod:`estimators.drift.second_shot`) takes the second shot as its difference from
the first, the first shot's state marginalised and its readings' correlation with that state
kept. For a linear model that is the same as conditioning on both shots together, the
references counted once: the oracle here is that joint Gaussian, built from the variables
themselves.
"""

from __future__ import annotations

import io
import math

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.drift.second_shot import N_PAIR, ShotPair, StationUpdate, first_shot, shot_values
from estimators.drift.tracker import TRACKED_COLUMNS, DriftTracker, TrackerConfig
from pipeline.runtime import CollectSink, DriftSettings, RunContext, Runtime, tracking_stages
from pipeline.runtime.records import PAIR_COLUMNS
from pipeline.runtime.sinks.terminal import TerminalSink
from pipeline.runtime.stages.base import stage_columns
from pipeline.sim.can_outputs import run_frames
from pipeline.sim.mudpulse import simulate_mudpulse
from pipeline.sim.run import simulate_run
from tests.drift_helpers import scenario, track
from transports.base import RawFrame
from transports.decode import EventKind
from transports.mudpulse import decode_pressure
from transports.mudpulse.frames import frame_json
from transports.testing.memory import MemoryTransport

EXACT_RTOL = 1e-8  # the sequential pair against the joint conditioning: rounding only
LINEAR_RTOL = 0.02  # a restart's step through the pair against its Jacobian's
RERUN_ATOL = 1e-9
N, M, U = 6, 3, 6  # states, a station's measurements, axis readings
BELOW_DEG = 10.0
MUDPULSE_BELOW_DEG = 25.0  # a second shot at the first few depths


def _spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> FloatArray:
    A = rng.standard_normal((n, n))
    return np.asarray(scale * (A @ A.T / n + 0.1 * np.eye(n)))


def _conditioned(
    mean: FloatArray, cov: FloatArray, A_x: FloatArray, A_o: FloatArray, o: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance of ``A_x xi`` given ``A_o xi = o``, ``xi ~ N(mean, cov)``."""
    S = A_o @ cov @ A_o.T
    G = np.linalg.solve(S, A_o @ cov @ A_x.T).T
    return A_x @ mean + G @ (o - A_o @ mean), A_x @ cov @ A_x.T - G @ A_o @ cov @ A_x.T


def test_the_pair_is_both_shots_conditioned_on_at_once() -> None:
    """Linear shots, random Jacobians: the first shot against the references (with their
    error), a restart's step and the walk between the shots, then the pair; the second shot's
    state after it is the joint Gaussian's given the first shot and the pair (mean and
    covariance), the references' error counted once. Also with nothing learnt from the first
    shot (its gain None): then the pair alone; and with a transition ``F`` between the shots
    (drift rates: ``x_2 = F x_1 + step``)."""
    rng = np.random.default_rng(16)
    for trial in range(12):
        moving = trial >= 6  # the second six: a transition between the shots, not I
        P0, V = _spd(rng, N), _spd(rng, N, 0.3)  # prior; the restart's variance and the walk
        Sigma1, Sigma2 = (np.diag(rng.uniform(0.2, 1.0, U)) for _ in range(2))
        R_ref = np.diag(rng.uniform(0.2, 1.0, M))
        H1, Ju1 = rng.standard_normal((M, N)), rng.standard_normal((M, U))
        # the pair's rows of each shot: the station's three, then inclination and azimuth
        J1 = np.vstack([H1 + 0.1 * rng.standard_normal((M, N)), rng.standard_normal((2, N))])
        J2 = rng.standard_normal((N_PAIR, N))
        Ju1_pair = np.vstack([Ju1, rng.standard_normal((2, U))])
        Ju2_pair = rng.standard_normal((N_PAIR, U))
        m0, dx = rng.standard_normal(N), rng.standard_normal(N)
        # xi = [x1, n1, ref error, step between the shots, n2]
        blocks = [P0, Sigma1, R_ref, V, Sigma2]
        cov = np.zeros((sum(b.shape[0] for b in blocks),) * 2)
        at = np.cumsum([0] + [b.shape[0] for b in blocks])
        for k, b in enumerate(blocks):
            cov[at[k] : at[k + 1], at[k] : at[k + 1]] = b
        mean = np.concatenate([m0, np.zeros(U + M), dx, np.zeros(U)])
        xi = mean + np.linalg.cholesky(cov) @ rng.standard_normal(mean.size)
        pick = [np.eye(mean.size)[at[k] : at[k + 1]] for k in range(len(blocks))]
        x1_of, n1_of, ref_of, step_of, n2_of = pick
        F = np.eye(N) + 0.3 * rng.standard_normal((N, N)) if moving else np.eye(N)
        x2_of = F @ x1_of + step_of
        # what each shot reads: the station's measurement less its prediction at the truth
        # (the readings' noise and the references' error), the pair's difference of readings
        o1_of = H1 @ x1_of - Ju1 @ n1_of - ref_of
        op_of = J2 @ x2_of - J1 @ x1_of - (Ju2_pair @ n2_of - Ju1_pair @ n1_of)
        o1, op = o1_of @ xi, op_of @ xi
        learnt = trial % 3 != 2
        # the filter: the first shot, the predict with the step, the pair
        R1 = Ju1 @ Sigma1 @ Ju1.T + R_ref
        S1 = H1 @ P0 @ H1.T + R1
        K1 = np.linalg.solve(S1, H1 @ P0).T
        y1 = o1 - H1 @ m0
        update = StationUpdate(P0, H1, K1, y1, S1) if learnt else None
        m1 = m0 + K1 @ y1 if learnt else m0
        I_KH = np.eye(N) - K1 @ H1
        P1 = I_KH @ P0 @ I_KH.T + K1 @ R1 @ K1.T if learnt else P0
        m2, P2 = F @ m1 + dx, F @ P1 @ F.T + V
        R_w = Ju1_pair @ Sigma1 @ Ju1_pair.T + Ju2_pair @ Sigma2 @ Ju2_pair.T
        pair = ShotPair(J2 @ m2 - J1 @ m1 - op, J1, J2, Ju1_pair, Ju2_pair, R_w)
        first = first_shot(update, P1, Ju1, np.sqrt(np.diag(Sigma1)))
        H, R, y = pair.of_second(first, P2, F if moving else None)
        S = H @ P2 @ H.T + R
        K = np.linalg.solve(S, H @ P2).T
        x_post, P_post = m2 + K @ y, P2 - K @ S @ K.T
        # the oracle: both shots at once (the first only where it was learnt from)
        A_o = np.vstack([o1_of, op_of]) if learnt else op_of
        o = np.concatenate([o1, op]) if learnt else op
        want_x, want_P = _conditioned(mean, cov, x2_of, A_o, o)
        np.testing.assert_allclose(x_post, want_x, rtol=EXACT_RTOL, atol=EXACT_RTOL)
        np.testing.assert_allclose(P_post, want_P, rtol=EXACT_RTOL, atol=EXACT_RTOL)


def _tracked_pair() -> tuple[DriftTracker, int]:
    """A tracked run with second shots near vertical, and a pair taken with its first shot."""
    run = simulate_run(scenario(2, n_stations=10, second_shot_below_deg=BELOW_DEG))
    tracker = track(run, smooth=False).tracker
    pair = next(p for p in tracker.second_shots[1:] if p.status == "accepted")
    return tracker, pair.index


def test_a_restart_between_two_shots_is_in_their_pair() -> None:
    """The doctor's step between the two shots of a pair: the filter is taken again from the
    second shot, whose pair compares the stepped state with the first shot's unstepped one (its
    innovation moves by the step through the second shot's Jacobian; the step's variance adds
    to the pair's ``S`` through it); the step withdrawn, every record is as before."""
    tracker, k = _tracked_pair()
    before = tracker.history
    pair = tracker.second_shots[k]
    first, second = before[pair.first], before[pair.second]
    t_between = 0.5 * (first.station.t_end_s + second.station.t_start_s)
    n = tracker.x.size
    model = tracker.model
    terms2 = model.terms(second.station.v[None, :], np.array([second.station.temp_c]))
    J2 = shot_values(model, terms2, first.x)[1]

    dx = np.zeros(n)
    dx[0] = 0.3  # mG on A: the pair sees it near vertical
    again = tracker.restart(t_between, dx, np.zeros(n), "a step between the shots")
    assert again[0].index == pair.second
    stepped = tracker.second_shots[k]
    assert stepped.status == "accepted"
    shift = stepped.y - pair.y
    np.testing.assert_allclose(
        shift, -J2 @ dx, rtol=LINEAR_RTOL, atol=LINEAR_RTOL * np.abs(J2 @ dx).max()
    )

    var = np.zeros(n)
    var[1] = 0.2**2  # mG^2 on B
    tracker.restart(t_between, np.zeros(n), var, "an uncertain step between the shots")
    widened = tracker.second_shots[k]
    grown = J2[:, 1] ** 2 * var[1]
    np.testing.assert_allclose(
        widened.y_sigma**2 - pair.y_sigma**2, grown, rtol=1e-6, atol=1e-9 * grown.max()
    )

    tracker.restart(t_between, np.zeros(n), np.zeros(n), "withdrawn")
    for a, b in zip(before, tracker.history, strict=True):
        np.testing.assert_allclose(b.x, a.x, atol=RERUN_ATOL)
    np.testing.assert_allclose(tracker.second_shots[k].y, pair.y, atol=RERUN_ATOL)


def test_a_rejected_pair_is_an_event_and_the_rows_say_which_shot() -> None:
    """A run looking for second shots, its gate made tight enough to reject some pairs: every
    row carries its shot and its pair's verdict (the pair's columns after the tracker's), each
    rejected pair is one ``pair`` event on the terminal, and the second shot of a rejected pair
    was taken as a station on its own."""
    run = simulate_run(scenario(3, n_stations=8, second_shot_below_deg=BELOW_DEG))
    config = TrackerConfig(gate_confidence=0.3)
    ctx = RunContext(
        calibration=run.tool.calibration(),
        reference=run.reference,
        drift=DriftSettings(config, second_shots=True),
    )
    got, out = CollectSink(), io.StringIO()
    stages = tracking_stages(True, config, second_shots=True)
    assert stage_columns(stages) == TRACKED_COLUMNS + PAIR_COLUMNS
    Runtime(ctx, stages=stages, sinks=[got, TerminalSink(out)]).run(
        MemoryTransport(run_frames(run, "can0").frames())
    )
    surveys = sorted(got.surveys.values(), key=lambda s: s.station)
    depth = [s.station for s in run.stations]
    assert [s.shot for s in surveys] == [
        2 if k and depth[k] == depth[k - 1] else 1 for k in range(len(depth))
    ]
    seconds = [s for s in surveys if s.shot == 2]
    assert seconds
    assert all(s.pair is not None for s in seconds)
    assert all(s.pair is None for s in surveys if s.shot == 1)
    rejected = [s for s in seconds if s.pair is not None and s.pair.status == "rejected"]
    assert rejected, "a gate this tight rejects some pairs"
    events = [e for e in got.events if e.kind is EventKind.PAIR]
    assert [e.data["station"] for e in events] == [s.station for s in rejected]
    lines = out.getvalue().splitlines()
    for s in rejected:
        assert s.pair is not None
        assert s.pair.reason
        assert any(
            f"station {s.station} (shot 2): its pair with shot 1 rejected" in ln for ln in lines
        )
        assert s.drift is not None
        assert not math.isnan(s.drift.nis)
    for s in surveys:
        row = s.row()
        assert row["shot"] == s.shot
        assert row["pair"] == ("" if s.pair is None else s.pair.status)
        assert any(f"station {s.station} " in ln and f"shot {s.shot}" in ln for ln in lines)


def test_a_mud_pulse_tool_s_two_shots_at_one_depth_are_a_pair() -> None:
    """A mud-pulse tool shot twice at a depth sends both SURVEY frames in the pumping period
    after it; the surface decoder names the one pumps-off stretch both were taken in, and the
    drift stage takes them as a pair (the frames do not time the shots apart: the drift over
    the whole stretch allowed for): every second shot's pair accepted, the shots at every
    other depth paired with nothing."""
    run = simulate_run(scenario(4, n_stations=8, second_shot_below_deg=MUDPULSE_BELOW_DEG))
    mp = simulate_mudpulse(run)
    sent = [f.station for f in mp.frames if f.type == "survey"]
    assert sent == list(range(len(run.stations)))  # every shot's survey is sent, in order
    frames = decode_pressure(mp.pressure_psi, mp.rate_hz)
    stream = "rig1/4242"
    raw = [
        RawFrame(f["time_s"], f"mudpulse/{f['type']}", frame_json(f), stream=stream)
        for f in frames
        if f["valid"]
    ]
    ctx = RunContext(
        calibration=run.tool.calibration(),
        reference=run.reference,
        drift=DriftSettings(second_shots=True),
    )
    got = CollectSink()
    Runtime(ctx, stages=tracking_stages(True, second_shots=True), sinks=[got]).run(
        MemoryTransport(raw)
    )
    surveys = sorted(got.surveys.values(), key=lambda s: s.station)
    assert [s.reading.source for s in surveys] == ["mudpulse"] * len(run.stations)
    depth = [s.station for s in run.stations]
    assert [s.shot for s in surveys] == [
        2 if k and depth[k] == depth[k - 1] else 1 for k in range(len(depth))
    ]
    seconds = [s for s in surveys if s.shot == 2]
    assert len(seconds) == len(run.scenario.second_shots) > 0
    assert all(s.pair is not None and s.pair.status == "accepted" for s in seconds)
