"""`pipeline mudpulse-decode` exits 1 when no frame was valid (issue 12, item 12): a file of
pressure with no telemetry in it, or of pulse times that make no good frame, is not a success."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.conftest import run_cli


def test_pressure_without_pulses_exits_1_and_says_so(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    t_s = np.arange(0, 300, 0.05)
    p_psi = 1500 + rng.normal(0, 2, t_s.size)  # pumps on, nobody pulsing
    path = tmp_path / "p.csv"
    np.savetxt(path, np.c_[t_s, p_psi], delimiter=",", header="time_s,pressure_psi", comments="")
    r = run_cli("mudpulse-decode", path, "--frames", tmp_path / "f.jsonl")
    assert r.returncode == 1, r.stderr
    assert "warning: no valid frame" in r.stderr
    assert (tmp_path / "f.jsonl").read_text() == ""  # the file is the (empty) answer


def test_pulse_times_that_make_only_bad_frames_exit_1(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.5, 3.0, 400))  # random spacing: CRCs fail
    path = tmp_path / "pulses.txt"
    path.write_text("\n".join(f"{t:.3f}" for t in times) + "\n")
    r = run_cli("mudpulse-decode", path, "--pulses", "--json")
    assert r.returncode == 1, r.stderr
    assert " 0 valid" in r.stderr
    assert r.stdout.count("\n") >= 1  # it did decode frames, none of them valid
