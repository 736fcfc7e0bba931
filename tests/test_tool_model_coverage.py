"""The tool's own error model is honest: coverage of the true positions by its ellipsoids.

Simulated runs with known truth (the simulator's true attitude at every station gives the true
path): the drift tracker runs over each, RTS-smoothed as ``replay`` does, and the surveyed path
is compared with the true one. The fraction of stations whose true position lies inside the
1-, 2- and 3-sigma ellipsoids (Mahalanobis distance, 3 degrees of freedom) is set against normal
theory: 19.9 %, 73.9 %, 97.1 %.

What is under test is the sensor part (what ``--model tool`` changes): the simulated tool has
no depth, declination, misalignment or sag errors, so the models here hold the sensor terms and
ISCWSA's depth terms, whose errors are drawn and applied to the surveyed stations (without them
the ellipsoids would have no along-hole size; the other non-sensor terms stay ISCWSA's in both
models and are nothing the truth has). The runs drift as the tracker assumes (its random walk at
the sheets' rates, ``matched_scenario``, as the tracker's own consistency test): the tool's model
is only as honest as the tracker's covariance.

Three models side by side: the tool's with the tracker's covariance (as a live stage has it),
the tool's with the sigmas alone (what a survey CSV carries: the states' correlations dropped,
so conservative), and ISCWSA's generic sensor terms (expected to over-cover).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.stats import chi2

from estimators.core.sensor_model import FloatArray
from estimators.core.wellpath import minimum_curvature
from estimators.drift import BIAS_SCALE, SF_SCALE
from estimators.uncertainty import (
    ISCWSA_MWD_REV5,
    SENSOR_CODES,
    STANDARD_GRAVITY_MS2,
    SourceTerms,
    StationAttitudes,
    Stations,
    SurveyReference,
    position_covariance,
    sensor_jacobian,
    tracker_sources,
)
from pipeline.sim.run import simulate_run
from tests.drift_helpers import (
    DECLINATION_DEG,
    DIP_DEG,
    FIELD_NT,
    matched_scenario,
    perturbed,
    prior_draw,
    track,
)

Report = Callable[[str], None]

RUNS = 120
SIGMAS = (1, 2, 3)
NORMAL = tuple(100 * float(chi2.cdf(k * k, 3)) for k in SIGMAS)  # 19.9, 73.9, 97.1
WITHIN_POINTS = 3.0  # "within a few percent"
OVER_POINTS = 10.0  # the generic model's over-coverage at 1 and 2 sigma, at least
DEPTH_CODES = ("DRFR", "DSFS", "DSTG")
REFERENCE = SurveyReference(STANDARD_GRAVITY_MS2, FIELD_NT, DIP_DEG, DECLINATION_DEG)
DEPTH = ISCWSA_MWD_REV5.without(
    [c for c in ISCWSA_MWD_REV5.codes if c not in DEPTH_CODES], "ISCWSA Rev 5 depth terms"
)
GENERIC = ISCWSA_MWD_REV5.without(
    [c for c in ISCWSA_MWD_REV5.codes if c not in DEPTH_CODES + SENSOR_CODES],
    "ISCWSA Rev 5 sensor and depth terms",
)
STATE_SCALE = np.concatenate([BIAS_SCALE, np.full(6, SF_SCALE)])  # state units -> g, nT, 1


@dataclass
class Coverage:
    d2: dict[str, list[float]]

    def percent(self, model: str) -> tuple[float, ...]:
        d2 = np.asarray(self.d2[model])
        return tuple(100 * float(np.mean(d2 <= k * k)) for k in SIGMAS)


def _one_run(seed: int, rng: np.random.Generator) -> dict[str, FloatArray]:
    """Squared Mahalanobis distances of the true positions, per model, stations 1.. of a run."""
    run = simulate_run(matched_scenario(seed))
    bench = perturbed(run.tool.calibration(), prior_draw(seed))
    recs = track(run, bench, circle_floor_nt=0.0).smoothed  # the simulator has no whirl
    best = [r.corrected for r in recs]
    md = np.array([s.md_m for s in run.stations])
    inc = np.array([b.inc_deg[0] for b in best])
    azi = np.array([b.azi_deg[0] for b in best]) + DECLINATION_DEG
    att = StationAttitudes.of(
        inc_deg=inc,
        azi_mag_deg=azi - DECLINATION_DEG,
        gtf_deg=np.array([b.gtf_deg[0] for b in best]),
        gl_g=np.array([b.gl_g[0] for b in best]),
        hl_nt=np.array([b.hl_nt[0] for b in best]),
        dip_deg=np.array([b.dip_deg[0] for b in best]),
        temp_c=np.array([r.station.temp_c for r in recs]),
    )
    jac = sensor_jacobian(att, bench)
    P = np.array([r.P for r in recs]) * np.outer(STATE_SCALE, STATE_SCALE)
    sigma = np.sqrt(np.diagonal(P, axis1=1, axis2=2))
    st = Stations.build(md, inc, azi, minimum_curvature(md, inc, azi).tvd_m, REFERENCE)
    # the depth errors the simulator does not make: drawn from ISCWSA's terms, applied
    depth = SourceTerms.of_model(DEPTH, st, REFERENCE)
    z = rng.standard_normal((len(depth.codes), md.size))
    z[~depth.random] = z[~depth.random, :1]
    d_md = np.einsum("sk,sk->k", z, depth.w[:, :, 0])
    d_md[0] = 0.0
    surveyed = minimum_curvature(md + d_md, inc, azi)
    true = minimum_curvature(
        md,
        [s.inc_deg for s in run.stations],
        np.array([s.azi_deg for s in run.stations]) + DECLINATION_DEG,
    )
    err = np.stack(
        [
            surveyed.north_m - true.north_m,
            surveyed.east_m - true.east_m,
            surveyed.tvd_m - true.tvd_m,
        ],
        axis=-1,
    )[1:]
    covariances = {
        "tool": position_covariance(DEPTH, st, REFERENCE, [tracker_sources(jac, P)]),
        "tool, CSV sigmas": position_covariance(
            DEPTH,
            st,
            REFERENCE,
            [tracker_sources(jac, sigma[:, :, None] * np.eye(12) * sigma[:, None, :])],
        ),
        "generic ISCWSA": position_covariance(GENERIC, st, REFERENCE),
    }
    return {
        name: np.einsum("ni,nij,nj->n", err, np.linalg.inv(C[1:]), err)
        for name, C in covariances.items()
    }


@pytest.fixture(scope="module")
def coverage() -> Coverage:
    rng = np.random.default_rng(14)
    d2: dict[str, list[float]] = {}
    for seed in range(RUNS):
        for name, values in _one_run(seed, rng).items():
            d2.setdefault(name, []).extend(values.tolist())
    return Coverage(d2)


@pytest.mark.slow
def test_the_tools_ellipsoids_cover_as_normal_theory_says(
    coverage: Coverage, report: Report
) -> None:
    n = len(coverage.d2["tool"])
    report(f"coverage of the true positions, {RUNS} simulated runs, {n} stations (% inside):")
    report(f"  {'model':<18} {'1 sigma':>8} {'2 sigma':>8} {'3 sigma':>8}")
    report(f"  {'normal theory':<18} " + " ".join(f"{p:8.1f}" for p in NORMAL))
    for model in coverage.d2:
        report(f"  {model:<18} " + " ".join(f"{p:8.1f}" for p in coverage.percent(model)))
    tool = coverage.percent("tool")
    for got, want in zip(tool, NORMAL, strict=True):
        assert abs(got - want) <= WITHIN_POINTS
    generic = coverage.percent("generic ISCWSA")
    assert generic[0] >= NORMAL[0] + OVER_POINTS
    assert generic[1] >= NORMAL[1] + OVER_POINTS
    # the survey CSV's sigmas alone are conservative: never under, over at 1 sigma
    csv = coverage.percent("tool, CSV sigmas")
    assert all(got >= want - WITHIN_POINTS for got, want in zip(csv, NORMAL, strict=True))
    assert csv[0] >= NORMAL[0] + WITHIN_POINTS
