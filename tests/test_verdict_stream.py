"""Issue 16 (part D): the doctor's verdict drives the survey stream, and a fitted step is a
restart of the drift tracker, not drift.

Oracles: the simulator's truth (every station's attitude and coefficients), the bench
calibration alone on the same stations (the ratios' denominator), the degraded survey's own
maths (:func:`estimators.doctor.degraded_survey.degraded_surveys`), the calibration with a
fitted change folded in (:func:`estimators.doctor.faults.corrected_calibration`), and the RTS
smoother run on the stretch before an impact alone.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.doctor.degraded_survey import degraded_surveys
from estimators.doctor.faults import Correction, corrected_calibration, vectors_without_axis
from estimators.doctor.solution import SolutionPlan, plan_at, restart_step, solve
from estimators.drift.smoothing import rts_smooth, rts_smooth_segments
from estimators.drift.tracker import STATE_NAMES, DriftTracker
from pipeline.sim import FaultSpec, ImpactSpec, simulate_run
from pipeline.sim.outputs import write_outputs
from pipeline.sim.readings import station_readings
from tests.conftest import run_cli
from tests.drift_helpers import matched_scenario, nees_in_band, nis_band, rms, truth_states
from tests.verdict_runs import Streamed, fault_scenario, stream, streamed

Report = Callable[[str], None]
SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")

# the faults the simulator makes, each with the solution the verdict should put in force
FAULTS: tuple[tuple[FaultSpec, str], ...] = (
    (FaultSpec("X", "dead"), "without X"),
    (FaultSpec("Y", "stuck"), "without Y"),
    (FaultSpec("C", "dead"), "without C"),
    (FaultSpec("A", "scale_change", 0.03), "without A"),  # 10x the tolerance: gross, failed
    (FaultSpec("B", "bias_jump", 0.005), "corrected B"),
    (FaultSpec("Z", "bias_jump", 1500.0), "corrected Z"),
)
SEEDS = (1, 2)
MAX_RATIO = 1.0  # the goal: never worse than the bench calibration alone
CSV_DIGITS = 1e-5  # the survey CSV's angles are written to 5 decimals (bench-csv.md)
EXACT = 1e-9  # a shift or a segment smoothed alone, against its oracle (state units)
N_STATES = len(STATE_NAMES)  # whatever the tracker's state holds


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, int], Streamed]:
    return {(f"{f.sensor}:{f.kind}", seed): streamed(seed, f) for f, _ in FAULTS for seed in SEEDS}


def test_after_the_doctor_acts_no_survey_is_worse_than_the_bench_calibration_alone(
    runs: dict[tuple[str, int], Streamed], report: Report
) -> None:
    lines = [
        "fault                 seed  solution after         live before   after      "
        "smoothed before   after    (inc, azi x bench-only RMS; smoothed after, deg RMS)"
    ]
    worst = 0.0
    for (name, seed), s in runs.items():
        expected = {f"{f.sensor}:{f.kind}": label for f, label in FAULTS}[name]
        after = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if a}
        assert len(after) == 1
        assert next(iter(after)).startswith(expected)
        assert {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if not a} == {"full"}
        r = [s.ratios(w, a) for w in ("live", "smoothed") for a in (False, True)]
        inc, azi = s.errors("smoothed")
        lines.append(
            f"{name:20s} {seed:5d}  {next(iter(after)):22s}"
            + "".join(f"  {i:4.2f} {z:4.2f}" for i, z in r)
            + f"   {rms(inc[s.after]):.3f} {rms(azi[s.after]):.3f}"
        )
        worst = max(worst, *(v for pair in r for v in pair))
    lines.append(f"worst ratio {worst:.2f} (goal <= {MAX_RATIO})")
    report("\n".join(lines))
    assert worst <= MAX_RATIO


def test_a_dead_sensor_s_surveys_are_the_degraded_survey_s_from_the_tracked_calibration(
    runs: dict[tuple[str, int], Streamed],
) -> None:
    """Every survey after the impact is the rebuilt solution: the same angles as
    ``degraded_surveys`` on the vectors of the tracker's calibration at that station."""
    s = runs[("X:dead", 1)]
    ref = s.run.reference
    history = s.tracker.history
    n = 0
    for v, after in zip(s.smoothed, s.after, strict=True):
        if not after:
            continue
        rec = v.drift
        assert rec is not None
        cal = s.tracker.model.corrected(rec.x)
        r = v.reading
        V0, c = vectors_without_axis(
            cal, "mag", r.v[None, 3:], np.array([r.temp_c]), np.array([r.t_mid_s]), (), 0
        )
        G = cal.gravity(r.v[None, :3], np.array([r.temp_c]))
        d = degraded_surveys(G, V0, "X", ref, column=c)
        assert v.azi_deg == pytest.approx(float(d.azi_deg[0]), abs=1e-9)
        assert v.inc_deg == pytest.approx(float(d.inc_deg[0]), abs=1e-9)
        assert v.solution_holds == bool(d.holds[0] and d.within_limits[0])
        assert v.inc_bench_deg == float(v.bench.inc_deg[0])  # the full bench solution beside
        n += 1
    assert n >= 9
    assert len(history) == len(s.smoothed)


def test_a_fitted_step_restarts_the_tracker_and_the_smoother_does_not_cross_it(
    runs: dict[tuple[str, int], Streamed],
) -> None:
    s = runs[("B:bias_jump", 1)]
    (restart,) = s.tracker.restarts
    assert restart.t_s == pytest.approx(s.run.impacts[0].time_s, abs=0.01)
    b = STATE_NAMES.index("b_B_mg")
    # the doctor's fitted +5 mg, within 3 sigma of what it says, moves the state there
    assert abs(restart.dx[b] - 5.0) <= 3 * np.sqrt(restart.var[b])
    assert np.count_nonzero(restart.dx) == 1
    # the stations since the impact were held: each carries the state before it plus the step
    t_s = restart.t_s
    last = max((r for r in s.tracker.history if r.time_s < t_s), key=lambda r: r.time_s)
    first = min((r for r in s.tracker.history if r.time_s > t_s), key=lambda r: r.time_s)
    assert first.status == "frozen"
    np.testing.assert_allclose(first.x - last.x, restart.dx, atol=EXACT)
    # the survey after the impact is the tracker's, under the verdict
    after = next(v for v, a in zip(s.smoothed, s.after, strict=True) if a)
    assert after.drift is not None
    assert after.drift.smoothed
    assert after.inc_deg == float(after.drift.corrected.inc_deg[0])


def test_restart_shifts_held_records_exactly_and_replaces_itself() -> None:
    run = simulate_run(fault_scenario(3, None, n=12, after=5))
    cal, ref = run.tool.calibration(), run.reference
    readings = station_readings(run)
    t_imp = run.impacts[0].time_s

    def tracker(hold_after: bool) -> DriftTracker:
        t = DriftTracker(cal, ref)
        for st in readings:
            if hold_after and st.t_start_s > t_imp:
                t.hold("held for the test")
            t.update(st)
        return t

    plain = tracker(True)
    dx = np.zeros(N_STATES)
    var = np.zeros(N_STATES)
    j = STATE_NAMES.index("b_Y_nt")
    dx[j], var[j] = 300.0, 40.0**2
    shifted = tracker(True)
    shifted.restart(t_imp, 2 * dx, 4 * var, "a first estimate")
    rewritten = shifted.restart(t_imp, dx, var, "the final estimate")
    after = [r for r in plain.history if r.time_s > t_imp]
    assert [r.index for r in rewritten] == [r.index for r in after]
    for a, b in zip(after, shifted.history[-len(after) :], strict=True):
        np.testing.assert_allclose(b.x - a.x, dx, atol=EXACT)
        np.testing.assert_allclose(np.diag(b.P) - np.diag(a.P), var, atol=1e-6)
        assert b.corrected.azi_deg[0] != a.corrected.azi_deg[0]
    for a, b in zip(plain.history, shifted.history, strict=True):
        if a.time_s < t_imp:
            np.testing.assert_array_equal(a.x, b.x)
    # the smoothed stretch before the restart is that stretch smoothed alone
    short = DriftTracker(cal, ref)
    for st in readings:
        if st.t_start_s < t_imp:
            short.update(st)
    k = len(short.history)
    for a, b in zip(short.smooth(), shifted.smooth()[:k], strict=True):
        np.testing.assert_allclose(a.x, b.x, atol=EXACT)
    # withdrawn: as if never restarted
    shifted.restart(t_imp, np.zeros(N_STATES), np.zeros(N_STATES), "withdrawn")
    assert shifted.restarts == []
    for a, b in zip(plain.history, shifted.history, strict=True):
        np.testing.assert_allclose(a.x, b.x, atol=EXACT)
    with pytest.raises(ValueError, match="var >= 0"):
        shifted.restart(t_imp, dx, -var, "negative")


def test_segments_smoothed_alone_and_one_segment_as_before() -> None:
    rng = np.random.default_rng(4)
    n, m = 9, 3
    xs = rng.standard_normal((n, m))
    A = rng.standard_normal((n, m, m))
    Ps = A @ A.transpose(0, 2, 1) + np.eye(m)
    Fs = np.broadcast_to(np.eye(m), (n, m, m))
    Qs = np.broadcast_to(0.1 * np.eye(m), (n, m, m))
    whole, P_whole, _ = rts_smooth(xs, Ps, Fs, Qs)
    x1, P1 = rts_smooth_segments(xs, Ps, Fs, Qs)
    np.testing.assert_array_equal(whole, x1)
    np.testing.assert_array_equal(P_whole, P1)
    x2, _ = rts_smooth_segments(xs, Ps, Fs, Qs, [4])
    np.testing.assert_array_equal(x2[:4], rts_smooth(xs[:4], Ps[:4], Fs[:4], Qs[:4])[0])
    np.testing.assert_array_equal(x2[4:], rts_smooth(xs[4:], Ps[4:], Fs[4:], Qs[4:])[0])
    assert not np.allclose(x2[3], whole[3])


def test_restart_step_is_the_fitted_change_in_state_units() -> None:
    """A bias jump and a scale change, as a step of the state, give the calibration the fit's
    correction gives (oracle: ``corrected_calibration``)."""
    run = simulate_run(fault_scenario(5, None, n=4, after=1))
    tracker = DriftTracker(run.tool.calibration(), run.reference)
    x = np.linspace(-50.0, 50.0, N_STATES)
    changes = (
        Correction("A", "scale_change", (0.03,), 0.0, (0.002,)),
        Correction("B", "bias_jump", (0.005,), 0.0, (0.0006,)),
        Correction("Z", "bias_jump", (1500.0,), 0.0, (40.0,)),
    )
    plan = SolutionPlan(0.0, None, changes)
    dx, var = restart_step(plan, x)
    got = tracker.model.corrected(x + dx)
    want = corrected_calibration(tracker.model.corrected(x), changes)
    for kind in ("accel", "mag"):
        np.testing.assert_allclose(got.require(kind).sf, want.require(kind).sf, rtol=1e-12)
        np.testing.assert_allclose(got.require(kind).bias, want.require(kind).bias, atol=1e-12)
    assert var[STATE_NAMES.index("b_B_mg")] == pytest.approx(0.6**2)
    assert plan.label == "corrected A +3.00 %; corrected B +5.0 mg; corrected Z +1500 nT"
    assert SolutionPlan(0.0, "X", changes[1:2]).label == "without X; corrected B +5.0 mg"
    assert plan_at({10.0: plan}, 5.0) is None
    assert plan_at({10.0: plan}, 11.0) is plan
    # folded into the bench calibration (no tracker): the same solution as the restart's
    st = station_readings(run)[2]
    solved = solve(plan, tracker.model.corrected(x), st.v, st.temp_c, st.t_mid_s, run.reference,
                   fold_corrections=True)  # fmt: skip
    assert solved is not None
    terms = tracker.model.terms(st.v[None, :], np.array([st.temp_c]))
    direct = tracker.model.surveys(terms, (x + dx)[None, :])
    assert solved.surveys.azi_deg[0] == pytest.approx(float(direct.azi_deg[0]), abs=1e-9)
    assert solved.surveys.inc_deg[0] == pytest.approx(float(direct.inc_deg[0]), abs=1e-9)


CONSISTENCY_SEEDS = range(8)


def test_consistency_after_a_restart(report: Report) -> None:
    """NEES of the observed states and NIS on the stations after the restart, on runs whose
    truth is the filter's model (matched drift, noise and reference scatter) with a 5 mg bias
    jump of B at a jar after station 23: within their 95 % bands as on a healthy run."""
    nis: list[float] = []
    in_band: list[bool] = []
    as_tilt: list[int] = []
    for seed in CONSISTENCY_SEEDS:
        scen = dataclasses.replace(
            matched_scenario(seed),
            impacts=(ImpactSpec(23),),
            fault=FaultSpec("B", "bias_jump", 0.005),
        )
        s = stream(simulate_run(scen))
        if not s.tracker.restarts:
            # on stations at one inclination a tilt of B towards C is that bias shift, in the
            # residuals and in the jumps the doctor's tracker learns (tests/test_tilt_jumps.py):
            # corrected as the tilt (no restart), the run is still no worse than bench-only
            (label,) = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if a}
            assert label.startswith("corrected B tilt"), label
            assert max(s.ratios("live", True) + s.ratios("smoothed", True)) <= 1.0
            as_tilt.append(seed)
            continue
        assert len(s.tracker.restarts) == 1
        truth = truth_states(s.run, s.run.tool.calibration())
        first = s.tracker.restarts[0].t_s
        for rec, x_true in zip(s.tracker.history, truth, strict=True):
            if rec.time_s < first or rec.status != "accepted":
                continue
            nis.append(rec.nis)
            in_band.append(nees_in_band(rec, x_true) is True)  # none observed: out of band
    n = len(nis)
    mean_nis, nis_lo, nis_hi = nis_band(nis)
    frac = float(np.mean(in_band))
    report(
        f"after the restart, {len(CONSISTENCY_SEEDS) - len(as_tilt)} runs, {n} accepted "
        f"stations: NEES of the observed states in its 95 % band {100 * frac:.1f} %; mean NIS "
        f"{mean_nis:.3f} in [{nis_lo:.3f}, {nis_hi:.3f}]; read as a B tilt: seeds {as_tilt}"
    )
    assert len(as_tilt) <= 1  # seed 3 (scores 26.5 against 26.8): the bias is the rule
    assert frac >= 0.90
    assert nis_lo <= mean_nis <= nis_hi


def test_replay_carries_the_solution_to_every_output(tmp_path: Path) -> None:
    """A stuck magnetometer: the CSV's `solution` column, the terminal line, the MCAP surveys
    and the WITSML trajectory all carry the solution without it, from the first judgement on."""
    run = simulate_run(fault_scenario(6, FaultSpec("Y", "stuck"), n=12, after=4))
    write_outputs(run, tmp_path, ("mcap", "cal", "truth"))
    out, rec, xml = tmp_path / "s.csv", tmp_path / "r.mcap", tmp_path / "w.xml"
    r = run_cli(
        "replay", tmp_path / "run.mcap", "--cal", tmp_path / "cal_true.json", *SITE,
        "--surveys", out, "--record", rec, "--witsml", xml,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert [row["solution"] for row in rows] == ["full"] * 5 + ["without Y"] * 7
    lines = [ln for ln in r.stderr.splitlines() if re.search(r"station \d+ at", ln)]
    assert sum("solution: without Y" in ln for ln in lines) >= 7
    assert not any("solution:" in ln for ln in lines[:5])
    with rec.open("rb") as f:
        docs = [
            json.loads(m.data)
            for _, ch, m in make_reader(f).iter_messages()
            if ch.topic.startswith("/surveys/")
        ]
    last = {d["station"]: d for d in docs}  # the last revision each
    assert [last[k]["solution"] for k in sorted(last)] == [row["solution"] for row in rows]
    assert [last[k]["inc_deg"] for k in sorted(last)] == pytest.approx(
        [float(row["inc_deg"]) for row in rows], abs=CSV_DIGITS
    )
    truth = json.loads((tmp_path / "truth.json").read_text())["stations"]
    azi_err = [float(row["azi_deg"]) - t["azi_deg"] for row, t in zip(rows, truth, strict=True)]
    assert max(abs(e) for e in azi_err[5:]) < 1.0  # bench-only, the stuck Y is degrees off
    incs = [float(v) for v in re.findall(r"<Incl uom=\"dega\">([-0-9.e]+)<", xml.read_text())]
    assert incs == pytest.approx([float(row["inc_deg"]) for row in rows], abs=CSV_DIGITS)
