"""The live view's rows (``reduce_samples``) against the survey maths over every sample."""

from __future__ import annotations

import numpy as np

from estimators.core.samples import FLOW
from estimators.core.survey import compute_surveys
from pipeline.runtime.stages.live_attitude import reduce_samples
from pipeline.sim import Scenario, simulate_run

DT_S = 0.5
GATE_G = 0.01
MEAN_TOL_DEG = 1e-9  # a mean's sum taken in another order (reduceat against pairwise)


def test_rows_are_the_survey_maths_of_every_sample_to_the_bit() -> None:
    """Each row: the whole solution of its interval's last sample, inclination the mean and
    azimuth the circular mean of its quiet samples, all as ``compute_surveys`` gives them over
    every sample at once (the stage works out only what each takes: the same numbers)."""
    run = simulate_run(Scenario(n_stations=2, station_s=20.0, drill_s=10.0, rate_hz=100.0))
    s = run.samples
    cal = run.tool.calibration()
    rows = reduce_samples(s, cal, DT_S, 0.0, 1.0, GATE_G)

    G = cal.gravity(s.v[:, :3], s.temp_c)
    H = cal.field(s.v[:, 3:], s.temp_c)
    every = compute_surveys(G, H, 0.0)
    idx = np.floor(s.t_s / DT_S).astype(np.int64)
    starts = np.flatnonzero(np.concatenate([[True], idx[1:] != idx[:-1]]))
    ends = np.append(starts[1:], len(s)) - 1
    assert len(rows) == len(starts) == 100  # 50 s at 100 Hz
    for name in ("G", "H", "mtf_deg", "gl_g", "hl_nt", "dip_deg", "gtf_deg"):
        np.testing.assert_array_equal(getattr(rows.attitude, name), getattr(every, name)[ends])
    quiet = ((s.status & FLOW) == 0) & (np.abs(every.gl_g - 1.0) <= GATE_G)
    assert 0 < quiet.sum() < len(s)  # both kinds of interval: still and drilling
    for k, (a, b) in enumerate(zip(starts, np.append(starts[1:], len(s)), strict=True)):
        q = quiet[a:b]
        if not q.any():
            assert np.isnan(rows.attitude.inc_deg[k])
            continue
        inc = every.inc_deg[a:b][q]
        assert abs(rows.attitude.inc_deg[k] - inc.mean()) < MEAN_TOL_DEG
        azi = np.radians(every.azi_deg[a:b][q])
        mean = np.mod(np.degrees(np.arctan2(np.sin(azi).sum(), np.cos(azi).sum())), 360.0)
        assert abs(rows.attitude.azi_deg[k] - mean) < MEAN_TOL_DEG
