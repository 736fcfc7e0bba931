"""The well against its plan (estimators.core.plan_compare): hand-computed cases, welleng's
minimum curvature as the outside oracle, and the projection to the bit on the simulated build."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from estimators.core.plan_compare import (
    Trajectory,
    closest_on_plan,
    closure_azimuth_deg,
    project_to_bit,
    vertical_section,
)
from tests.conftest import run_cli

EXACT_M = 1e-9  # closed-form cases: rounding only
WELLENG_M = 1e-6  # two implementations of the same formulas
NEWTON_M = 1e-4  # the closest point, against a 1 cm brute-force search refined the same way
BIT_INC_DEG = 0.1  # the bound on the projection to bit
DLS_TOL = 1e-9


def test_horizontal_plan_high_is_up_and_right_is_right_looking_down_the_hole() -> None:
    # due east, horizontal, from the origin: a point 2 m south and 3 m above, 300 m along
    plan = Trajectory.from_stations([0.0, 1000.0], [90.0, 90.0], [90.0, 90.0])
    off = closest_on_plan(plan, [[-2.0, 300.0, -3.0]])
    assert off.plan_md_m[0] == pytest.approx(300.0, abs=EXACT_M)
    assert off.high_m[0] == pytest.approx(3.0, abs=EXACT_M)
    assert off.right_m[0] == pytest.approx(2.0, abs=EXACT_M)  # south is right, looking east
    assert off.distance_m[0] == pytest.approx(math.sqrt(13.0), abs=EXACT_M)


def test_outside_a_build_arc_is_low_side() -> None:
    # a quarter circle from vertical to horizontal (north): centre at (R, 0, 0); the point 2 m
    # outward from the arc at 45 deg is 2 m low, on the plan at half its length
    length = 900.0
    R = length / (math.pi / 2)
    plan = Trajectory.from_stations([0.0, length], [0.0, 90.0], [0.0, 0.0])
    th = math.pi / 4
    q = np.array([R * (1 - math.cos(th)), 0.0, R * math.sin(th)])
    outward = np.array([-math.cos(th), 0.0, math.sin(th)])
    off = closest_on_plan(plan, [q + 2.0 * outward, q - 5.0 * outward])
    np.testing.assert_allclose(off.plan_md_m, [length / 2] * 2, atol=1e-6)
    np.testing.assert_allclose(off.high_m, [-2.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(off.right_m, [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(off.distance_m, [2.0, 5.0], atol=1e-6)
    # on the arc itself: its exact position and direction
    p, t = plan.at([length / 2])
    np.testing.assert_allclose(p[0], q, atol=EXACT_M * R)
    np.testing.assert_allclose(t[0], [math.sin(th), 0.0, math.cos(th)], atol=EXACT_M)
    assert plan.path.dls_deg_per_30m[1] == pytest.approx(90.0 * 30.0 / length, abs=DLS_TOL)


def test_projection_at_constant_build_and_turn_by_hand() -> None:
    well = Trajectory.from_stations([0.0, 30.0, 60.0], [10.0, 13.0, 16.0], [40.0, 42.0, 44.0])
    bit = project_to_bit(well, 15.0)
    np.testing.assert_allclose(bit.md_m, [15.0, 45.0, 75.0])
    np.testing.assert_allclose(bit.inc_deg, [10.0, 14.5, 17.5])
    np.testing.assert_allclose(bit.azi_deg, [40.0, 43.0, 45.0])
    # the bit's position is the minimum-curvature step from the last survey
    whole = Trajectory.from_stations([0.0, 30.0, 60.0, 75.0], [10, 13, 16, 17.5], [40, 42, 44, 45])
    np.testing.assert_allclose(bit.xyz[2], whole.xyz[3], atol=EXACT_M)
    # the turn is wrapped: 359 -> 1 turns 2 deg right, not 358 left
    across = project_to_bit(Trajectory.from_stations([0.0, 30.0], [30, 30], [359, 1]), 15.0)
    assert across.azi_deg[1] == pytest.approx(2.0)


def test_section_and_closure() -> None:
    xyz = np.array([[0.0, 0.0, 0.0], [30.0, 40.0, 100.0]])
    assert closure_azimuth_deg(xyz) == pytest.approx(math.degrees(math.atan2(40, 30)))
    np.testing.assert_allclose(vertical_section(xyz, closure_azimuth_deg(xyz)), [0.0, 50.0])
    np.testing.assert_allclose(vertical_section(xyz, 90.0), [0.0, 40.0])
    assert closure_azimuth_deg(np.zeros((1, 3))) == 0.0


def _welleng_survey(md: np.ndarray, inc: np.ndarray, azi: np.ndarray):  # type: ignore[no-untyped-def]
    we = pytest.importorskip("welleng")
    return we.survey.Survey(md=md, inc=inc, azi=azi, start_nev=[0.0, 0.0, 0.0], deg=True)


def _plan_and_well() -> tuple[Trajectory, np.ndarray, np.ndarray, np.ndarray]:
    md = np.array([0.0, 400.0, 700.0, 1000.0, 1300.0, 1700.0])
    inc = np.array([0.0, 0.0, 18.0, 36.0, 50.0, 50.0])
    azi = np.array([0.0, 30.0, 35.0, 40.0, 45.0, 45.0])
    plan = Trajectory.from_stations(md, inc, azi)
    rng = np.random.default_rng(13)
    w_md = np.arange(450.0, 1650.0, 30.0)
    w_inc = np.interp(w_md, md, inc) + rng.normal(0.0, 1.5, w_md.size)
    w_azi = np.interp(w_md, md, azi) + rng.normal(0.0, 2.0, w_md.size)
    return plan, w_md, np.clip(w_inc, 0, None), w_azi


def test_paths_and_dls_against_welleng() -> None:
    plan, md, inc, azi = _plan_and_well()
    s = _welleng_survey(md, inc, azi)
    ours = Trajectory.from_stations(md, inc, azi)
    np.testing.assert_allclose(ours.xyz, np.column_stack([s.n, s.e, s.tvd]), atol=WELLENG_M)
    # welleng's DLS is deg per 30 m with metres
    np.testing.assert_allclose(ours.path.dls_deg_per_30m[1:], s.dls[1:], atol=1e-6)
    # positions between stations: welleng's interpolation of the plan against ours
    we = pytest.importorskip("welleng")
    sp = _welleng_survey(plan.md_m, plan.inc_deg, plan.azi_deg)
    dense = we.survey.interpolate_survey(sp, step=10.0)
    p, _ = plan.at(dense.md)
    np.testing.assert_allclose(p, np.column_stack([dense.n, dense.e, dense.tvd]), atol=1e-5)


def test_closest_point_against_welleng_brute_force() -> None:
    we = pytest.importorskip("welleng")
    plan, md, inc, azi = _plan_and_well()
    sw = _welleng_survey(md, inc, azi)
    tie = closest_on_plan(plan, [[0.0, 0.0, 0.0]])  # the well from the plan's origin
    assert tie.distance_m[0] == pytest.approx(0.0)
    points = np.column_stack([sw.n, sw.e, sw.tvd])
    # the well's first station sits on the plan at its MD: shift it there
    p0, _ = plan.at([md[0]])
    points = points + p0[0]
    off = closest_on_plan(plan, points)
    sp = _welleng_survey(plan.md_m, plan.inc_deg, plan.azi_deg)
    dense = we.survey.interpolate_survey(sp, step=0.01)
    q = np.column_stack([dense.n, dense.e, dense.tvd])
    d = np.sqrt(((points[:, None, :] - q[None, :, :]) ** 2).sum(-1))
    np.testing.assert_allclose(off.distance_m, d.min(axis=1), atol=NEWTON_M)
    np.testing.assert_allclose(off.plan_md_m, dense.md[d.argmin(axis=1)], atol=0.02)
    np.testing.assert_allclose(np.hypot(off.high_m, off.right_m), off.distance_m, atol=1e-6)


@pytest.fixture(scope="module")
def build_section(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated build section: 16 stations building 20 -> 50 deg and turning 40 -> 55 deg."""
    from pipeline.sim import Scenario, simulate_run
    from pipeline.sim.outputs import write_outputs

    folder = tmp_path_factory.mktemp("build")
    sc = Scenario(
        seed=13,
        n_stations=16,
        inc_start_deg=20.0,
        inc_end_deg=50.0,
        azi_end_deg=55.0,
        drill_s=120.0,
    )
    write_outputs(simulate_run(sc), folder, ("can-log", "cal", "truth"))
    return folder


def test_projection_to_bit_on_the_simulated_build_section(
    build_section: Path, report: Callable[[str], None]
) -> None:
    """The section's surveys, replayed, projected 15 m ahead, against the inclination the
    simulator drilled there (truth.json); the first survey has no course behind it."""
    out = build_section / "surveys.csv"
    site = ("--site", "31.32,48.68", "--date", "2026-12-01")
    r = run_cli(
        "replay",
        build_section / "run.log",
        "--cal",
        build_section / "cal_true.json",
        *site,
        "--surveys",
        out,
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    with out.open() as f:
        rows = list(csv.DictReader(f))
    truth = json.loads((build_section / "truth.json").read_text())["stations"]
    t_md = np.array([s["md_m"] for s in truth])
    t_inc = np.array([s["inc_deg"] for s in truth])
    inc = np.array([float(row["inc_deg"]) for row in rows])
    azi = np.array([float(row["azi_true_deg"]) for row in rows])
    bit = project_to_bit(Trajectory.from_stations(t_md, inc, azi), 15.0)
    inside = bit.md_m <= t_md[-1]
    err = np.abs(bit.inc_deg[inside] - np.interp(bit.md_m[inside], t_md, t_inc))[1:]
    report(f"projection to bit 15 m ahead, simulated build: max |inc error| {err.max():.3f} deg")
    assert err.max() < BIT_INC_DEG, err
