"""Station detection on raw samples: every static survey found, nothing else, the same in
blocks as in one piece."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators.core.samples import FLOW, OVERFLOW_BITS, Samples
from estimators.core.stations import (
    StationCriteria,
    StationDetector,
    candidates,
    detect_stations,
)
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from pipeline.sim.run import SimulatedRun

SC = Scenario(n_stations=6, station_s=40.0, drill_s=90.0, impacts=(ImpactSpec(2, peak_g=800.0),))


@functools.cache
def run() -> SimulatedRun:
    return simulate_run(SC)


def test_every_station_found_at_its_mid_time_and_inside_its_dwell() -> None:
    r = run()
    found = detect_stations(r.samples)
    assert len(found) == len(r.stations)
    for s, truth in zip(found, r.stations, strict=True):
        assert abs(s.t_mid_s - truth.t_mid_s) < 3.0
        assert truth.t_start_s <= s.t_start_s < s.t_end_s < truth.t_end_s
        assert s.n_samples > 0.8 * (SC.station_s - 2 * StationCriteria.trim_s) * SC.rate_hz
        assert s.status & FLOW == 0
        np.testing.assert_allclose(
            s.v,
            r.samples.select((r.samples.t_s >= s.t_start_s) & (r.samples.t_s <= s.t_end_s)).v.mean(
                axis=0
            ),
        )
    # the station after the jar impact carries its shock
    assert found[3].shock_max_g == pytest.approx(800.0, rel=0.01)
    assert max(s.shock_max_g for i, s in enumerate(found) if i != 3) < 10.0


@settings(max_examples=20)
@given(st.lists(st.integers(min_value=1, max_value=5000), min_size=1, max_size=30))
def test_blocks_give_the_same_stations_as_one_piece(sizes: list[int]) -> None:
    s = run().samples
    whole = detect_stations(s)
    det = StationDetector()
    got = []
    i = 0
    k = 0
    while i < len(s):
        n = sizes[k % len(sizes)]
        got += det.feed(s.select(slice(i, i + n)))
        i += n
        k += 1
    got += det.flush()
    assert len(got) == len(whole)
    for a, b in zip(got, whole, strict=True):
        assert (a.t_start_s, a.t_end_s, a.n_samples, a.shock_max_g) == (
            b.t_start_s,
            b.t_end_s,
            b.n_samples,
            b.shock_max_g,
        )
        np.testing.assert_array_equal(a.v, b.v)


def _modified(samples: Samples, mask: np.ndarray, **changes: np.ndarray) -> Samples:
    out = Samples(
        samples.t_s, samples.v.copy(), samples.temp_c, samples.shock_g, samples.status.copy()
    )
    for name, value in changes.items():
        getattr(out, name)[mask] = value
    return out


def test_pumps_on_is_never_a_station() -> None:
    s = run().samples
    on = _modified(s, np.ones(len(s), bool), status=s.status | FLOW)
    assert detect_stations(on) == []
    # unless asked to ignore the flow flag (a tool without a flow switch)
    assert len(detect_stations(on, StationCriteria(require_pumps_off=False))) == len(run().stations)


def test_a_turning_tool_is_not_still() -> None:
    r = run()
    s = r.samples
    m = r.station_mask(1)
    t = s.t_s[m] - s.t_s[m][0]
    angle = np.radians(1.0 * t)  # 1 deg/s about the tool axis: the tool is not still
    v = s.v[m].copy()
    for j0 in (0, 3):
        x, y = v[:, j0].copy(), v[:, j0 + 1].copy()
        v[:, j0] = x * np.cos(angle) - y * np.sin(angle)
        v[:, j0 + 1] = x * np.sin(angle) + y * np.cos(angle)
    turned = _modified(s, m, v=v)
    found = detect_stations(turned)
    assert len(found) == len(r.stations) - 1
    assert not any(r.stations[1].t_start_s <= f.t_mid_s <= r.stations[1].t_end_s for f in found)


def test_short_dwells_and_motion_split_a_station() -> None:
    r = run()
    s = r.samples
    st1 = r.stations[1]
    # a knock in the middle of station 1: two still pieces of ~18 s, each too short for 20 s
    knock = (s.t_s > st1.t_mid_s - 0.5) & (s.t_s < st1.t_mid_s + 0.5)
    bumped = _modified(s, knock, v=s.v[knock] + 0.2)
    strict = StationCriteria(min_duration_s=20.0)
    assert len(detect_stations(bumped, strict)) == len(r.stations) - 1
    lenient = StationCriteria(min_duration_s=10.0)
    assert len(detect_stations(bumped, lenient)) == len(r.stations) + 1


def test_pending_run_is_visible_while_it_lasts() -> None:
    r = run()
    s = r.samples
    det = StationDetector()
    inside = s.t_s < r.stations[0].t_mid_s
    assert det.feed(s.select(inside)) == []
    assert det.pending_s == pytest.approx(r.stations[0].t_mid_s, abs=0.2)
    found = det.feed(s.select(~inside))
    assert len(found) == len(r.stations) - 1  # the last one closes at the end of input
    assert len(det.flush()) == 1


@pytest.mark.parametrize("channel", [1, 4])
def test_one_noisy_channel_does_not_hide_the_stations(channel: int) -> None:
    """A sensor a shock left noisy (B at 10 mg, Y at 1500 nT per sample) must not stop the
    stations after it being found; two noisy channels of one triad are motion, not a station."""
    r = run()
    s = r.samples
    rng = np.random.default_rng(5)
    sigma = 0.03 if channel < 3 else 0.12  # volts: 10 mg, 1500 nT at nominal scale
    v = s.v.copy()
    v[:, channel] += rng.normal(0.0, sigma, len(s))
    noisy = _modified(s, np.ones(len(s), bool), v=v)
    found = detect_stations(noisy)
    assert len(found) == len(r.stations)
    for f, truth in zip(found, r.stations, strict=True):
        assert truth.t_start_s <= f.t_start_s < f.t_end_s <= truth.t_end_s
        assert f.v_std is not None
        assert f.v_std[channel] > 0.5 * sigma  # the station carries the noise it saw
    strict = StationCriteria(one_noisy_channel=False)
    assert detect_stations(noisy, strict) == []
    v[:, channel + 1 if channel in (0, 1, 3, 4) else channel - 1] += rng.normal(0.0, sigma, len(s))
    assert detect_stations(_modified(s, np.ones(len(s), bool), v=v)) == []


def test_overflow_samples_are_left_out_unless_asked_for() -> None:
    r = run()
    s = r.samples
    st1 = r.stations[1]
    inside = (s.t_s >= st1.t_start_s) & (s.t_s <= st1.t_end_s)
    two = OVERFLOW_BITS["A"] | OVERFLOW_BITS["Z"]
    clipped = _modified(s, inside, status=s.status[inside] | two)
    assert len(detect_stations(clipped)) == len(r.stations) - 1
    kept = detect_stations(clipped, StationCriteria(reject_overflow=False))
    assert len(kept) == len(r.stations)
    assert kept[1].status & two == two


def test_one_pinned_sensor_does_not_hide_the_station() -> None:
    """A sensor overflowing at a station (pinned at its rail) keeps the station, its bit in
    the station's status, unless ``one_pinned_channel`` is off."""
    r = run()
    s = r.samples
    st1 = r.stations[1]
    inside = (s.t_s >= st1.t_start_s) & (s.t_s <= st1.t_end_s)
    pinned = _modified(s, inside, status=s.status[inside] | OVERFLOW_BITS["B"])
    found = detect_stations(pinned)
    assert len(found) == len(r.stations)
    assert found[1].status & OVERFLOW_BITS["B"]
    assert not found[0].status & OVERFLOW_BITS["B"]
    strict = StationCriteria(one_pinned_channel=False)
    assert len(detect_stations(pinned, strict)) == len(r.stations) - 1


def test_a_still_tool_across_a_weak_lateral_field_is_still() -> None:
    """The magnetometer pair's angle across a 3600 nT lateral field carries 0.3 deg of noise
    per sample: the turn rate is measured between window means, where it averages down."""
    sc = Scenario(
        seed=7132, n_stations=6, station_s=30.0, drill_s=60.0, inc_start_deg=40.0,
        inc_end_deg=42.0, azi_start_deg=2.0, azi_end_deg=6.0,
    )  # fmt: skip
    r = simulate_run(sc)
    lateral_nt = [float(np.hypot(*st.H[:2])) for st in r.stations]
    assert max(lateral_nt) < 4000.0  # the tool points nearly along the field
    assert len(detect_stations(r.samples)) == len(r.stations)


@pytest.mark.parametrize("pinned_ok", [True, False])
def test_a_candidate_has_at_most_the_overflowing_sensors_allowed(pinned_ok: bool) -> None:
    """Every 12-bit status word (can.md's STATUS), its overflow bits counted one by one."""
    status = np.arange(1 << 12, dtype=np.uint16)
    n = len(status)
    samples = Samples(
        np.arange(n, dtype=np.float64), np.zeros((n, 6)), np.zeros(n), np.zeros(n), status
    )
    c = StationCriteria(
        require_pumps_off=False, require_power_good=False, one_pinned_channel=pinned_ok
    )
    n_over = [sum(1 for bit in OVERFLOW_BITS.values() if w & bit) for w in status.tolist()]
    assert candidates(samples, c).tolist() == [k <= (1 if pinned_ok else 0) for k in n_over]
