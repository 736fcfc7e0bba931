"""The simulated tool made a chunk at a time, as the monitor plays it: the whole run's frames and
truth, byte for byte, with memory flat in the run's length."""

from __future__ import annotations

import json
import math
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.sim import FaultSpec, ImpactSpec, Scenario, plan_run, simulate_run
from pipeline.sim.can_outputs import chunk_frames, run_frames
from pipeline.sim.live import SimulatedSource
from pipeline.sim.run import RunPlan
from pipeline.sim.timeline import ROTARY, STATIC
from transports.base import FrameBlock
from transports.can.logs import write_log

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ("t_s", "can_id", "dlc", "data", "flags")
SHORT_S = 40.0, 60.0  # a station, a drilling stretch

# jar impacts (their stretches slide; the others rotate or slide by the seed), and a damaged
# sensor of each way the fault acts (a channel held, a bias jump, more noise) across chunk edges
CASES = [
    Scenario(
        seed=1,
        n_stations=4,
        impacts=(ImpactSpec(1),),
        fault=FaultSpec("Y", "stuck"),
        station_s=SHORT_S[0],
        drill_s=SHORT_S[1],
    ),
    Scenario(
        seed=2,
        n_stations=5,
        impacts=(ImpactSpec(1, fraction=0.3), ImpactSpec(3, fraction=0.8)),
        fault=FaultSpec("B", "bias_jump", 0.005),
        station_s=SHORT_S[0],
        drill_s=SHORT_S[1],
    ),
    Scenario(seed=3, n_stations=4, impacts=(ImpactSpec(2),), fault=FaultSpec("Z", "noisy", 4.0)),
]
CHUNKS_S = (1.0, 7.0, 61.0, 300.0)


def _same(a: FrameBlock, b: FrameBlock) -> None:
    for column in COLUMNS:
        np.testing.assert_array_equal(getattr(a, column), getattr(b, column), err_msg=column)


def _edges_inside(plan: RunPlan, chunk_s: float) -> set[str]:
    """What the chunks' edges cut through: a static station, a rotary stretch, a shock burst."""
    segs = plan.segs
    edges = np.arange(chunk_s, plan.t_end_s, chunk_s)
    cut = set()
    for kind, name in ((STATIC, "station"), (ROTARY, "rotation")):
        inside = (
            (segs.kind == kind)[:, None] & (segs.t0[:, None] < edges) & (edges < segs.t1[:, None])
        )
        if inside.any():
            cut.add(name)
    if any(((lo < edges) & (edges < hi)).any() for lo, hi in plan.clock.windows):
        cut.add("shock")
    return cut


@pytest.mark.parametrize("sc", CASES, ids=lambda sc: f"seed{sc.seed}")
def test_chunked_frames_are_the_whole_runs_byte_for_byte(sc: Scenario) -> None:
    whole = run_frames(simulate_run(sc))
    plan = plan_run(sc)
    cut: set[str] = set()
    for chunk_s in CHUNKS_S:
        blocks = list(chunk_frames(plan, chunk_s))
        assert len(blocks) == math.ceil(plan.t_end_s / chunk_s)
        _same(FrameBlock.concatenate(blocks), whole)
        cut |= _edges_inside(plan, chunk_s)
    assert cut == {"station", "rotation", "shock"}


def test_chunk_edges_cut_a_station_a_rotation_and_a_shock_burst() -> None:
    """The check above is not vacuous: its smallest chunks cut through all three in each case,
    and a jar impact's burst (1 kHz for 2 s) is split down the middle by the 1 s chunks."""
    for sc in CASES:
        plan = plan_run(sc)
        assert _edges_inside(plan, 1.0) == {"station", "rotation", "shock"}
        lo, hi = plan.clock.windows[0]
        t = np.concatenate([s.t_s for s in plan.chunks(1.0)])
        burst = t[(t >= lo) & (t < hi)]
        assert burst.size == round((hi - lo) * sc.burst_rate_hz)


def test_the_chunked_run_is_the_shipped_recording_and_its_truth(tmp_path: Path) -> None:
    """Against files the whole-run simulator made (recordings/README.md): the frames of
    ``short-dump/run.log`` (through the same writer) and ``jar-damaged/truth.json``."""
    sc = Scenario(n_stations=3, station_s=SHORT_S[0], drill_s=SHORT_S[1]).at_default_drift_rate()
    write_log(tmp_path / "run.log", FrameBlock.concatenate(list(chunk_frames(plan_run(sc), 7.0))))
    assert (tmp_path / "run.log").read_bytes() == (
        ROOT / "recordings/short-dump/run.log"
    ).read_bytes()
    shipped = (ROOT / "recordings/jar-damaged/truth.json").read_text()
    plan = plan_run(Scenario.from_mapping(json.loads(shipped)["scenario"]))
    assert json.dumps(plan.truth.truth_mapping(), indent=1) + "\n" == shipped


@pytest.mark.parametrize("chunk_s", [7.0, 300.0])
def test_the_simulated_source_plays_a_plan_as_the_whole_run(chunk_s: float) -> None:
    sc = CASES[1]
    src = SimulatedSource(plan_run(sc), 0.0, chunk_s=chunk_s)
    got = []
    while not src.at_end:
        got += [i for i in src.receive_batch(5000, 0.1) if isinstance(i, FrameBlock)]
    _same(FrameBlock.concatenate(got), run_frames(simulate_run(sc)))
    # batches as the whole run's frames give them: across chunks, as many as asked for
    assert [len(b) for b in got[:-1]] == [5000] * (len(got) - 1)
    assert 0 < len(got[-1]) <= 5000


def _peak_mb(make: Callable[[], object]) -> float:
    """Peak memory Python allocated (numpy's arrays included) while ``make`` ran."""
    tracemalloc.start()
    try:
        make()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 1e6


def _scenario(n_stations: int) -> Scenario:
    return Scenario(n_stations=n_stations, impacts=(ImpactSpec(2),), station_s=20.0, drill_s=40.0)


def test_playing_a_run_takes_memory_flat_in_its_samples() -> None:
    """Planning a run and making every frame a chunk at a time, as the monitor's source does:
    from 48 stations to 400 (28,000 samples to 240,000) the peak grows by what the plan holds
    per station and per second of thermal history (2.7 kB a station measured), under 2 % of
    what the whole run's samples and frames take per station (306 kB)."""

    def played(n_stations: int) -> Callable[[], int]:
        return lambda: sum(len(b) for b in chunk_frames(plan_run(_scenario(n_stations))))

    def whole() -> FrameBlock:
        return run_frames(simulate_run(_scenario(48)))

    played(4)()  # what the first run imports and caches is not the run's
    whole()
    short, long = _peak_mb(played(48)), _peak_mb(played(400))
    per_station_mb = (long - short) / (400 - 48)
    whole_per_station_mb = _peak_mb(whole) / 48
    assert per_station_mb < 0.02 * whole_per_station_mb, (short, long, whole_per_station_mb)
