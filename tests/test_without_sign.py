"""Issue 16: the sign of a rebuilt component where the dip constraint cannot tell it.

Without a failed sensor its component comes from the magnitude (two roots of opposite sign)
and the dip (the sign, ill-conditioned where the other triad's matching component is near 0).
Where the dip cannot tell, a sensor whose change the doctor fitted but will not trust (a tilt,
a gross scale change) still reads the right sign: its reading picks the root. Before, the dip's
noisy value did, and a 0.2 deg tilt of A judged failed on seed 2 gave a toolface reflected at
the last station: azimuth after the jar 251x the bench-only error.

Oracles: exact vectors of known attitudes (``tool_vectors``), and the simulator's truth for the
stream, scored against the bench calibration alone on the same stations.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.reference import Reference
from estimators.core.survey import wrap_deg
from estimators.doctor.degraded_survey import degraded_surveys
from pipeline.sim import FaultSpec
from tests.verdict_runs import Streamed, streamed, tilts_at_the_quarter

REF = Reference(1.0, 46639.0, 49.0, 0.0)
EXACT_DEG = 1e-6  # exact vectors, the same maths: rounding only
MAX_RATIO = 1.0  # the goal: never worse than the bench calibration alone
DIP_NOISE_NT = 50.0  # the magnetometer noise of the degraded survey's error budget


def _ambiguous_a() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Attitudes where G_A is large but H_X near 0 (the dip cannot sign G_A), with H noisy
    by the budget's 50 nT so that the dip's value is off: G, H, and the true G_A."""
    rng = np.random.default_rng(11)
    n = 400
    inc, azi, tf = rng.uniform(20, 80, n), rng.uniform(0, 360, n), rng.uniform(0, 360, n)
    assert REF.field_nt is not None
    assert REF.dip_deg is not None
    G, H = tool_vectors(
        np.radians(inc), np.radians(azi), np.radians(tf), 1.0,
        earth_field_ned(REF.field_nt, REF.dip_deg),
    )  # fmt: skip
    H = H + rng.normal(0.0, DIP_NOISE_NT, H.shape)
    pick = (np.abs(H[:, 0]) < 1500.0) & (np.abs(G[:, 0]) > 0.3)
    assert pick.sum() >= 10
    return G[pick], H[pick], azi[pick], G[pick, 0]


def test_the_failed_axis_reading_picks_the_root_the_dip_cannot() -> None:
    G, H, azi, g_a = _ambiguous_a()
    plain = degraded_surveys(G, H, "A", REF)
    amb = np.array(["ambiguous" in r for r in plain.reasons])
    assert amb.sum() >= 5  # the case at hand: the dip cannot tell
    # the true reading (a tilt of a few mrad leaves it within 1 % of this)
    hinted = degraded_surveys(G, H, "A", REF, sign_hint=g_a * 1.01)
    assert not any("ambiguous" in r for r in np.array(hinted.reasons)[amb])
    assert np.all(np.sign(hinted.component[amb]) == np.sign(g_a[amb]))
    # where the dip could tell, the hint changes nothing
    np.testing.assert_array_equal(hinted.azi_deg[~amb], plain.azi_deg[~amb])
    # a reading of the wrong sign is followed: it is what picks the root
    wrong = degraded_surveys(G, H, "A", REF, sign_hint=-g_a)
    assert np.all(np.sign(wrong.component[amb]) == -np.sign(g_a[amb]))
    # a reading that tells nothing (a dead axis, near the roots' midpoint) leaves it ambiguous
    dead = degraded_surveys(G, H, "A", REF, sign_hint=np.zeros_like(g_a))
    np.testing.assert_array_equal(dead.azi_deg, plain.azi_deg)
    assert dead.reasons == plain.reasons
    # and the right sign gives the azimuth within what the noise allows, the wrong one not
    err_right = np.abs(wrap_deg(hinted.azi_deg[amb] - azi[amb]))
    err_wrong = np.abs(wrap_deg(wrong.azi_deg[amb] - azi[amb]))
    assert np.all(err_right < err_wrong)
    assert np.median(err_right) < 1.0  # deg: 50 nT on ~20000 nT of horizontal field


@pytest.fixture(scope="module")
def tilted_a() -> Streamed:
    # judged failed at the quarter (its fit's sigma 0.28 of the tolerance); corrected since
    with tilts_at_the_quarter():
        return streamed(2, FaultSpec("A", "misalignment", 0.2))


def test_a_tilted_accelerometer_judged_failed_is_no_worse_than_the_bench_calibration_alone(
    tilted_a: Streamed, report: Callable[[str], None]
) -> None:
    s = tilted_a
    after = {v.solution for v, a in zip(s.smoothed, s.after, strict=True) if a}
    assert after == {"without A"}  # the doctor judges the 0.2 deg tilt failed on this seed
    lines = ["A tilted 0.2 deg, seed 2, without A   inc, azi x bench-only RMS after the jar"]
    for which in ("live", "smoothed"):
        inc, azi = s.ratios(which, True)
        lines.append(f"{which:9s} {inc:5.2f} {azi:5.2f}")
        assert inc <= MAX_RATIO
        assert azi <= MAX_RATIO
    # no station after the jar has its toolface reflected (the 154 deg error of before)
    _, azi_err = s.errors("live")
    _, azi_bench = s.errors("bench")
    assert np.max(np.abs(azi_err[s.after])) < 3 * np.max(np.abs(azi_bench[s.after]))
    report("\n".join(lines))
