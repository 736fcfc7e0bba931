"""Calibrations from the sessions users really have: a few positions, tilts known roughly.

Issue 12 item 10: a real IMU's six-position session (imu_tk's Xsens data, six still intervals
picked as a user would, the stand's tilt written as 0, 90 or 180 deg) gave m_AB = m_BA far beyond
any real triad, and a calibration `pipeline survey` refused. `calibrate` must never write what
`survey` refuses: what the data determine less well than the sheet is held at the sheet's prior
(MAP), misalignments stay physical or the fit is refused with the reason. Here on that session
and on simulated stands of six to nine positions placed by hand.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from estimators.bench.fit import fit_triad, prepare_fit
from estimators.bench.newton import damped_newton, dense
from estimators.bench.stand import AccelStand
from estimators.bench.static_intervals import init_threshold, interval_means, static_intervals
from estimators.core.reference import STANDARD_GRAVITY_MS2, Reference
from estimators.core.sheets import JA5M36
from pipeline.files.calibration_file import load_calibration
from pipeline.sim import draw_tool, simulate_stand, stand_grid
from pipeline.sim.stand import StandPositions
from tests.conftest import run_cli
from tests.test_stand_free import (
    VOLTS_PER_COUNT,
    XSENS_BIAS,
    XSENS_G_MS2,
    XSENS_SCALE,
    ZERO_COUNTS,
    xsens_volts,
)

PHYSICAL_M_RAD = 0.05  # the bound on a misalignment any real triad has
Z_MAX = 3.0  # coefficients within 3 reported sigma of the oracle
HAND_TILT_ERROR_DEG = 3.0  # 1 sigma: a tool set on a stand by eye
# what each axis of a six-position session reads, and the tilt a user writes for it: the C output
# is reversed (eq 5), so the vertical tool (tilt 0, G_C = +1 g) reads the lowest v_c
SIX_POSITIONS = ((2, -1.0, 0.0), (2, 1.0, 180.0), *((a, s, 90.0) for a in (0, 1) for s in (1, -1)))


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def xsens_six_positions(public_data: Path, path: Path) -> Path:
    """Six still intervals of the Xsens series, the one nearest each axis up and down."""
    _, v = xsens_volts(public_data)
    intervals = static_intervals(v, 2.0 * init_threshold(v))
    means, _ = interval_means(v, intervals)
    mid = 0.5 * (means.max(axis=0) + means.min(axis=0))
    half = 0.5 * (means.max(axis=0) - means.min(axis=0))
    unit = (means - mid) / half  # each axis' reading between -1 and 1 g, roughly
    rows = []
    for axis, sign, tilt in SIX_POSITIONS:
        i = int(np.argmax(sign * unit[:, axis]))
        rows.append({"station": f"{'+' if sign > 0 else '-'}{'abc'[axis]}", "tilt_deg": tilt})
        rows[-1].update({f"v_{s}": f"{means[i, j]:.9g}" for j, s in enumerate("abc")})
    return _write_csv(path, rows)


def _calibrate(bench: Path, out: Path, *ref: str) -> tuple[int, str, dict[str, Any] | None]:
    r = run_cli("calibrate", bench, "--params", "12", "--sensors", "accel", *ref, "-o", out)
    assert "Traceback" not in r.stderr
    return r.returncode, r.stderr, json.loads(out.read_text()) if out.exists() else None


def test_xsens_six_position_session_gives_a_calibration_survey_takes(
    public_data: Path, tmp_path: Path, report: Any
) -> None:
    bench = xsens_six_positions(public_data, tmp_path / "six.csv")
    g = ("--ref-gravity", f"{XSENS_G_MS2 / STANDARD_GRAVITY_MS2:.8f}")
    code, err, data = _calibrate(bench, tmp_path / "cal.json", *g)
    assert code == 0, err
    assert data is not None
    cal = load_calibration(tmp_path / "cal.json")
    assert cal.accel is not None
    m = cal.accel.m[~np.eye(3, dtype=bool)]
    fit = data["fit"]["accel"]
    # the tilts disagree with the readings by degrees: the data see the m terms less well than
    # the sheet does, and they are held at its prior, whose sigma the file gives
    held = fit["undetermined"]
    assert {"m_AC", "m_BC", "m_CA", "m_CB"} <= set(held["parameters"])
    assert all(p["sigma"] == JA5M36.alignment_max_rad for p in held["prior"].values())
    assert held["noise_scale"] > 100.0
    assert np.all(np.abs(m) <= 3.0 * JA5M36.alignment_max_rad)
    assert "held at the data-sheet prior" in err
    # six positions at 0, 90 and 180 deg cannot tell G from -G: the sheet's sign is taken
    assert fit["sign_of_G"].startswith("convention SF > 0")
    # scale and bias from the data, within their (honest, inflated) errors of imu_tk's figures
    sf, b = cal.accel.sf[:, 0], cal.accel.bias[:, 0]
    sd = fit["std_errors"]
    sd_sf = np.array([sd[f"SF_{s}"] for s in "ABC"])
    sd_b = np.array([sd[f"B_{s}"] for s in "ABC"])
    scale = sf / VOLTS_PER_COUNT / STANDARD_GRAVITY_MS2
    z_sf = (scale - XSENS_SCALE) / (sd_sf / VOLTS_PER_COUNT / STANDARD_GRAVITY_MS2)
    bias = ZERO_COUNTS + sf * b / VOLTS_PER_COUNT
    z_b = (bias - XSENS_BIAS) / (sf * sd_b / VOLTS_PER_COUNT)
    report(
        f"xsens six positions: scale {scale.round(1)} counts/(m/s^2) (z {z_sf.round(2)}), bias "
        f"{bias.round(0)} counts (z {z_b.round(2)}), max |m| {np.abs(m).max():.2g} rad, "
        f"noise scale {held['noise_scale']:.3g}"
    )
    assert np.all(np.abs(z_sf) < Z_MAX)
    assert np.all(np.abs(z_b) < Z_MAX)
    # and survey takes it
    r = run_cli("survey", bench, "--cal", tmp_path / "cal.json", *g, "-o", tmp_path / "s.csv")
    assert r.returncode == 0, r.stderr


def _hand_placed_stand(n_extra: int, seed: int, tmp_path: Path) -> tuple[Path, Any]:
    """The six-position test plus ``n_extra`` positions at 45 deg, set by eye: the tool's true
    attitude is off the written tilt and roll by a few degrees."""
    tool = draw_tool(seed)
    rng = np.random.default_rng(seed)
    tilt = np.array([0.0, 180.0, 90.0, 90.0, 90.0, 90.0] + [45.0] * n_extra)
    roll = np.array([0.0, 0.0, 0.0, 90.0, 180.0, 270.0, *rng.uniform(0, 360, n_extra)])
    err = rng.normal(0.0, HAND_TILT_ERROR_DEG, (2, len(tilt)))
    true = StandPositions(np.abs(tilt + err[0]), roll + err[1], 30.0, 30.0)
    ref = Reference(1.0, 46639.0, 49.01)
    rows = simulate_stand(tool, true, ref, seed=seed)
    table = [
        {
            "station": k + 1,
            "tilt_deg": tilt[k],
            **{f"v_{s}": rows.v[k, j] for j, s in enumerate("abc")},
        }
        for k in range(len(tilt))
    ]
    return _write_csv(tmp_path / f"stand-{n_extra}-{seed}.csv", table), tool


@pytest.mark.parametrize(("n_extra", "seed"), [(0, 1), (0, 2), (1, 3), (3, 4), (3, 5)])
def test_few_hand_placed_positions_never_give_what_survey_refuses(
    n_extra: int, seed: int, tmp_path: Path
) -> None:
    bench, tool = _hand_placed_stand(n_extra, seed, tmp_path)
    out = tmp_path / "cal.json"
    code, err, data = _calibrate(bench, out)
    if code == 1:  # refused: nothing written, and the reason said
        assert data is None
        assert "refused" in err
        return
    assert code == 0, err
    assert data is not None
    cal = load_calibration(out)
    assert cal.accel is not None
    assert np.all(np.abs(cal.accel.m) <= PHYSICAL_M_RAD)
    r = run_cli("survey", bench, "--cal", out, "-o", tmp_path / "s.csv")
    assert r.returncode == 0, r.stderr
    # what the data determine is the tool's, within its reported errors
    sd = data["fit"]["accel"]["std_errors"]
    got, want = cal.accel.as_dict(), tool.accel.as_dict()
    for name in ("SF_A", "SF_B", "SF_C", "B_A", "B_B", "B_C"):
        assert abs(got[name] - want[name]) < Z_MAX * sd[name], name


def test_data_noisier_than_expected_that_still_determine_everything_hold_nothing() -> None:
    """The 12-parameter model across 55 degC leaves residuals ~150x the noise (no temperature
    terms), yet 288 positions determine every coefficient: no prior, the plain fit."""
    tool = draw_tool(1)
    rows = simulate_stand(tool, stand_grid(), Reference(1.0, 46639.0, 49.01), seed=1)
    stand = AccelStand(rows.v[:, :3], rows.temp_c, rows.g_ref, rows.tilt_deg, rows.toolface_deg)
    fit = fit_triad(stand, 12)
    assert fit.chi2_reduced > 100.0**2
    assert fit.held_at_prior == []
    prep = prepare_fit(stand, 12)
    plain = damped_newton(
        dense(prep.problem.residuals), prep.q0, len(stand), prep.problem.param.x, prep.x_floor
    )
    np.testing.assert_array_equal(fit.coefficients.to_vector(), prep.problem.param.x(plain.q))


def test_a_fit_no_triad_could_have_is_refused_with_the_reason_and_not_written(
    tmp_path: Path,
) -> None:
    """A's axis turned 0.1 rad towards B's (a sensor mounted askew): the data determine an m
    term of 0.1 rad, which no triad has."""
    rows = simulate_stand(draw_tool(1), stand_grid(temps_c=(30,)), Reference(1.0, 46639.0, 49.01))
    v_a = np.cos(0.1) * rows.v[:, 0] + np.sin(0.1) * rows.v[:, 1]
    table = [
        {"station": k + 1, "tilt_deg": rows.tilt_deg[k], "toolface_deg": rows.toolface_deg[k]}
        | {"v_a": v_a[k], "v_b": rows.v[k, 1], "v_c": rows.v[k, 2]}
        for k in range(len(rows))
    ]
    bench = _write_csv(tmp_path / "wired.csv", table)
    code, err, data = _calibrate(bench, tmp_path / "cal.json")
    assert code == 1, err
    assert data is None
    assert "pipeline calibrate: error: accel fit refused: m_AB = " in err
    assert "beyond any real triad (|m| <= 0.05 rad)" in err
