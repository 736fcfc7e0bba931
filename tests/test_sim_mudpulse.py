"""The simulated tool's mud-pulse output: what it sends, when, with the truth beside it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from pipeline.sim.mudpulse import simulate_mudpulse
from transports.mudpulse.frames import SURVEY_STATUS_SHOCK


def test_simulate_writes_pressure_and_truth_that_the_decoder_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    args = ["simulate", "-o", out, "--stations", "3", "--outputs", "mudpulse,cal", "--quiet"]
    assert main([str(a) for a in args]) == 0
    truth = json.loads((out / "mudpulse_truth.json").read_text())
    assert truth["format"] == "mwd-sim-mudpulse/1"
    with np.load(out / "mudpulse.npz") as z:
        assert float(z["rate_hz"]) == 20.0
        assert str(z["tool"]) == "4242"
        assert z["pressure_psi"].dtype == np.float32
        edges = z["edges_s"]
    sent = truth["frames"]
    assert [f["station"] for f in sent if f["type"] == "survey"] == [0, 1, 2]
    # the truth's pulse times are the pulse train of its nibbles
    frames = [np.array([int(c, 16) for c in f["nibbles"]]) for f in sent]
    assert edges.size == sum(len(f) + 1 for f in frames) + len(truth["pumping"])
    assert main(["mudpulse-decode", str(out / "mudpulse.npz"), "--json", "--quiet"]) == 0
    got = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(f["nibbles"], f["valid"]) for f in got] == [(f["nibbles"], True) for f in sent]
    assert np.allclose([f["time_s"] for f in got], [f["time_s"] for f in sent], atol=0.05)


def test_frames_follow_the_run_surveys_after_pumps_on_and_shock_reported() -> None:
    sc = Scenario(seed=3, n_stations=4, impacts=(ImpactSpec(1, peak_g=900.0),))
    run = simulate_run(sc)
    mp = simulate_mudpulse(run)
    by_period = [[f for f in mp.frames if p.t_on_s <= f.t_first_s < p.t_off_s] for p in mp.pumping]
    for k, (period, frames) in enumerate(zip(mp.pumping, by_period, strict=True)):
        assert frames[0].type == "survey"
        assert frames[0].station == k
        assert frames[0].t_first_s > period.t_on_s + 15.0  # pumps up and flow seen first
        assert frames[-1].time_s < period.t_off_s  # done before the pumps go off
        v, temp = run.station_means()
        assert frames[0].values["v_a"] == pytest.approx(v[k, 0], abs=0.2e-3)
        assert frames[0].values["temp_c"] == pytest.approx(temp[k], abs=0.025)
    # the impact is in the stretch after station 1: the next SHOCK frame and survey report it
    impact_t = run.impacts[0].time_s
    shock = next(f for f in mp.frames if f.type == "shock" and f.t_first_s > impact_t)
    assert shock.values["peak_g"] >= 800.0
    assert shock.values["count"] >= 1
    quiet = [f for f in mp.frames if f.type == "shock" and f is not shock]
    assert all(f.values["count"] == 0 for f in quiet)
    after = by_period[2][0]
    assert after.values["status"] & SURVEY_STATUS_SHOCK
    assert not by_period[1][0].values["status"] & SURVEY_STATUS_SHOCK
    assert any(f.type == "toolface" for f in mp.frames)


def test_pressure_has_the_physical_layer_of_the_spec() -> None:
    run = simulate_run(Scenario(seed=4, n_stations=3))
    mp = simulate_mudpulse(run)
    p, fs = mp.pressure_psi, mp.rate_hz
    t = np.arange(p.size) / fs
    assert np.all(np.diff(mp.edges_s) >= 1.0 - 1e-9)  # no interval shorter than nibble 0
    for st in run.stations:  # pumps off while the tool surveys
        quiet = (t > st.t_start_s + 1) & (t < st.t_end_s - 1)
        assert np.abs(np.median(p[quiet])) < 100.0
    for per in mp.pumping:  # pumping: baseline within 1,500-4,000 psi (plus drift and pulses)
        on = (t > per.t_on_s + mp.spec.ramp_up_s) & (t < per.t_off_s)
        assert np.percentile(p[on], 5) > 1400.0
        assert np.percentile(p[on], 95) < 4300.0
        # with pulses: the upper tail stands 50-150 psi above the lower
        spread = np.percentile(p[on], 99) - np.percentile(p[on], 1)
        assert 50.0 < spread < 150.0 + 2 * 20.0 + 2 * 40.0 + 6 * mp.spec.noise_psi
