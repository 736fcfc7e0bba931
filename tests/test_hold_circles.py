"""Issue 16: a hold around a failed or tilted triad no longer freezes the rotating stretches
where no held sensor enters the lateral magnetometer circle.

The circle's centre is made of H_X and H_Y (:mod:`estimators.drift.rotation_circle`): failed
accelerometers are no part of it, nor is a tilt of Z (its own row of ``m``); a failed Z's reading
is, through the bench's cross-axis terms (``m_XZ``, ``m_YZ``: ~0.8 mrad of a dead Z's error of
tens of thousands of nT), as are X and Y themselves. Oracle: the Kalman update of the circle
alone, the held triad's states left where they were (Schmidt consider states).
"""

from __future__ import annotations

import numpy as np
import pytest

from estimators.core.reference import Reference
from estimators.drift.rotation_circle import RotationReading
from estimators.drift.tracker import DriftTracker
from pipeline.sim.tool import draw_tool

REF = Reference(1.0, 46639.0, 49.0, 0.0)
CENTRE_NT = np.array([80.0, -60.0])  # a lateral bias the circle shows, nT
CENTRE_SIGMA_NT = 5.0


def _circle() -> RotationReading:
    return RotationReading(
        stream="", t_start_s=100.0, t_end_s=400.0, centre_nt=CENTRE_NT,
        centre_cov=np.eye(2) * CENTRE_SIGMA_NT**2, radius_nt=20000.0, lever_nt=np.zeros(3),
        shock_max_g=0.0, turns=500.0, n_samples=3000,
    )  # fmt: skip


HOLDS: tuple[tuple[tuple[str, ...], bool, bool], ...] = (
    # failed sensors, the caller vouches for the circles, the circle is learnt
    (("A",), False, True),
    (("B", "C"), False, True),
    (("Z",), True, True),  # a tilted Z
    (("Z",), False, False),  # a failed Z: its reading is in H_X, H_Y
    (("X",), True, False),
    (("A", "Z"), True, False),  # two triads: a full hold
    ((), False, False),
)


@pytest.mark.parametrize(("failed", "circles", "learnt"), HOLDS)
def test_the_circle_is_learnt_around_a_hold_its_sensors_do_not_enter(
    failed: tuple[str, ...], circles: bool, learnt: bool
) -> None:
    tracker = DriftTracker(draw_tool(9).calibration(), REF)
    names = tracker.model.names
    x0, P0 = tracker.x.copy(), tracker.P.copy()
    tracker.hold("the doctor's verdict", failed, circles=circles)
    rot = tracker.update_rotation(_circle())
    if not learnt:
        assert rot.status == "frozen"
        np.testing.assert_array_equal(tracker.x, x0)
        return
    assert rot.status == "accepted"
    assert rot.reason == "circle learnt around the hold: the doctor's verdict"
    lateral = [names.index("b_X_nt"), names.index("b_Y_nt")]
    # the lateral biases move as the update of the circle alone would move them (the prior is
    # wide against the circle's 5 nT, and nothing else is known: to the centre, nearly)
    np.testing.assert_allclose(tracker.x[lateral], CENTRE_NT, atol=2.0)
    sensor = [n.split("_")[1] for n in names]
    held = [k for k, s in enumerate(sensor) if s in "ABC" or (s == "Z" and "Z" in failed)]
    np.testing.assert_array_equal(tracker.x[held], x0[held])
    np.testing.assert_array_equal(np.diag(tracker.P)[held], np.diag(P0)[held])
