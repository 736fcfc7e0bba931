"""The bench fit's progress and its blocks of rows: what a long calibration reports as it goes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from estimators.bench import FitProgress, fit_triad
from estimators.bench import problem as problem_module
from estimators.bench.stand import AccelStand
from pipeline.sim import Scenario, draw_tool, simulate_stand, stand_grid
from pipeline.sim.run import scenario_reference

BLOCK = 50  # rows per block here, so that 288 positions take several


@pytest.fixture(scope="module")
def stand() -> AccelStand:
    rows = simulate_stand(draw_tool(1), stand_grid(), scenario_reference(Scenario(seed=1)), seed=1)
    return AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, rows.toolface_deg)


def test_progress_counts_every_block_of_every_pass_and_each_step(
    stand: AccelStand, monkeypatch: pytest.MonkeyPatch
) -> None:
    whole = fit_triad(stand, 30)
    monkeypatch.setattr(problem_module, "BLOCK_ROWS", BLOCK)
    seen: list[FitProgress] = []
    fit = fit_triad(stand, 30, progress=seen.append)
    n = len(stand)
    # the same fit, a block of rows at a time: equal to the rounding of the sums
    np.testing.assert_allclose(
        fit.coefficients.to_vector(), whole.coefficients.to_vector(), rtol=1e-12, atol=1e-18
    )
    assert fit.iterations == whole.iterations
    assert {p.rows_total for p in seen} == {n}
    assert {p.kind for p in seen} == {"accel"}
    blocks = [min(k + BLOCK, n) for k in range(0, n, BLOCK)]
    # each accepted step once, as the solver accepts it (each solve counts from 1)
    is_step = [b.iteration > a.iteration for a, b in itertools.pairwise(seen)]
    accepted = [p for p, step in zip(seen[1:], is_step, strict=True) if step]
    assert all(p.rows_done == n for p in accepted)
    assert [p.E for p in accepted[-fit.iterations :]] == [h.E for h in fit.history]
    assert [p.iteration for p in accepted[-fit.iterations :]] == list(range(1, fit.iterations + 1))
    # and every pass over the rows block by block, in order, to the last row
    passes = [seen[0].rows_done] + [
        p.rows_done for p, step in zip(seen[1:], is_step, strict=True) if not step
    ]
    assert len(passes) % len(blocks) == 0
    assert passes == blocks * (len(passes) // len(blocks))
    assert len(passes) // len(blocks) > fit.iterations  # the start and every step at least
    assert seen[0].iteration == 0
    assert np.isnan(seen[0].E)
