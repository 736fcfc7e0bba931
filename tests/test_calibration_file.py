"""The calibration file of cli.md: exact round trip, and one clear line for every bad file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from estimators.core.calibration import Calibration
from estimators.errors import CalibrationFileError
from pipeline.files.calibration_file import load_calibration, save_calibration
from pipeline.sim.tool import draw_tool
from tests.conftest import run_cli

SPEC_EXAMPLE: dict[str, Any] = {
    "format": "mwd-calibration/1",
    "T_C": 30.0,
    "accel": {
        "SF_A": 3.01,
        "SFT1_A": 0.0,
        "SFT2_A": 0.0,
        "SFT3_A": 0.0,
        "B_A": 0.002,
        "BT1_A": 0.0,
        "BT2_A": 0.0,
        "BT3_A": 0.0,
        "m_AB": 0.0004,
        "m_AC": -0.0011,
        "SF_B": 2.99,
        "SF_C": 3.0,
    },
    "mag": {"SF_X": 8.0e-5, "SF_Y": 8.1e-5, "SF_Z": 7.9e-5, "m_ZY": 0.0},
    "serial": "MWD123",
}


def test_spec_example_reads_and_missing_terms_are_zero(tmp_path: Path) -> None:
    p = tmp_path / "cal.json"
    p.write_text(json.dumps(SPEC_EXAMPLE))
    cal = load_calibration(p)
    assert cal.accel is not None
    assert cal.accel.sf[0, 0] == 3.01
    assert cal.accel.bias[0, 0] == 0.002
    assert cal.accel.m[0, 2] == -0.0011
    assert cal.accel.bias[1, 0] == 0.0
    assert cal.serial == "MWD123"


def test_write_read_is_exact(tmp_path: Path) -> None:
    cal = draw_tool(11).calibration()
    p = tmp_path / "cal.json"
    save_calibration(cal, p)
    again = load_calibration(p)
    assert again.to_mapping() == cal.to_mapping()
    assert cal.accel is not None
    assert again.accel is not None
    assert np.array_equal(again.accel.to_vector(), cal.accel.to_vector())
    data = json.loads(p.read_text())
    assert data["format"] == "mwd-calibration/1"
    assert set(data["accel"]) >= {"SF_A", "SFT3_C", "BT2_B", "m_CB"}
    assert len(data["mag"]) == 30


def _bad(**changes: Any) -> dict[str, Any]:
    d: dict[str, Any] = json.loads(json.dumps(SPEC_EXAMPLE))
    for path, value in changes.items():
        section, _, key = path.partition("__")
        if key:
            if value is None:
                d[section].pop(key)
            else:
                d[section][key] = value
        elif value is None:
            d.pop(section)
        else:
            d[section] = value
    return d


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (_bad(accel__SF_B=None), "no SF_B"),
        (_bad(accel__B_A=float("nan")), "not finite"),
        (_bad(accel__SF_A=0.306), "V/(m/s^2)"),
        (_bad(accel__SF_A=3010.0), "mV/g"),
        (_bad(mag__SF_X=0.08), "V/uT"),
        (_bad(accel__B_A=2.0), "mG"),
        (_bad(accel__m_AB=1.1), "mrad"),
        (_bad(accel__SF_X=8e-5), "belong in 'mag'"),
        (_bad(accel__SFT4_A=1.0), "unknown coefficients SFT4_A"),
        (_bad(accel__SF_A="3.0"), "must be a number"),
        (_bad(format="mwd-calibration/2"), "is not 'mwd-calibration/1'"),
        (_bad(format=None), "missing 'format'"),
        (_bad(accel=None, mag=None), "neither"),
        (_bad(T_C=500.0), "T_C"),
    ],
)
def test_bad_files_say_what_is_wrong(data: dict[str, Any], expected: str) -> None:
    with pytest.raises(CalibrationFileError) as info:
        Calibration.from_mapping(data, where="cal.json")
    assert expected in str(info.value)
    assert str(info.value).startswith("cal.json: ")


def test_cli_bad_calibration_is_one_line_and_nonzero(tmp_path: Path) -> None:
    csv = tmp_path / "raw.csv"
    csv.write_text("v_a,v_b,v_c\n0,0,-3\n")
    bad = tmp_path / "cal.json"
    bad.write_text('{\n  "format": "mwd-calibration/1",\n  "accel": {"SF_A": 3.0,,}\n}\n')
    r = run_cli("survey", csv, "--cal", bad)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"{bad}:3: not valid JSON" in lines[0]
    bad.write_text(json.dumps(_bad(accel__SF_A=0.306)))
    r = run_cli("survey", csv, "--cal", bad)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr
    r = run_cli("survey", csv, "--cal", tmp_path / "missing.json")
    assert r.returncode == 2
    assert "missing.json: no such file" in r.stderr
