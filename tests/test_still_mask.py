"""The incremental still mask (estimators.core.stations.StillMask, issue 15): fed a run of
candidate samples in pieces, as a live bus grows it, its verdicts are the whole-array mask's to
the bit; its window statistics are those of each window taken directly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators.core import stations
from estimators.core.samples import POWER_GOOD, Samples
from estimators.core.stations import SampleBuffer, StationCriteria, StillMask, still_mask

C = StationCriteria()
RATE_HZ = 50.0
STD_TOL = 1e-9  # V: cumulative sums against a direct std over 100 samples of a few volts


def _run(seed: int, n: int = 3000) -> Samples:
    """A pumps-off run: still stretches, a turn, a shake, noise, an uneven clock."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 1.5, n) / RATE_HZ)
    v = np.array([0.1, 0.2, 2.9, 1.2, -0.8, 3.1]) + rng.normal(0.0, [1e-3] * 3 + [4e-3] * 3, (n, 6))
    turn = (t > 0.3 * t[-1]) & (t < 0.4 * t[-1])
    angle = np.where(turn, 2.0 * (t - 0.3 * t[-1]), 0.0) + np.where(
        t >= 0.4 * t[-1], 0.2 * t[-1], 0
    )
    v[:, 3] += 0.3 * (np.cos(angle) - 1.0)
    v[:, 4] += 0.3 * np.sin(angle)
    shake = (t > 0.7 * t[-1]) & (t < 0.72 * t[-1])
    v[shake, :3] += rng.normal(0.0, 0.05, (int(shake.sum()), 3))
    return Samples(t, v, np.full(n, 40.0), np.zeros(n), np.full(n, POWER_GOOD, dtype=np.uint16))


def _pieces(run: Samples, cuts: list[int], monkeypatch: pytest.MonkeyPatch) -> np.ndarray:
    monkeypatch.setattr(stations, "STILL_CHUNK", 1)  # every piece worked out as it comes
    m, held = StillMask(C), SampleBuffer()
    i = 0
    for k in sorted(set(cuts)):
        if 0 < k < len(run):
            held.append(run.select(slice(i, k)))
            m.update(held.samples())
            i = k
    held.append(run.select(slice(i, None)))
    m.update(held.samples(), final=True)
    return m.mask()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 1000), cuts=st.lists(st.integers(0, 3000), max_size=40))
def test_pieces_give_the_whole_arrays_mask_to_the_bit(seed: int, cuts: list[int]) -> None:
    run = _run(seed)
    whole = still_mask(run, C)
    assert 0 < whole.sum() < len(run)  # the run has still and moving parts
    with pytest.MonkeyPatch.context() as mp:
        np.testing.assert_array_equal(_pieces(run, cuts, mp), whole)


def test_a_sample_at_a_time_gives_the_whole_arrays_mask(monkeypatch: pytest.MonkeyPatch) -> None:
    run = _run(7, 800)
    np.testing.assert_array_equal(_pieces(run, list(range(800)), monkeypatch), still_mask(run, C))


def test_window_statistics_are_each_windows_own() -> None:
    """The standard deviations behind the verdicts, against ``np.std`` of each window."""
    run = _run(3, 1000)
    t, half = run.t_s, 0.5 * C.window_s
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    sums = stations._Sums()
    sums.extend(run)
    got = stations._window_std(sums, lo, hi)
    direct = np.array([run.v[a:b].std(axis=0) for a, b in zip(lo, hi, strict=True)])
    np.testing.assert_allclose(got, direct, rtol=0.0, atol=STD_TOL)


def test_a_station_close_works_out_at_most_a_chunk_and_a_window() -> None:
    """While the run grows, the verdicts keep up: at its close only the last chunk is left."""
    run = _run(5, 3000)
    m, held = StillMask(C), SampleBuffer()
    for i in range(len(run)):
        held.append(run.select(slice(i, i + 1)))
        m.update(held.samples())
    window = int(C.window_s * RATE_HZ * 1.5)
    assert len(run) - len(m.mask()) <= stations.STILL_CHUNK + window
    m.update(held.samples(), final=True)
    np.testing.assert_array_equal(m.mask(), still_mask(run, C))


def test_sample_buffer_holds_what_was_appended() -> None:
    run = _run(1, 500)
    buf = SampleBuffer()
    for a, b in ((0, 1), (1, 70), (70, 71), (71, 500)):
        buf.append(run.select(slice(a, b)))
    np.testing.assert_array_equal(buf.samples().v, run.v)
    np.testing.assert_array_equal(buf.samples().t_s, run.t_s)
    buf.keep(buf.samples().t_s > run.t_s[300])
    np.testing.assert_array_equal(buf.samples().t_s, run.t_s[301:])
    buf.append(run.select(slice(0, 2)))
    assert len(buf) == 201
    buf.clear()
    assert len(buf) == 0


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(1, 999), max_size=30))
def test_prefix_sums_in_pieces_are_the_whole_runs_to_the_bit(cuts: list[int]) -> None:
    run = _run(11, 1000)
    whole, pieces = stations._Sums(), stations._Sums()
    whole.extend(run)
    for k in sorted(set(cuts)):
        pieces.extend(run.select(slice(0, k)))
    pieces.extend(run)
    for name in ("s1", "s2", "d2", "z", "t"):
        np.testing.assert_array_equal(getattr(pieces, name), getattr(whole, name))
