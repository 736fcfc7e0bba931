"""Issue 16: an axis tilt the doctor judges degraded puts a corrected solution in force, and the
drift tracker does not learn the tilt as drift.

Oracles: the simulator's truth (attitude and coefficients per station), the bench calibration
alone on the same stations (the ratios' denominator), the same runs with the tilt left out of the
verdict (the full solution, as before the change), and the calibration with the tilt folded in
(:func:`estimators.doctor.faults.corrected_calibration`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping

import numpy as np
import pytest

from estimators.core.sensor_model import TriadCoefficients
from estimators.core.survey import compute_surveys
from estimators.doctor import SolutionPlan, plan_of
from estimators.doctor.faults import Correction, corrected_calibration
from estimators.doctor.sensor_judgement import SensorJudgement
from estimators.doctor.solution import restart_step, solve
from estimators.drift.model import N_STATES
from pipeline.runtime.stages import alerts
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.readings import station_readings
from tests.verdict_runs import Streamed, fault_scenario, streamed

Report = Callable[[str], None]

# Z tilted 0.4 deg towards X: 1.2x the H_L tolerance's tilt, judged degraded on both seeds
# (0.2-0.4 deg on Z are; 0.2 deg on A, 0.3 on X are judged failed on some seed, 0.3 on Y ok)
TILT = FaultSpec("Z", "misalignment", 0.4)
SEEDS = (1, 2)
MAX_RATIO = 1.0  # the goal: never worse than the bench calibration alone
EXACT = 1e-9  # deg: the same maths on the same numbers


def _without_tilts(sensors: Mapping[str, SensorJudgement], t_s: float) -> SolutionPlan:
    """The plan before this change: a judged tilt left uncorrected (the full solution)."""
    plan = plan_of(sensors, t_s)
    kept = tuple(c for c in plan.corrections if c.fault != "misalignment")
    return SolutionPlan(plan.t_s, plan.without, kept)


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, int], Streamed]:
    out = {("corrected", seed): streamed(seed, TILT) for seed in SEEDS}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(alerts, "plan_of", _without_tilts)
        out.update({("full", seed): streamed(seed, TILT) for seed in SEEDS})
    return out


def test_a_judged_tilt_is_corrected_and_no_worse_than_the_bench_calibration_alone(
    runs: dict[tuple[str, int], Streamed], report: Report
) -> None:
    lines = ["tilt Z 0.4 deg  seed  solution after                 live after  smoothed after"
             "   (inc, azi x bench-only RMS)"]  # fmt: skip
    for seed in SEEDS:
        for which in ("corrected", "full"):
            s = runs[(which, seed)]
            after = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if a}
            before = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if not a}
            r = [s.ratios(w, True) for w in ("live", "smoothed")]
            lines.append(
                f"{which:15s} {seed:5d}  {next(iter(after)):30s}"
                + "".join(f"  {i:4.2f} {z:4.2f}" for i, z in r)
            )
            assert before == {"full"}
            assert len(after) == 1
            if which == "full":
                assert after == {"full"}
                continue
            assert next(iter(after)).startswith("corrected Z tilt +0.")
            full = runs[("full", seed)]
            for w in ("live", "smoothed"):
                inc, azi = s.ratios(w, True)
                azi_full = full.ratios(w, True)[1]
                assert inc <= MAX_RATIO
                assert azi <= MAX_RATIO
                # the tilt is an azimuth error: the correction must beat leaving it in
                assert azi < azi_full
    report("\n".join(lines))


def test_the_tracker_holds_the_tilted_triad_after_the_final_judgement(
    runs: dict[tuple[str, int], Streamed],
) -> None:
    """From the last judged station on, the tilted Z's states no longer move (the tilt is not
    learnt as drift) while the accelerometers' go on being learnt from G_L and X's and Y's
    from the rotating stretches' circles (a tilt of Z is no part of the lateral components),
    and each survey is no longer the tracker's full solution."""
    s = runs[("corrected", 1)]
    t_s = s.run.impacts[0].time_s
    names = s.tracker.model.names
    z = [names.index("b_Z_nt"), names.index("sf_Z_ppm")]
    lateral = [names.index(n) for n in ("b_X_nt", "b_Y_nt")]
    accel = [k for k, n in enumerate(names) if any(f"_{a}_" in n for a in "ABC")]
    held = [r for r in s.tracker.history if r.time_s > t_s][6:]
    assert len(held) >= 3
    for a, b in itertools.pairwise(held):
        np.testing.assert_array_equal(a.x[z], b.x[z])
    assert any(not np.array_equal(a.x[accel], b.x[accel]) for a, b in itertools.pairwise(held))
    assert any(not np.array_equal(a.x[lateral], b.x[lateral]) for a, b in itertools.pairwise(held))
    circles = [r for r in s.tracker.rotations if r.time_s > held[0].time_s]
    assert circles
    assert all(
        r.status == "accepted" and r.reason.startswith("circle learnt around the hold: ")
        for r in circles
    )
    for v, after in zip(s.live, s.after, strict=True):
        if after and v.drift is not None:
            assert abs(v.azi_deg - float(v.drift.corrected.azi_deg[0])) > EXACT


def test_the_simulated_tilt_is_in_the_truth_from_the_impact_on() -> None:
    run = simulate_run(fault_scenario(3, TILT, n=4, after=1))
    t_s = run.impacts[0].time_s
    m = [TriadCoefficients.from_vector("mag", st.coefficients[30:]).m for st in run.stations]
    bench = run.tool.mag.m
    for st, mi in zip(run.stations, m, strict=True):
        want = bench.copy()
        if st.t_start_s > t_s:
            want[2, 0] += math.radians(TILT.size)  # Z towards X, the next of its triad
        np.testing.assert_array_equal(mi, want)
    # the estimators' model with the true tilt folded in reads the true field back
    readings = station_readings(run)
    cal = run.tool.calibration()
    tilt = Correction("Z", "misalignment", (math.radians(TILT.size), 0.0), t_s)
    tilted_cal = corrected_calibration(cal, (tilt,))
    for st, r in zip(run.stations, readings, strict=True):
        if st.t_start_s < t_s:
            continue
        H = tilted_cal.field(r.v[None, 3:], np.array([r.temp_c]))[0]
        H_plain = cal.field(r.v[None, 3:], np.array([r.temp_c]))[0]
        # drift and noise stay; the tilt's share (0.4 deg of ~50000 nT: ~350 nT) is gone
        assert np.linalg.norm(H - st.H) < 0.5 * np.linalg.norm(H_plain - st.H)


def test_solve_folds_a_tilt_even_where_the_tracker_carries_the_bias_and_scale() -> None:
    run = simulate_run(fault_scenario(5, None, n=4, after=1))
    cal = run.tool.calibration()
    tilt = Correction("Z", "misalignment", (0.005, -0.001), 0.0, (1e-4, 1e-4))
    bias = Correction("B", "bias_jump", (0.005,), 0.0, (0.0006,))
    plan = SolutionPlan(0.0, None, (bias, tilt))
    assert plan.label == "corrected B +5.0 mg; corrected Z tilt +0.29/-0.06 deg"
    st = station_readings(run)[2]
    solved = solve(plan, cal, st.v, st.temp_c, st.t_mid_s, run.reference, fold_corrections=False)
    assert solved is not None
    assert solved.label == plan.label
    only_tilt = corrected_calibration(cal, (tilt,))
    temp = np.array([st.temp_c])
    want = compute_surveys(
        only_tilt.gravity(st.v[None, :3], temp), only_tilt.field(st.v[None, 3:], temp)
    )
    assert solved.surveys.azi_deg[0] == pytest.approx(float(want.azi_deg[0]), abs=EXACT)
    assert solved.surveys.inc_deg[0] == pytest.approx(float(want.inc_deg[0]), abs=EXACT)
    # a restart carries the bias jump alone: the tracker has no state for the tilt
    x = np.zeros(N_STATES)
    dx, _ = restart_step(plan, x)
    dx_bias, _ = restart_step(SolutionPlan(0.0, None, (bias,)), x)
    np.testing.assert_array_equal(dx, dx_bias)
    assert not restart_step(SolutionPlan(0.0, None, (tilt,)), x)[0].any()


# last round's edges (issue 16's closing note): each judged as named, and no worse than the
# bench calibration alone after the jar, live and smoothed, inclination and azimuth
EDGES: tuple[tuple[FaultSpec, int, str], ...] = (
    (FaultSpec("Z", "misalignment", 0.3), 1, "corrected Z tilt"),  # 1.02x live azimuth before
    (FaultSpec("X", "misalignment", 0.3), 1, "without X"),  # judged failed: the rebuild
    (FaultSpec("Y", "misalignment", 0.3), 1, "full"),  # too small to judge: the tracker
)  # and A 0.2 deg on seed 2, judged failed (251x azimuth before): tests/test_without_sign.py


@pytest.mark.parametrize(("fault", "seed", "solution"), EDGES)
def test_the_misalignment_edges_are_no_worse_than_the_bench_calibration_alone(
    fault: FaultSpec, seed: int, solution: str, report: Report
) -> None:
    s = streamed(seed, fault)
    after = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if a}
    assert len(after) == 1
    assert next(iter(after)).startswith(solution)
    ratios = [s.ratios(w, True) for w in ("live", "smoothed")]
    report(
        f"{fault.sensor} tilt {fault.size} deg seed {seed} {next(iter(after))}: after the jar "
        + ", ".join(
            f"{w} {i:.2f} {z:.2f}" for w, (i, z) in zip(("live", "smoothed"), ratios, strict=True)
        )
        + " (inc, azi x bench-only RMS)"
    )
    assert max(max(r) for r in ratios) <= MAX_RATIO
