"""Bench CSV reading: aliases, free column order, and bad rows reported by line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import CsvFormatError
from pipeline.files.bench_csv import read_bench_csv


def test_paper_aliases_any_order_any_case(tmp_path: Path) -> None:
    p = tmp_path / "b.csv"
    p.write_text("V_C,Tilt,operator,V_A,Temp,v_b,AZIMUTH\n-3,45,jo,0.1,31.5,0.2,12\n")
    t = read_bench_csv(p, required=("tilt_deg", "v_a", "v_b", "v_c"))
    assert t.get("tilt_deg")[0] == 45
    assert t.get("temp_c")[0] == 31.5
    assert t.get("azimuth_deg")[0] == 12
    assert t.stack(("v_a", "v_b", "v_c")).tolist() == [[0.1, 0.2, -3.0]]
    assert "operator" not in t.columns
    assert t.station == ["1"]


def test_bad_rows_are_named_by_line_and_left_out(tmp_path: Path) -> None:
    p = tmp_path / "b.csv"
    p.write_text(
        "station,v_a,v_b,v_c,temp_c\n"
        "s1,0.1,0.2,-3,30\n"
        "s2,0.1,,-3,30\n"
        "# a comment\n"
        "s3,0.1,abc,-3,30\n"
        "s4,0.1,0.2,-3\n"
        "s5,0.1,0.2,nan,30\n"
        "\n"
        "s6,0.3,0.2,-3,31\n"
    )
    t = read_bench_csv(p, required=("v_a", "v_b", "v_c"))
    assert t.station == ["s1", "s6"]
    assert t.lines == [2, 9]
    msgs = {pr.line: pr.message for pr in t.problems}
    assert set(msgs) == {3, 5, 6, 7}
    assert "v_b is empty" in msgs[3]
    assert "'abc' is not a number" in msgs[5]
    assert "4 fields" in msgs[6]
    assert "v_c is nan" in msgs[7]
    np.testing.assert_array_equal(t.get("temp_c"), [30, 31])


def test_missing_required_column_is_a_file_error(tmp_path: Path) -> None:
    p = tmp_path / "b.csv"
    p.write_text("v_a,v_b\n1,2\n")
    with pytest.raises(CsvFormatError, match=r"b.csv:1: missing column v_c"):
        read_bench_csv(p, required=("v_a", "v_b", "v_c"))


def test_empty_and_binary_files(tmp_path: Path) -> None:
    p = tmp_path / "e.csv"
    p.write_text("")
    with pytest.raises(CsvFormatError, match="empty file"):
        read_bench_csv(p)
    p.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(CsvFormatError, match="not a text CSV"):
        read_bench_csv(p)
