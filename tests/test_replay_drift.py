"""Drift tracking inside `pipeline replay` (issue 5): the EKF and RTS pass on a real replay path.

A simulated 48-station run with drift and a jar impact is written as a CAN log and replayed:
stations come from station detection, surveys from the runtime, drift from the tracking stage.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.core.survey import wrap_deg
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from pipeline.sim.outputs import write_outputs
from tests.conftest import run_cli

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
AZI_RATIO, INC_RATIO = 0.5, 0.75  # issue 5's acceptance, filtered against bench-only


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("drift-replay")
    run = simulate_run(Scenario(seed=5, impacts=(ImpactSpec(20),)))
    write_outputs(run, folder, ("can-log", "cal", "truth"))
    return folder


def _replay(folder: Path, name: str, *flags: str) -> list[dict[str, str]]:
    out = folder / f"{name}.csv"
    r = run_cli(
        "replay",
        folder / "run.log",
        "--cal",
        folder / "cal_true.json",
        *SITE,
        "--surveys",
        out,
        "--quiet",
        *flags,
    )
    assert r.returncode == 0, r.stderr
    with out.open() as f:
        return list(csv.DictReader(f))


def _rms_errors(folder: Path, rows: list[dict[str, str]], col: str) -> tuple[float, float]:
    truth = json.loads((folder / "truth.json").read_text())["stations"]
    assert len(rows) == len(truth) == 48
    inc = np.array([float(r[f"inc{col}"]) - t["inc_deg"] for r, t in zip(rows, truth, strict=True)])
    azi = wrap_deg(
        np.array([float(r[f"azi{col}"]) - t["azi_deg"] for r, t in zip(rows, truth, strict=True)])
    )
    return float(np.sqrt(np.mean(inc**2))), float(np.sqrt(np.mean(azi**2)))


def test_replay_tracks_drift_and_smooths(log: Path) -> None:
    filtered = _replay(log, "filtered", "--no-smooth")
    smoothed = _replay(log, "smoothed")
    inc_b, azi_b = _rms_errors(log, smoothed, "_bench_deg")
    inc_f, azi_f = _rms_errors(log, filtered, "_deg")
    inc_s, azi_s = _rms_errors(log, smoothed, "_deg")
    print(
        f"\nreplay, 48 stations: bench-only inc {inc_b:.4f} azi {azi_b:.4f} deg RMS; "
        f"filtered {inc_f / inc_b:.2f}x / {azi_f / azi_b:.2f}x; "
        f"RTS-smoothed {inc_s / inc_b:.2f}x / {azi_s / azi_b:.2f}x"
    )
    assert inc_f <= INC_RATIO * inc_b
    assert azi_f <= AZI_RATIO * azi_b
    # the pooled "smoothed lower still" is shown on many runs in test_drift_tracker.py; on one
    # run the smoother must help inclination and may trade a little azimuth for it, the more
    # as it is cut at the jar, which the doctor judges unchanged (0.33x against 0.30x uncut)
    assert inc_s < inc_f
    assert azi_s < 1.2 * azi_f
    # bench-only columns are the same whichever way the drift was estimated
    assert [r["azi_bench_deg"] for r in filtered] == [r["azi_bench_deg"] for r in smoothed]
    # the jar impact in the stretch after station 20 freezes learning at station 21
    assert filtered[21]["drift"] == "frozen"
    assert "shock" in filtered[21]["drift_reason"]
    assert sum(r["drift"] != "accepted" for r in filtered) == 1
    for name in ("nis", "b_A_mg", "b_A_mg_sigma", "sf_Z_ppm", "sf_Z_ppm_sigma"):
        assert np.isfinite(float(filtered[5][name]))


def test_no_track_gives_the_bench_calibration(log: Path) -> None:
    rows = _replay(log, "bench", "--no-track")
    assert all(r["inc_deg"] == r["inc_bench_deg"] for r in rows)
    assert "drift" not in rows[0]


def test_drift_state_is_recorded_on_its_own_channel(log: Path, tmp_path: Path) -> None:
    mcap = tmp_path / "r.mcap"
    r = run_cli(
        "replay",
        log / "run.log",
        "--cal",
        log / "cal_true.json",
        *SITE,
        "--record",
        mcap,
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    with mcap.open("rb") as f:
        reader = make_reader(f)
        docs = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/drift/can0"])]
        summary = reader.get_summary()
    assert summary is not None
    schemas = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert schemas["/drift/can0"] == "mwd.DriftState"
    assert [d["revision"] for d in docs].count(0) == 48
    assert [d["revision"] for d in docs].count(1) == 48
    assert {"b_X_nt", "b_X_nt_sigma", "nis", "drift"} <= set(docs[0])


def test_without_a_field_reference_drift_is_not_tracked(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    r = run_cli(
        "replay", log / "run.log", "--cal", log / "cal_true.json", "--surveys", out, "--quiet"
    )
    assert r.returncode == 0, r.stderr
    assert "drift not tracked" in r.stderr
