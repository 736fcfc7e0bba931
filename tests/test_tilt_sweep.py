"""Issue 16's tilt sweep on the accelerometers A and C: 0.2, 0.3 and 0.4 deg, seeds 1 to 4, each
run through the replay chain with the doctor's alerts, scored against the simulator's truth.

Goal: on every run, after the doctor acts, no worse than the bench calibration alone, live and
smoothed, on the stations after the jar and (smoothed) before it. Oracles: the truth's
attitudes and tilt, the bench-only surveys of the same stations.

Every tilt the doctor judges is corrected, not surveyed without the sensor: an accelerometer's
tilt is corrected while its fit's sigma is within half the tolerance
(``DoctorConfig.well_determined_accel_tilt``); at the quarter every other change keeps, 14 of
these runs were surveyed ``without A`` or ``without C``, worse on most.
"""

from __future__ import annotations

import re

import pytest

from estimators.drift.tracker import DriftTracker
from pipeline.sim import FaultSpec
from tests.verdict_runs import Streamed, streamed, tilts_at_the_quarter

MAX_RATIO = 1.0  # the goal: never worse than the bench calibration alone
TILT_TOL_DEG = 0.05  # a corrected tilt's size against the truth's
SIZES_DEG = (0.2, 0.3, 0.4)
SEEDS = (1, 2, 3, 4)
# judged unchanged (its best fit, an A tilt of 3.3 mrad against the true 3.5, gains 11 of the
# 16 chi-square the doctor asks of a change): the tracker takes the tilt for drift. Judging it
# would not meet the goal either: corrected by the true tilt the run is 1.24x live and 1.27x
# smoothed inclination, by the fitted one 1.11x and 1.13x, surveyed without A 1.04x and 1.09x
# (the bench-only error after its jar is 0.046 deg RMS: at its toolfaces the tilt towards B
# hardly moves inclination, and the tracker holds the triad a tilt was found in)
UNJUDGED = {("A", 0.2, 3)}
_TILT = re.compile(r"corrected (\w) tilt ([+-][\d.]+)/([+-][\d.]+) deg")


def _worst(s: Streamed) -> tuple[float, str]:
    cases = {
        "live after": s.ratios("live", True),
        "smoothed after": s.ratios("smoothed", True),
        "smoothed before": s.ratios("smoothed", False),
    }
    return max((max(r), f"{k} {r[0]:.2f}/{r[1]:.2f}") for k, r in cases.items())


def _solution_after(s: Streamed) -> str:
    (label,) = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if a}
    return label


@pytest.mark.parametrize(
    ("sensor", "size", "seed"),
    [
        (sensor, size, seed)
        for sensor in ("A", "C")
        for size in SIZES_DEG
        for seed in SEEDS
        if (sensor, size, seed) not in UNJUDGED  # its own test
    ],
)
def test_a_tilted_accelerometer_is_no_worse_than_the_bench_calibration_alone(
    sensor: str, size: float, seed: int
) -> None:
    s = streamed(seed, FaultSpec(sensor, "misalignment", size))
    worst, where = _worst(s)
    label = _solution_after(s)
    assert worst <= MAX_RATIO, f"{label}: {where}"
    # what the doctor put in force is the tilted sensor's tilt, corrected: never another
    # sensor's change, nor the sensor left out
    tilt = _TILT.match(label)
    assert tilt is not None, label
    assert tilt.group(1) == sensor, label
    # tilted towards the next sensor of the triad: A->B, C->A, both the first term
    assert abs(float(tilt.group(2)) - size) < TILT_TOL_DEG, label


@pytest.mark.parametrize(("sensor", "size", "seed"), [("A", 0.2, 3), ("A", 0.2, 4)])
def test_the_smoother_is_cut_at_every_jar(sensor: str, size: float, seed: int) -> None:
    """The stations before a jar never take what the stations after it show, whether the jar
    was judged unchanged (seed 3) or a sensor failed (seed 4: no restart either)."""
    fault = FaultSpec(sensor, "misalignment", size)
    s = streamed(seed, fault)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DriftTracker, "cut", lambda self, t_s: None)
        uncut = streamed(seed, fault)
    before, before_uncut = s.ratios("smoothed", False), uncut.ratios("smoothed", False)
    assert max(before) <= MAX_RATIO, before
    assert before[0] < before_uncut[0], (before, before_uncut)
    # live, the cut changes nothing
    assert s.ratios("live", True) == uncut.ratios("live", True)


@pytest.mark.xfail(strict=True, reason="A 0.2 deg seed 3 is judged unchanged: 1.34x live inc")
@pytest.mark.parametrize(("sensor", "size", "seed"), sorted(UNJUDGED))
def test_the_unjudged_small_tilt(sensor: str, size: float, seed: int) -> None:
    s = streamed(seed, FaultSpec(sensor, "misalignment", size))
    worst, where = _worst(s)
    assert worst <= MAX_RATIO, where


def test_a_well_determined_accelerometer_tilt_is_corrected_not_left_out() -> None:
    """C 0.4 deg seed 3: its fit's sigma is 0.36 of the tolerance, over the quarter a bias
    shift must meet to be corrected. Corrected, its surveys after the jar beat those without C
    (0.55/0.61 -> 0.32/0.36 live on main, inclination/azimuth): both oracles are the truth."""
    fault = FaultSpec("C", "misalignment", 0.4)
    corrected = streamed(3, fault)
    with tilts_at_the_quarter():
        left_out = streamed(3, fault)
    assert _solution_after(corrected).startswith("corrected C tilt")
    assert _solution_after(left_out) == "without C"
    for which in ("live", "smoothed"):
        better, worse = corrected.ratios(which, True), left_out.ratios(which, True)
        assert better[0] < worse[0], (which, better, worse)  # inclination
        assert better[1] < worse[1], (which, better, worse)  # azimuth
