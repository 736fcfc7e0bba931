"""The README's fleet example (issue 15): three healthy simulated tools over mud-pulse, each with
its own decoder process publishing on a Zenoh router, one `pipeline monitor` subscribed to
``mwd/**``. Every survey passes QC, none is rejected by the drift tracker, and every station's
times are non-negative and increasing. Before the fix 3 of 12 failed QC, 6 were rejected (NIS up
to 63.3: four stations drifting as much as the default five-hour run does) and the first
station's window started before the run (negative times, from the publishers' clocks).

And the tracker's noise for a telemetered survey: the frame's rounding, measured through the
real codec, is what the drift model adds to the sensors' noise.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimators.drift.model import DriftModel, axis_noise
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.args import add_scenario_args, scenario_from_args
from tests.conftest import ROOT
from tests.test_zenoh_mudpulse import router  # noqa: F401 - the fixture
from transports.mudpulse.frame_decoder import SURVEY_QUANTUM_V, SURVEY_VOLTS
from transports.mudpulse.frames import encode_frame, parse_frame

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
TOOLS = (1, 2, 3)
SPEED = "200"
# Monte Carlo of the rounding error's spread: 20 000 draws estimate a standard deviation to
# 1/sqrt(2 * 20000) = 0.5 %; 3 % is six of those
N_DRAWS = 20_000
SPREAD_RTOL = 0.03


def _tool(k: int) -> tuple[str, ...]:
    """The README's simulated tool ``k``: its seed and serial, four stations, the sheets' drift."""
    return ("--seed", str(k), "--serial", f"510{k}", "--stations", "4")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pipeline", *args]


@pytest.mark.slow
def test_healthy_tools_over_mudpulse_pass_qc_and_tracking(
    router: str,  # noqa: F811
    tmp_path: Path,
) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cals = tmp_path / "cals"
    cals.mkdir()
    for k in TOOLS:
        out = tmp_path / f"t{k}"
        subprocess.run(
            _cli(
                "simulate",
                "-o",
                str(out),
                *_tool(k),
                "--outputs",
                "cal",
                "--quiet",
            ),
            check=True,
            env=env,
            timeout=120,
        )
        (cals / f"510{k}.json").write_bytes((out / "cal_true.json").read_bytes())
    folder = tmp_path / "monitor"
    monitor = subprocess.Popen(
        _cli(
            "monitor",
            "--source",
            f"zenoh:{router}",
            "--cal",
            str(cals),
            *SITE,
            "--idle-timeout",
            "10",
            "--out",
            str(folder),
            "--quiet",
        ),
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    decoders = [
        subprocess.Popen(
            _cli(
                "mudpulse-decode",
                "sim",
                *_tool(k),
                "--tool",
                f"510{k}",
                "--connect",
                router,
                "--speed",
                SPEED,
                "--quiet",
            ),
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for k in TOOLS
    ]
    for d in decoders:
        _, err = d.communicate(timeout=300)
        assert d.returncode == 0, err
    _, err = monitor.communicate(timeout=300)
    assert monitor.returncode == 0, err
    with (folder / "surveys.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 * len(TOOLS), err  # the monitor started first or late: all arrive
    assert [r["qc"] for r in rows] == ["pass"] * len(rows)
    assert [r["drift"] for r in rows] == ["accepted"] * len(rows)
    for k in TOOLS:
        mine = [r for r in rows if r["stream"] == f"rig1/510{k}"]
        assert [r["station"] for r in mine] == ["0", "1", "2", "3"]
        starts = [float(r["t_start_s"]) for r in mine]
        ends = [float(r["t_end_s"]) for r in mine]
        assert starts[0] == 0.0  # the tool's first station opens its record
        assert all(a < b for a, b in zip(ends, starts[1:], strict=False))
        assert all(0.0 <= a < b for a, b in zip(starts, ends, strict=True))


def test_the_frames_rounding_is_the_noise_the_tracker_adds() -> None:
    """A station's mean voltages at random places within a step, through the real codec: the
    error's spread is the uniform distribution's q / sqrt(12), and the drift model's axis noise
    for a reading of that resolution is the sheet's and that, in quadrature."""
    run = simulate_run(Scenario(seed=4, n_stations=2, station_s=30.0, drill_s=30.0))
    v, temp = run.station_means()
    rng = np.random.default_rng(15)
    v_true = v[0] + rng.uniform(0.0, 1.0, (N_DRAWS, 1)) * SURVEY_QUANTUM_V
    sent = []
    for row in v_true:
        values = dict(zip(SURVEY_VOLTS, row, strict=True)) | {"temp_c": temp[0], "status": 0}
        frame = parse_frame(encode_frame("survey", 0, values))
        sent.append([frame[n] for n in SURVEY_VOLTS])
    spread_v = np.std(np.array(sent) - v_true, axis=0)
    np.testing.assert_allclose(spread_v, SURVEY_QUANTUM_V / np.sqrt(12.0), rtol=SPREAD_RTOL)

    terms = DriftModel(run.tool.calibration()).terms(v[:1], temp[:1])
    sensor = axis_noise(terms, np.full((1, 6), np.nan), 0)[0]
    telemetered = axis_noise(terms, np.full((1, 6), np.nan), 0, SURVEY_QUANTUM_V)[0]
    rounding = spread_v / np.abs(terms.sf_star[0])  # g and nT
    np.testing.assert_allclose(telemetered**2 - sensor**2, rounding**2, rtol=2 * SPREAD_RTOL)
    # what it means: the accelerometers' rounding (0.04 mG) is twice their averaged noise
    assert np.all(rounding[:3] > 1.5 * sensor[:3])


def test_sheet_drift_gives_a_short_run_the_default_runs_rate() -> None:
    """A random walk's deviation grows as the square root of time: a four-station run (19 min)
    drifts 0.26 of the default run's totals (4.7 h), not all of them (3.9 times the rate)."""
    default = Scenario()
    assert default.at_default_drift_rate() == default
    short = Scenario(n_stations=4)
    k = np.sqrt(short.duration_s / default.duration_s)
    assert k == pytest.approx(0.259, abs=1e-3)
    scaled = short.at_default_drift_rate()
    for name in ("drift_accel_bias_g", "drift_accel_sf", "drift_mag_bias_nt", "drift_mag_sf"):
        assert getattr(scaled, name) == pytest.approx(k * getattr(default, name), rel=1e-12)
    parser = argparse.ArgumentParser()
    add_scenario_args(parser)
    # the sheets' rate is the default; --sheet-drift still says so, --run-end-drift is the stress
    for flags in ((), ("--sheet-drift",)):
        assert scenario_from_args(parser.parse_args(["--stations", "4", *flags])) == scaled
    assert scenario_from_args(parser.parse_args(["--stations", "4", "--run-end-drift"])) == short
    with pytest.raises(SystemExit):
        parser.parse_args(["--sheet-drift", "--run-end-drift"])
