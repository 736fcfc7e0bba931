"""Issue 16: the bias and scale jumps a tilted sensor makes the doctor's jump tracker learn are
predicted from the stations after the impact, so that evidence no longer counts against a tilt
(C tilted towards A had been read as an A bias shift).

Oracles: the simulator's truth (the tilted sensor, its direction and size), chi-square quantiles
for the jump block's degrees of freedom, and the same prediction made with another step (the
response is a slope, not an artefact of its step).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.stats import chi2

from estimators.core.sensor_model import SENSORS, triad_of
from estimators.doctor import drift_evidence
from estimators.doctor.drift_evidence import JumpConfig, drift_inputs, impact_jumps
from estimators.doctor.fault_fit import CoefficientJumps
from estimators.doctor.faults import Correction
from estimators.doctor.impacts import detect_impacts
from estimators.doctor.sensor_judgement import DoctorConfig, rails
from estimators.drift.tracker import DriftTracker
from pipeline.commands.doctor import find_impacts
from pipeline.runtime.recording import load_recording
from pipeline.sim import FaultSpec, ImpactSpec, Scenario, simulate_run
from pipeline.sim.can_outputs import write_mcap
from pipeline.sim.run import SimulatedRun
from tests.verdict_runs import Streamed, streamed

CONSISTENT = 0.999  # chi-square quantile a right prediction stays under
SLOPE_RTOL = 0.05  # the response at half the step, relative to its largest entry


def true_tilt(fault: FaultSpec) -> Correction:
    """The simulator's tilt as the doctor's correction: the sensor tilted towards the next one of
    its triad (:func:`pipeline.sim.forward_model.tilted`), by ``fault.size`` deg."""
    triad = SENSORS[triad_of(fault.sensor)]
    i = triad.index(fault.sensor)
    others = [s for s in triad if s != fault.sensor]
    d = [0.0, 0.0]
    d[others.index(triad[(i + 1) % 3])] = math.radians(fault.size)
    return Correction(fault.sensor, "misalignment", (d[0], d[1]))


def jump_block(s: Streamed, config: JumpConfig | None = None) -> CoefficientJumps:
    """The jump across the run's one impact, as ``pipeline doctor`` measures it."""
    cal = s.run.tool.calibration()
    impacts = detect_impacts(s.run.samples, rails(cal)[0][:3], DoctorConfig().impact)
    stations = [v.reading for v in s.live]
    inputs = drift_inputs(s.tracker.history, cal, s.run.reference, stations, impacts, config)
    (block,) = inputs.evidence
    return block


def _chi2(block: CoefficientJumps, corrections: list[Correction]) -> float:
    y = block.residuals(corrections)
    return float(y @ y)


@pytest.mark.parametrize(
    ("fault", "seen"),
    [
        (FaultSpec("C", "misalignment", 0.4), True),
        (FaultSpec("C", "misalignment", 0.2), True),
        (FaultSpec("A", "misalignment", 0.3), True),
        # X towards Y moves little the tracker has states for: nothing to see, nothing to spoil
        (FaultSpec("X", "misalignment", 0.4), False),
    ],
    ids=lambda v: f"{v.sensor}-{v.size}" if isinstance(v, FaultSpec) else "",
)
def test_the_jumps_a_true_tilt_predicts_are_the_jumps_learnt(fault: FaultSpec, seen: bool) -> None:
    s = streamed(1, fault)
    block = jump_block(s)
    tilt = true_tilt(fault)
    limit = float(chi2.ppf(CONSISTENT, len(block.names)))
    told = _chi2(block, [tilt])
    untold = _chi2(block, [])
    assert told < limit, (told, limit)
    if seen:  # predicting no jump for the tilt (as before) is far off
        assert untold > limit, (untold, limit)
        assert told < untold / 4


def test_the_response_is_a_slope() -> None:
    s = streamed(1, FaultSpec("C", "misalignment", 0.3))
    a = jump_block(s).tilt_response
    b = jump_block(s, JumpConfig(tilt_step_rad=0.5e-3)).tilt_response
    assert set(a) == set(b) == {"A", "B", "C", "X", "Y", "Z"}
    for sensor, T in a.items():
        scale = float(np.max(np.abs(T)))
        np.testing.assert_allclose(b[sensor], T, atol=SLOPE_RTOL * scale, err_msg=sensor)


def test_a_sensor_left_out_takes_its_rows_of_the_response_and_the_fixed_changes() -> None:
    T = {"C": np.arange(8.0).reshape(4, 2)}
    first = Correction("A", "bias_jump", (1.0,))
    j = CoefficientJumps(("B_A", "SF_A", "B_C", "SF_C"), np.ones(4), np.ones(4), 5.0, T, (first,))
    tilt = Correction("C", "misalignment", (1.0, -1.0))
    np.testing.assert_allclose(j.predicted([tilt]), [1.0 - 1.0, -1.0, -1.0, -1.0])
    kept = j.without({"A"})
    assert kept.names == ("B_C", "SF_C")
    np.testing.assert_allclose(kept.tilt_response["C"], T["C"][2:])
    np.testing.assert_allclose(kept.predicted([tilt]), [-1.0, -1.0])


SHIPPED = Path(__file__).resolve().parents[1] / "recordings" / "jar-damaged"
B_TILT_DEG = -0.372  # B towards C: the B tilt the doctor fits best on the shipped run, 2nd


def _through_mcap(run: SimulatedRun, folder: Path) -> CoefficientJumps:
    """The jump across the run's impact as ``pipeline doctor`` measures it on its MCAP."""
    folder.mkdir()
    path = write_mcap(run, folder)[0]
    stream = load_recording(path, run.tool.calibration(), run.reference).streams["can0"]
    assert stream.tracker is not None
    cal = run.tool.calibration()
    impacts = find_impacts(stream, cal, DoctorConfig())
    (block,) = impact_jumps(stream.tracker.history, cal, run.reference, stream.stations, impacts)
    return block


def test_on_the_jar_damaged_run_a_b_tilt_would_be_learnt_as_its_bias_shift(
    tmp_path: Path,
) -> None:
    """Why the shipped doctor JSON's next best (a tilt of B) is now 6, not 38, worse than the
    truth's bias shift of B: on those stations a B tilt makes the jump tracker learn a B bias
    shift too, which the old score charged the tilt for.

    The shipped run is remade (its truth.json's scenario, checked), then again with B tilted by
    the doctor's second-best fit instead of the bias shift: the jumps learnt on the tilted run
    are what the shipped run's tilt response predicts for that tilt, a B bias shift among them.
    """
    truth = json.loads((SHIPPED / "truth.json").read_text())
    shipped = Scenario(
        seed=1, n_stations=12, impacts=(ImpactSpec(5),), fault=FaultSpec("B", "bias_jump", 0.005)
    ).at_default_drift_rate()
    bias_run = simulate_run(shipped)
    # the shipped run: its truth.json as written (tuples as JSON lists)
    assert json.loads(json.dumps(bias_run.truth_mapping()["scenario"])) == truth["scenario"]
    bias = _through_mcap(bias_run, tmp_path / "bias")
    tilt = FaultSpec("B", "misalignment", B_TILT_DEG)
    tilted = _through_mcap(simulate_run(replace(shipped, fault=tilt)), tmp_path / "tilt")
    predicted = bias.predicted([true_tilt(tilt)])
    y = (tilted.jump - predicted) / tilted.sigma
    assert float(y @ y) < chi2.ppf(CONSISTENT, len(y))
    k = tilted.names.index("B_B")
    # a bias shift of B as large as the truth's, from the tilt alone (g)
    assert abs(predicted[k] - truth["fault"]["size"]) < 3 * tilted.sigma[k]
    assert abs(tilted.jump[k] - predicted[k]) < 3 * tilted.sigma[k]


def test_the_jump_trackers_skip_only_what_they_do_not_use(monkeypatch: pytest.MonkeyPatch) -> None:
    """The jump trackers run without surveys (``DriftTracker(surveys=False)``) and take the
    plain jump from the run that found it where the open gate would run the same steps: the
    evidence is the same to the bit as with surveys on and every tracker run afresh."""
    s = streamed(2, FaultSpec("C", "misalignment", 0.3))
    nearest = JumpConfig(max_after=4)  # the judgement at the 4th station after: all taken
    fast = jump_block(s, nearest)
    plain_init = DriftTracker.__init__

    def surveying(self: DriftTracker, *args: Any, surveys: bool = True, **kwargs: Any) -> None:
        plain_init(self, *args, surveys=True, **kwargs)

    first = drift_evidence._FreshJump.first

    def unclean(self: Any, cal: Any) -> Any:
        found = first(self, cal)
        assert found is not None
        assert found[2], "the shortcut is not taken on this run: the test tests nothing"
        return (*found[:2], False)

    monkeypatch.setattr(DriftTracker, "__init__", surveying)
    monkeypatch.setattr(drift_evidence._FreshJump, "first", unclean)
    slow = jump_block(s, nearest)
    np.testing.assert_array_equal(fast.jump, slow.jump)
    np.testing.assert_array_equal(fast.sigma, slow.sigma)
    assert set(fast.tilt_response) == set(slow.tilt_response)
    for sensor, T in fast.tilt_response.items():
        np.testing.assert_array_equal(T, slow.tilt_response[sensor], err_msg=sensor)


def test_a_tracker_without_surveys_runs_the_same_filter() -> None:
    s = streamed(2, FaultSpec("A", "misalignment", 0.3))
    cal, ref = s.run.tool.calibration(), s.run.reference
    stations = [v.reading for v in s.live]
    on, off = DriftTracker(cal, ref), DriftTracker(cal, ref, surveys=False)
    for st in stations:
        a, b = on.update(st), off.update(st)
        assert (a.status, a.reason) == (b.status, b.reason)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.P, b.P)
        assert len(a.corrected) == 1
        assert len(b.corrected) == 0  # no survey computed
    for a, b in zip(on.smooth(), off.smooth(), strict=True):
        np.testing.assert_array_equal(a.x, b.x)
        assert len(b.corrected) == 0
