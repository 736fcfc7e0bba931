"""Issue 7 acceptance, on seeded simulated runs (the confusion table is printed).

- one jar impact followed by each fault class on each of the six sensors, at sizes from just
  above the QC tolerance (1.3x) to gross (30x): the faulty sensor and its class named (and
  nothing else flagged) in at least 95 % of the runs;
- runs with an impact and no damage, and runs with no impact: no sensor flagged in at least
  98 % of them;
- the impact time within 1 s in every run that has one;
- degraded surveying within 0.2 deg inclination and 1 deg azimuth of the truth at every station
  where it says its geometry holds, and a reason at every station where it says it does not.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest

from estimators.diagnosis import Diagnosis
from estimators.model import ALL_SENSORS, triad_of
from estimators.survey import wrap_deg
from pipeline.sim import FaultSpec
from pipeline.sim.run import SimulatedRun
from pipeline.sim.scenario import FaultKind
from tests.doctor_cases import MULTIPLES, TOLERANCE, run_doctor, short_scenario, simulate

SIZED: tuple[FaultKind, ...] = ("bias_jump", "scale_change", "noisy")
UNSIZED: tuple[FaultKind, ...] = ("stuck", "dead")
SEEDS_UNSIZED = 2
N_IMPACT_CLEAN = 36
N_NO_IMPACT = 18


@dataclass(frozen=True)
class Case:
    label: str
    fault: FaultSpec | None
    impact: bool
    seed: int


def _cases() -> list[Case]:
    rng = np.random.default_rng(20260701)
    out: list[Case] = []
    seed = 7000
    for kind in SIZED:
        for sensor in ALL_SENSORS:
            for mult in MULTIPLES:
                size = TOLERANCE[(triad_of(sensor), kind)] * mult
                if kind != "noisy":
                    size *= float(rng.choice([-1.0, 1.0]))
                out.append(Case(f"{kind} x{mult:g}", FaultSpec(sensor, kind, size), True, seed))
                seed += 1
    for kind in UNSIZED:
        for sensor in ALL_SENSORS:
            for _ in range(SEEDS_UNSIZED):
                out.append(Case(kind, FaultSpec(sensor, kind), True, seed))
                seed += 1
    for _ in range(N_IMPACT_CLEAN):
        out.append(Case("impact, no damage", None, True, seed))
        seed += 1
    for _ in range(N_NO_IMPACT):
        out.append(Case("no impact", None, False, seed))
        seed += 1
    return out


@dataclass(frozen=True)
class Outcome:
    case: Case
    run: SimulatedRun
    diagnosis: Diagnosis
    flagged: list[tuple[str, str | None]]


@pytest.fixture(scope="module")
def outcomes() -> list[Outcome]:
    out = []
    for case in _cases():
        run = simulate(short_scenario(case.seed, case.fault, case.impact))
        d = run_doctor(run)
        flagged: list[tuple[str, str | None]] = [
            (s, j.fault) for s, j in d.sensors.items() if j.status != "ok"
        ]
        out.append(Outcome(case, run, d, flagged))
    return out


def _confusion(outcomes: list[Outcome]) -> str:
    """Rows: what was simulated; columns: what the doctor named (right sensor or not)."""
    classes = ["bias_jump", "scale_change", "stuck", "dead", "noisy", "other", "misalignment"]
    cols = ["none", *classes, "wrong sensor", "extra flags"]
    table: dict[str, Counter[str]] = {}
    for o in outcomes:
        truth = o.case.fault.kind if o.case.fault else o.case.label
        row = table.setdefault(truth, Counter())
        if not o.flagged:
            row["none"] += 1
            continue
        if o.case.fault is None:
            row[str(o.flagged[0][1])] += 1
            continue
        mine = [f for s, f in o.flagged if s == o.case.fault.sensor]
        row[str(mine[0]) if mine else "wrong sensor"] += 1
        if len(o.flagged) > len(mine):
            row["extra flags"] += 1
    width = max(len(k) for k in table) + 2
    lines = [" " * width + "".join(f"{c:>14}" for c in cols)]
    for truth, row in table.items():
        lines.append(f"{truth:<{width}}" + "".join(f"{row[c]:>14}" for c in cols))
    return "\n".join(lines)


def test_faulty_sensor_and_class_named_in_95_percent(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    faulty = [o for o in outcomes if o.case.fault is not None]
    assert len(outcomes) >= 100
    named = [o for o in faulty if o.flagged == [(o.case.fault.sensor, o.case.fault.kind)]]  # type: ignore[union-attr]
    misses = [o for o in faulty if o not in named]
    by_size: dict[str, list[bool]] = {}
    for o in faulty:
        by_size.setdefault(o.case.label, []).append(o in named)
    with capsys.disabled():
        print("\n\ndoctor confusion table (rows: simulated; columns: named on the faulty sensor)")
        print(_confusion(outcomes))
        print(
            "named per fault and size: "
            + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in by_size.items())
        )
        print(f"faulty runs named: {len(named)}/{len(faulty)} = {len(named) / len(faulty):.1%}")
        for o in misses:
            assert o.case.fault is not None
            print(
                f"  missed {o.case.fault.sensor} {o.case.fault.kind} {o.case.fault.size:+.4g}: "
                f"flagged {o.flagged}"
            )
    assert len(named) / len(faulty) >= 0.95


def test_undamaged_runs_flag_nothing_in_98_percent(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    clean = [o for o in outcomes if o.case.fault is None]
    quiet = [o for o in clean if not o.flagged]
    with capsys.disabled():
        share = len(quiet) / len(clean)
        print(f"\nundamaged runs with nothing flagged: {len(quiet)}/{len(clean)} = {share:.1%}")
        for o in clean:
            if o.flagged:
                print(f"  {o.case.label} seed {o.case.seed}: flagged {o.flagged}")
    assert {o.case.label for o in clean} == {"impact, no damage", "no impact"}
    assert len(quiet) / len(clean) >= 0.98
    assert all(o.diagnosis.verdict == "healthy" for o in quiet)


def test_impact_time_within_1_s_in_every_run_with_one(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    errors = []
    for o in outcomes:
        if o.run.impacts:
            truth = o.run.impacts[0].time_s
            assert len(o.diagnosis.impacts) == 1, o.diagnosis.impacts
            errors.append(abs(o.diagnosis.impacts[0].time_s - truth))
            assert o.diagnosis.impacts[0].kind == "jar"
        else:
            assert o.diagnosis.impacts == []
    with capsys.disabled():
        print(f"\nimpact time error: max {max(errors) * 1e3:.1f} ms over {len(errors)} runs")
    assert max(errors) <= 1.0


def test_degraded_surveying_holds_its_accuracy_where_it_says_it_holds(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    inc_err: list[float] = []
    azi_err: list[float] = []
    n_held = n_all = n_runs = 0
    per_sensor: Counter[str] = Counter()
    for o in outcomes:
        g = o.diagnosis.degraded
        if g is None:
            continue
        n_runs += 1
        per_sensor[g.sensor] += 1
        truth_t = np.array([s.t_mid_s for s in o.run.stations])
        k = [
            int(np.argmin(np.abs(truth_t - o.diagnosis.station_t_s[i])))
            for i in o.diagnosis.degraded_stations
        ]
        inc = np.array([o.run.stations[i].inc_deg for i in k])
        azi = np.array([o.run.stations[i].azi_deg for i in k])
        held = g.holds
        n_held += int(held.sum())
        n_all += len(held)
        inc_err += list(np.abs(g.inc_deg[held] - inc[held]))
        azi_err += list(np.abs(wrap_deg(g.azi_deg[held] - azi[held])))
        assert all(r for r, h in zip(g.reasons, held, strict=True) if not h)
        inc_ok = g.inc_holds
        assert np.all(np.abs(g.inc_deg[inc_ok] - inc[inc_ok]) <= 0.2)
    with capsys.disabled():
        print(
            f"\ndegraded surveying: {n_runs} runs ({dict(per_sensor)}), holds at {n_held}/{n_all} "
            f"stations; there max |inc err| {max(inc_err):.3f} deg, max |azi err| "
            f"{max(azi_err):.3f} deg"
        )
    assert n_runs >= 20
    assert set(per_sensor) == set(ALL_SENSORS)
    assert n_held >= 0.8 * n_all
    assert max(inc_err) <= 0.2
    assert max(azi_err) <= 1.0
