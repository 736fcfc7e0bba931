"""The doctor without a field reference (issue 12, item 4): the judgements that need one say
"inconclusive: no reference", and the verdict is never worse for it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from estimators.core.sensor_model import ALL_SENSORS
from pipeline.cli import main
from pipeline.sim import FaultSpec, simulate_run
from pipeline.sim.outputs import write_outputs
from tests.conftest import ROOT
from tests.doctor_cases import drop_chunk, short_scenario

SHIPPED = ROOT / "recordings"


def _doctor(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["doctor", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _all_inconclusive(d: dict[str, dict[str, dict[str, object]]]) -> None:
    for s in ALL_SENSORS:
        j = d["sensors"][s]
        assert (j["status"], j["fault"], j["inconclusive"]) == ("ok", None, "no reference"), s
        evidence = j["evidence"]
        assert isinstance(evidence, str)
        assert evidence.startswith("inconclusive: no reference")


def test_the_healthy_recording_without_a_reference_is_inconclusive_not_degraded(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Before: "A DEGRADED bias_jump", exit 1, on a healthy tool."""
    healthy = SHIPPED / "healthy"
    code, out, err = _doctor(capsys, healthy / "run.mcap", "--cal", healthy / "cal_true.json")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0] == "VERDICT: HEALTHY - CONTINUE"
    assert "inconclusive: no reference" in out
    table = [line.split() for line in lines if line[:1] in ALL_SENSORS and line[1:2] == " "]
    assert [(row[0], row[1]) for row in table] == [(s, "inconclusive") for s in ALL_SENSORS]
    code, out, _ = _doctor(capsys, healthy, "--cal", healthy / "cal_true.json", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["verdict"] == "healthy"  # cli.md's words: the JSON status stays ok
    _all_inconclusive(d)
    assert "no reference" in d["next_step"]


def test_a_dropped_chunk_and_no_reference(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    healthy = SHIPPED / "healthy"
    rec = tmp_path / "dropped.mcap"
    drop_chunk(healthy / "run.mcap", rec, 1)
    code, out, err = _doctor(capsys, rec, "--cal", healthy / "cal_true.json", "--json")
    assert code == 0, err
    d = json.loads(out)
    _all_inconclusive(d)
    assert len(d["gaps"]) == 1


@pytest.fixture(scope="module")
def quiet_runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Healthy short runs with no impact at all: every judgement is against the references."""
    out = []
    for seed in (9501, 9502, 9503):
        folder = tmp_path_factory.mktemp(f"quiet{seed}")
        write_outputs(simulate_run(short_scenario(seed, impact=False)), folder, ("cal", "mcap"))
        out.append(folder)
    return out


def test_healthy_runs_without_impact_or_reference_are_never_degraded(
    quiet_runs: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    for folder in quiet_runs:
        code, out, err = _doctor(
            capsys, folder / "run.mcap", "--cal", folder / "cal_true.json", "--json"
        )
        assert code == 0, err
        _all_inconclusive(json.loads(out))


def test_what_needs_no_reference_is_still_judged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A stuck channel needs no reference, nor does a change against the stations before the
    impact (the tool's own level then is the reference)."""
    for name, seed, fault, want in [
        ("stuck", 9511, FaultSpec("B", "stuck"), ("failed", "stuck")),
        ("bias", 9203, FaultSpec("X", "bias_jump", 1200.0), ("degraded", "bias_jump")),
    ]:
        folder = tmp_path / name
        write_outputs(simulate_run(short_scenario(seed, fault)), folder, ("cal", "mcap"))
        code, out, err = _doctor(
            capsys, folder / "run.mcap", "--cal", folder / "cal_true.json", "--json"
        )
        assert code == 1, (name, err)
        d = json.loads(out)
        j = d["sensors"][fault.sensor]
        assert (j["status"], j["fault"]) == want, name
        assert not any("inconclusive" in d["sensors"][s] for s in ALL_SENSORS), name
