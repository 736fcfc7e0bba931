"""Live clearance (issue 14, "Live"): ``replay`` and ``monitor`` with ``--offsets`` and
``--error-model`` on a simulated run, and an offset well made from the simulator's truth path
shifted a few metres, so the separation factor falls below 1.5 and then below 1.0.

Oracles: ``pipeline clearance`` (on main, tested against welleng and hand-worked cases) run on
the replay's own survey CSV; the alerts are due at the first station of each level by that
oracle's separation factors; the monitor's live run and the replay of its recording agree.
"""

from __future__ import annotations

import csv
import io
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from estimators.uncertainty import K_ISCWSA
from pipeline.cli import main
from pipeline.runtime import CLEARANCE_COLUMNS, CRITICAL_SF, WARNING_SF, WellDepth
from pipeline.runtime.sinks import rerun_blueprint as bp
from tests.conftest import run_cli
from tests.test_monitor import _latest, _rows

SITE = ("--site", "31.32,48.68", "--date", "2026-12-01")
N_STATIONS = "12"
SHIFT_NE_M = (3.0, -3.0)  # the offset: the truth path this far north and east
# the survey CSV's angles have 5 decimals: the oracle's separation factors agree to this
SF_TOL = 1e-4


def offset_from_truth(truth: dict[str, Any], path: Path, md0_m: float) -> None:
    """The simulated well's true path, shifted by ``SHIFT_NE_M``, as a well file in the live
    well's frame: its first station at MD ``md0_m`` (the MD the run gives station 0) and TVD
    ``md0_m`` (vertically below the origin); true azimuths (the simulator's are magnetic)."""
    decl = truth["reference"]["declination_deg"]
    stations = truth["stations"]
    md_first = stations[0]["md_m"]
    lines = ["md_m,inc_deg,azi_deg,n_m,e_m,tvd_m"]
    for k, s in enumerate(stations):
        tie = f"{SHIFT_NE_M[0]},{SHIFT_NE_M[1]},{md0_m}" if k == 0 else ",,"
        azi = (s["azi_deg"] + decl) % 360.0
        lines.append(f"{s['md_m'] - md_first + md0_m},{s['inc_deg']},{azi},{tie}")
    path.write_text("\n".join(lines) + "\n")


def _csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


def _mcap(path: Path) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if not channel.topic.startswith("/raw"):
                out[channel.topic].append(json.loads(message.data))
    return out


def oracle_sf(surveys_csv: Path, offset: Path, tmp: Path) -> dict[int, float]:
    """``pipeline clearance`` on the stations of a survey CSV that joined the well (those
    with a position), by station; ``md_m`` from the run's depths where the CSV has none."""
    rows = [r for r in _csv(surveys_csv) if r["n_m"]]
    md = WellDepth()
    for row in rows:
        row["md_m"] = row.get("md_m") or f"{md.md_m(int(row['station'])):.2f}"
    ref = tmp / "reference.csv"
    with ref.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    out = tmp / "oracle.csv"
    r = run_cli("clearance", ref, offset, "--model", "iscwsa-mwd-rev5", *SITE, "-o", out)
    assert r.returncode in (0, 1), r.stderr
    by_md = {float(x["md_m"]): float(x["sf"]) for x in _csv(out)}
    return {int(x["station"]): by_md[float(x["md_m"])] for x in rows}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A simulated run, its offset well, and its replay with --offsets (causal estimate)."""
    d = tmp_path_factory.mktemp("live_clearance")
    sim = d / "sim"
    r = run_cli("simulate", "-o", sim, "--stations", N_STATIONS, "--quiet", "--outputs",
                "truth,cal,mcap")  # fmt: skip
    assert r.returncode == 0, r.stderr
    truth = json.loads((sim / "truth.json").read_text())
    offset = d / "slot2.csv"
    offset_from_truth(truth, offset, WellDepth().md_m(0))
    out: dict[str, Any] = {"dir": d, "sim": sim, "offset": offset}
    cal = ("--cal", sim / "cal_true.json")
    r = run_cli("replay", sim / "run.mcap", *cal, *SITE, "--offsets", offset, "--error-model",
                "rev5", "--no-smooth", "--surveys", d / "causal.csv", "--record", d / "r.mcap",
                "--rrd", d / "r.rrd")  # fmt: skip
    assert r.returncode == 0, r.stderr
    out["stderr"] = r.stderr
    out["oracle"] = oracle_sf(d / "causal.csv", offset, d)
    return out


def test_the_separation_factors_are_pipeline_clearance_s_on_the_survey_csv(
    run: dict[str, Any],
) -> None:
    rows = {int(r["station"]): r for r in _csv(run["dir"] / "causal.csv")}
    oracle = run["oracle"]
    assert len(oracle) >= int(N_STATIONS) - 4  # rejected surveys (interference) leave the well
    for k, sf in oracle.items():
        assert float(rows[k]["sf_min"]) == pytest.approx(sf, abs=SF_TOL), k
        assert rows[k]["sf_well"] == "slot2"
    for k, r in rows.items():  # a survey drift tracking rejected has no position and no SF
        assert (r["drift"] == "rejected") == (k not in oracle)
    assert list(rows[0])[-len(CLEARANCE_COLUMNS) :] == list(CLEARANCE_COLUMNS)
    sf = np.array(list(oracle.values()))
    assert sf[0] > WARNING_SF
    assert sf.min() < CRITICAL_SF


def _due(oracle: dict[int, float]) -> list[tuple[str, int]]:
    """The alerts the oracle's separation factors call for: (level, station), in order."""
    out = []
    for level, limit in (("warning", WARNING_SF), ("critical", CRITICAL_SF)):
        out.append((level, min(k for k, sf in oracle.items() if sf < limit)))
    return sorted(out, key=lambda a: a[1])


def test_the_alerts_fire_at_the_right_stations_in_terminal_events_log_and_mcap(
    run: dict[str, Any],
) -> None:
    due = _due(run["oracle"])
    assert [a[0] for a in due] == ["warning", "critical"]
    lines = [x for x in run["stderr"].splitlines() if "separation factor" in x]
    assert len(lines) == 2, run["stderr"]
    for line, (level, station) in zip(lines, due, strict=True):
        assert line.startswith(f"pipeline replay: ALERT: [can0] {level.upper()}: ")
        assert f"(station {station})" in line
        assert "to slot2" in line
    events = [e for e in _mcap(run["dir"] / "r.mcap")["/events"] if e["kind"] == "alert"]
    got = [(e["data"]["level"], e["data"]["station"]) for e in events]
    assert got == due
    for e in events:
        sf = e["data"]["sf"]
        assert sf == pytest.approx(run["oracle"][e["data"]["station"]], abs=SF_TOL)
        assert sf < (CRITICAL_SF if e["data"]["level"] == "critical" else WARNING_SF)
    # the events log of the rerun recording carries the same lines
    logs = _rows(run["dir"] / "r.rrd")[bp.EVENTS_LOG]
    texts = [str(r["TextLog:text"]) for r in logs if r.get("TextLog:text") is not None]
    said = [t for t in texts if "separation factor" in t]
    assert [t.split(": ", 2)[1] for t in said] == [lvl.upper() for lvl, _ in due]


def test_the_mcap_clearance_channel_holds_both_covariances(run: dict[str, Any]) -> None:
    docs = _mcap(run["dir"] / "r.mcap")["/clearance/can0"]
    rows = {int(r["station"]): r for r in _csv(run["dir"] / "causal.csv")}
    assert sorted(d["station"] for d in docs) == sorted(run["oracle"])
    for d in docs:
        cov = np.reshape(d["iscwsa_cov_nev"], (3, 3))
        assert np.allclose(cov, cov.T)
        assert np.all(np.linalg.eigvalsh(cov) >= -1e-12)
        assert d["tool_cov_nev"] is not None  # drift tracking ran: the tool's own too
        assert d["offsets"][0]["sf"] == pytest.approx(float(rows[d["station"]]["sf_min"]))
        assert d["model"] == "iscwsa-mwd-rev5"


def test_the_rrd_holds_the_ellipsoids_and_the_sf_series(run: dict[str, Any]) -> None:
    """Read back with rerun's own reader: both models' ellipsoids at every station of the
    well, and the SF to the offset with the 1.5 and 1.0 lines, one row a station."""
    rows = _rows(run["dir"] / "r.rrd")
    n = len(run["oracle"])
    csv_rows = [r for r in _csv(run["dir"] / "causal.csv") if r["n_m"]]
    for model in ("iscwsa", "tool"):
        entity = f"{bp.UNCERTAINTY}/{model}"
        centres = np.array(_latest(rows[entity], "Ellipsoids3D:centers"))
        assert centres.shape == (n, 3)
        want = np.array([[float(r[c]) for c in ("n_m", "e_m", "tvd_m")] for r in csv_rows])
        want[:, 2] -= WellDepth().md_m(0)  # the path's frame: down from the first station
        assert np.allclose(centres, want, atol=1e-6)
    # each ellipsoid's half axes are k sigma along the eigenvectors of the station's covariance
    docs = sorted(_mcap(run["dir"] / "r.mcap")["/clearance/can0"], key=lambda d: d["station"])
    for model in ("iscwsa", "tool"):
        half = np.array(_latest(rows[f"{bp.UNCERTAINTY}/{model}"], "Ellipsoids3D:half_sizes"))
        for h, d in zip(half, docs, strict=True):
            var = np.linalg.eigvalsh(np.reshape(d[f"{model}_cov_nev"], (3, 3)))
            assert np.sort(h) == pytest.approx(K_ISCWSA * np.sqrt(np.maximum(var, 0)), rel=1e-5)
    series = [r["Scalars:scalars"] for r in rows[bp.SF] if r.get("Scalars:scalars") is not None]
    assert len(series) == n
    for got, (_, sf) in zip(series, sorted(run["oracle"].items()), strict=True):
        assert got[0] == pytest.approx(sf, abs=SF_TOL)
        assert list(got[1:]) == [WARNING_SF, CRITICAL_SF]


def test_the_events_log_gives_each_alert_its_own_level(run: dict[str, Any]) -> None:
    """In rerun's events log a warning (SF below 1.5) is WARN and a critical one CRITICAL."""
    rows = _rows(run["dir"] / "r.rrd")[bp.EVENTS_LOG]
    texts = [t for r in rows for t in (r.get("TextLog:text") or [])]
    levels = [lv for r in rows for lv in (r.get("TextLog:level") or [])]
    alerts = {t.split(":")[1].strip(): lv for t, lv in zip(texts, levels, strict=True)
              if "separation factor" in t}  # fmt: skip
    assert alerts == {"WARNING": "WARN", "CRITICAL": "CRITICAL"}


def test_the_rts_revision_recomputes_the_well(run: dict[str, Any]) -> None:
    d = run["dir"]
    cal = ("--cal", run["sim"] / "cal_true.json")
    r = run_cli("replay", run["sim"] / "run.mcap", *cal, *SITE, "--offsets", run["offset"],
                "--quiet", "--surveys", d / "smoothed.csv")  # fmt: skip
    assert r.returncode == 0, r.stderr
    oracle = oracle_sf(d / "smoothed.csv", run["offset"], d)
    rows = {int(x["station"]): x for x in _csv(d / "smoothed.csv")}
    for k, sf in oracle.items():
        assert float(rows[k]["sf_min"]) == pytest.approx(sf, abs=SF_TOL), k
    # the smoothed surveys moved the well: not the causal rows over again
    causal = {int(x["station"]): x for x in _csv(d / "causal.csv")}
    assert any(rows[k]["sf_min"] != causal[k]["sf_min"] for k in oracle)


def test_the_monitor_gives_the_same_separation_factors_as_replay_of_its_recording(
    run: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the monitor's simulated rig gives the real depths (WITS): the offset in that frame, its
    # first station at the sensor's true MD
    truth = json.loads((run["sim"] / "truth.json").read_text())
    offset = tmp_path / "slot2.csv"
    offset_from_truth(truth, offset, truth["stations"][0]["sensor_md_m"])
    out = tmp_path / "mon"
    r = run_cli("monitor", "--stations", N_STATIONS, "--speed", "0", "--offsets", offset,
                "--out", out, "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "CRITICAL: separation factor" in r.stderr
    replayed = tmp_path / "replayed.csv"
    args = ["replay", str(out / "run.mcap"), "--cal", str(out / "cal_true.json"), *SITE]
    assert main([*args, "--offsets", str(offset), "--no-smooth", "--quiet",
                 "--surveys", str(replayed)]) == 0  # fmt: skip
    capsys.readouterr()
    live = _csv(out / "surveys.csv")
    again = _csv(replayed)
    assert {x["md_source"] for x in live} == {"wits"}
    assert [x["md_m"] for x in live] == [x["md_m"] for x in again]  # the recorded feed replayed
    assert [x["sf_min"] for x in live] == [x["sf_min"] for x in again]
    assert sum(bool(x["sf_min"]) for x in live) == len(run["oracle"])


@pytest.mark.parametrize(
    ("body", "line", "says"),
    [
        ("0,0,0,0,0,0\n30,1,0,,,\n30,2,0,,,\n", 4, "md_m 30 does not increase"),
        ("0,0,0,0,0,0\n30,181,0,,,\n", 3, "inc_deg 181 is outside 0-180"),
        ("0,0,0,0,0,0\n30,nan,0,,,\n", 3, "inc_deg is nan"),
        ("0,0,0,0,0,0\n30,x,0,,,\n", 3, "inc_deg 'x' is not a number"),
    ],
)
@pytest.mark.parametrize("command", ["replay", "monitor"])
def test_a_bad_offset_file_is_one_line_naming_file_and_row_exit_2_before_anything_runs(
    run: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    body: str,
    line: int,
    says: str,
    command: str,
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("md_m,inc_deg,azi_deg,n_m,e_m,tvd_m\n" + body)
    out = tmp_path / "out"
    if command == "replay":
        args = ["replay", str(run["sim"] / "run.mcap"), "--cal", str(run["sim"] / "cal_true.json")]
        args += [*SITE, "--surveys", str(out / "s.csv")]
    else:
        args = ["monitor", "--stations", "4", "--out", str(out)]
    code = main([*args, "--offsets", str(run["offset"]), str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1, err
    assert f"{bad}:{line}" in err[0]
    assert says in err[0]
    assert not out.exists()  # nothing ran, nothing written
