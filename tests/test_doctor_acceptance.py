"""Issue 7 acceptance through the real path, on 150 seeded simulated runs:

simulated run -> the CAN frames the tool sends, written as an MCAP recording (most runs) or a
CAN log (every tenth run, rotating through candump .log, .asc, .blf, .trc and .csv) -> the
runtime, exactly as ``pipeline replay`` runs it -> its station detection and drift tracker ->
the doctor's judgement (``pipeline.commands.doctor.judge``, what the command prints).

- one jar impact followed by each fault class on each of the six sensors, at sizes from just
  above the QC tolerance (1.3x) to gross (30x): the faulty sensor and its class named (and
  nothing else flagged) in at least 95 % of the runs;
- runs with an impact and no damage, and runs with no impact: no sensor flagged in at least
  98 % of them;
- the impact time within 1 s in every run that has one;
- degraded surveying within 0.2 deg inclination and 1 deg azimuth of the truth at every station
  where it says its geometry holds, and a reason at every station where it says it does not.

Each run is judged twice, with the drift tracker's evidence (the default) and without
(``--no-drift``); both confusion tables are printed. Logs are written and replayed in-process.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from estimators.core.sensor_model import ALL_SENSORS, triad_of
from estimators.core.survey import wrap_deg
from estimators.doctor.diagnosis import Diagnosis
from pipeline.commands.doctor import judge
from pipeline.runtime.recording import load_recording
from pipeline.sim import FaultSpec
from pipeline.sim.can_outputs import run_frames, write_mcap
from pipeline.sim.run import SimulatedRun
from pipeline.sim.scenario import FaultKind
from tests.doctor_cases import MULTIPLES, TOLERANCE, short_scenario, simulate
from transports.can.logs import write_log

SIZED: tuple[FaultKind, ...] = ("bias_jump", "scale_change", "noisy")
UNSIZED: tuple[FaultKind, ...] = ("stuck", "dead")
SEEDS_UNSIZED = 2
N_IMPACT_CLEAN = 36
N_NO_IMPACT = 18
LOG_EVERY = 10  # every tenth run through a CAN log, the others through MCAP
LOG_FORMATS = (".log", ".asc", ".blf", ".trc", ".csv")


@dataclass(frozen=True)
class Case:
    label: str
    fault: FaultSpec | None
    impact: bool
    seed: int
    form: str


def _cases() -> list[Case]:
    rng = np.random.default_rng(20260701)
    specs: list[tuple[str, FaultSpec | None, bool]] = []
    for kind in SIZED:
        for sensor in ALL_SENSORS:
            for mult in MULTIPLES:
                size = TOLERANCE[(triad_of(sensor), kind)] * mult
                if kind != "noisy":
                    size *= float(rng.choice([-1.0, 1.0]))
                specs.append((f"{kind} x{mult:g}", FaultSpec(sensor, kind, size), True))
    for kind in UNSIZED:
        for sensor in ALL_SENSORS:
            specs += [(kind, FaultSpec(sensor, kind), True)] * SEEDS_UNSIZED
    specs += [("impact, no damage", None, True)] * N_IMPACT_CLEAN
    specs += [("no impact", None, False)] * N_NO_IMPACT
    out = []
    for n, (label, fault, impact) in enumerate(specs):
        form = LOG_FORMATS[(n // LOG_EVERY) % len(LOG_FORMATS)] if n % LOG_EVERY == 0 else ".mcap"
        out.append(Case(label, fault, impact, 7000 + n, form))
    return out


def record(run: SimulatedRun, folder: Path, form: str) -> Path:
    """The run as the recording a user would have: MCAP or a CAN log of that format."""
    if form == ".mcap":
        return write_mcap(run, folder)[0]
    path = folder / f"run{form}"
    write_log(path, run_frames(run))
    return path


@dataclass(frozen=True)
class Outcome:
    case: Case
    run: SimulatedRun
    with_drift: Diagnosis
    without_drift: Diagnosis
    stations: int

    def flagged(self, drift: bool = True) -> list[tuple[str, str | None]]:
        d = self.with_drift if drift else self.without_drift
        return [(s, j.fault) for s, j in d.sensors.items() if j.status != "ok"]

    def named(self, drift: bool = True) -> bool:
        f = self.case.fault
        return f is not None and self.flagged(drift) == [(f.sensor, f.kind)]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> list[Outcome]:
    folder = tmp_path_factory.mktemp("acceptance")
    out = []
    for case in _cases():
        run = simulate(short_scenario(case.seed, case.fault, case.impact))
        path = record(run, folder, case.form)
        cal = run.tool.calibration()
        rec = load_recording(path, cal, run.reference)
        assert rec.truncated is None
        assert rec.notes == ()
        assert len(rec.streams) == 1  # can0, or can1 where the format counts channels from 1
        stream = next(iter(rec.streams.values()))
        assert stream.serial == str(run.tool.serial)
        assert stream.tracker is not None
        with_drift = judge(stream, cal, run.reference)
        without_drift = judge(stream, cal, run.reference, drift=False)
        out.append(Outcome(case, run, with_drift, without_drift, len(stream.stations)))
        path.unlink()
    return out


def _confusion(outcomes: list[Outcome], drift: bool) -> str:
    """Rows: what was simulated; columns: what the doctor named (right sensor or not)."""
    classes = ["bias_jump", "scale_change", "stuck", "dead", "noisy", "other", "misalignment"]
    cols = ["none", *classes, "wrong sensor", "extra flags"]
    table: dict[str, Counter[str]] = {}
    for o in outcomes:
        truth = o.case.fault.kind if o.case.fault else o.case.label
        row = table.setdefault(truth, Counter())
        flagged = o.flagged(drift)
        if not flagged:
            row["none"] += 1
            continue
        if o.case.fault is None:
            row[str(flagged[0][1])] += 1
            continue
        mine = [f for s, f in flagged if s == o.case.fault.sensor]
        row[str(mine[0]) if mine else "wrong sensor"] += 1
        if len(flagged) > len(mine):
            row["extra flags"] += 1
    width = max(len(k) for k in table) + 2
    lines = [" " * width + "".join(f"{c:>14}" for c in cols)]
    for truth, row in table.items():
        lines.append(f"{truth:<{width}}" + "".join(f"{row[c]:>14}" for c in cols))
    return "\n".join(lines)


def _mean_confidence(outcomes: list[Outcome], drift: bool) -> float:
    conf = [
        (o.with_drift if drift else o.without_drift).sensors[o.case.fault.sensor].confidence
        for o in outcomes
        if o.case.fault is not None and o.named(drift)
    ]
    return float(np.mean(conf))


def test_through_recordings_of_every_form(outcomes: list[Outcome]) -> None:
    assert len(outcomes) >= 100
    forms = Counter(o.case.form for o in outcomes)
    assert set(forms) == {".mcap", *LOG_FORMATS}
    # the runtime's station detection finds every static station of the simulated run
    assert all(o.stations == len(o.run.stations) for o in outcomes)


def test_faulty_sensor_and_class_named_in_95_percent(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    faulty = [o for o in outcomes if o.case.fault is not None]
    with capsys.disabled():
        for drift, title in ((True, "with the drift tracker's evidence"), (False, "without")):
            named = [o for o in faulty if o.named(drift)]
            by_size: dict[str, list[bool]] = {}
            for o in faulty:
                by_size.setdefault(o.case.label, []).append(o.named(drift))
            print(
                f"\n\ndoctor confusion table through recordings, {title} (rows: simulated; "
                "columns: named on the faulty sensor)"
            )
            print(_confusion(outcomes, drift))
            print(
                "named per fault and size: "
                + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in by_size.items())
            )
            print(
                f"faulty runs named: {len(named)}/{len(faulty)} = {len(named) / len(faulty):.1%}"
                f"; mean confidence of the named {_mean_confidence(outcomes, drift):.3f}"
            )
            for o in faulty:
                if not o.named(drift):
                    assert o.case.fault is not None
                    print(
                        f"  missed {o.case.fault.sensor} {o.case.fault.kind} "
                        f"{o.case.fault.size:+.4g} ({o.case.form}): flagged {o.flagged(drift)}"
                    )
    assert sum(o.named() for o in faulty) / len(faulty) >= 0.95


def test_undamaged_runs_flag_nothing_in_98_percent(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    clean = [o for o in outcomes if o.case.fault is None]
    assert {o.case.label for o in clean} == {"impact, no damage", "no impact"}
    with capsys.disabled():
        for drift in (True, False):
            quiet = [o for o in clean if not o.flagged(drift)]
            share = len(quiet) / len(clean)
            print(
                f"\nundamaged runs with nothing flagged ({'with' if drift else 'without'} drift "
                f"evidence): {len(quiet)}/{len(clean)} = {share:.1%}"
            )
            for o in clean:
                if o.flagged(drift):
                    print(f"  {o.case.label} seed {o.case.seed}: flagged {o.flagged(drift)}")
    quiet = [o for o in clean if not o.flagged()]
    assert len(quiet) / len(clean) >= 0.98
    assert all(o.with_drift.verdict == "healthy" for o in quiet)


def test_impact_time_within_1_s_in_every_run_with_one(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    errors = []
    for o in outcomes:
        d = o.with_drift
        if o.run.impacts:
            truth = o.run.impacts[0].time_s
            assert len(d.impacts) == 1, d.impacts
            errors.append(abs(d.impacts[0].time_s - truth))
            assert d.impacts[0].kind == "jar"
        else:
            assert d.impacts == []
    with capsys.disabled():
        print(f"\nimpact time error: max {max(errors) * 1e3:.1f} ms over {len(errors)} runs")
    assert max(errors) <= 1.0


def _degraded_errors(o: Outcome, d: Diagnosis) -> tuple[list[float], list[float], int, int]:
    """|inc| and |azi| errors at the stations where the degraded survey holds; held, all."""
    g = d.degraded
    if g is None:
        return [], [], 0, 0
    truth_t = np.array([s.t_mid_s for s in o.run.stations])
    k = [int(np.argmin(np.abs(truth_t - d.station_t_s[i]))) for i in d.degraded_stations]
    inc = np.array([o.run.stations[i].inc_deg for i in k])
    azi = np.array([o.run.stations[i].azi_deg for i in k])
    held = g.holds
    assert all(r for r, h in zip(g.reasons, held, strict=True) if not h)
    inc_ok = g.inc_holds
    assert np.all(np.abs(g.inc_deg[inc_ok] - inc[inc_ok]) <= 0.2)
    return (
        list(np.abs(g.inc_deg[held] - inc[held])),
        list(np.abs(wrap_deg(g.azi_deg[held] - azi[held]))),
        int(held.sum()),
        len(held),
    )


def test_degraded_surveying_holds_its_accuracy_where_it_says_it_holds(
    outcomes: list[Outcome], capsys: pytest.CaptureFixture[str]
) -> None:
    for drift in (False, True):
        inc_err: list[float] = []
        azi_err: list[float] = []
        n_held = n_all = n_runs = 0
        per_sensor: Counter[str] = Counter()
        for o in outcomes:
            d = o.with_drift if drift else o.without_drift
            if d.degraded is None:
                continue
            n_runs += 1
            per_sensor[d.degraded.sensor] += 1
            i_err, a_err, held, n = _degraded_errors(o, d)
            inc_err += i_err
            azi_err += a_err
            n_held += held
            n_all += n
        base = "from the drift-tracked calibration" if drift else "bench calibration"
        rms_inc = float(np.sqrt(np.mean(np.square(inc_err))))
        rms_azi = float(np.sqrt(np.mean(np.square(azi_err))))
        with capsys.disabled():
            print(
                f"\ndegraded surveying ({base}): {n_runs} runs ({dict(per_sensor)}), holds at "
                f"{n_held}/{n_all} stations; there |inc err| max {max(inc_err):.3f} deg, rms "
                f"{rms_inc:.3f}; |azi err| max {max(azi_err):.3f} deg, rms {rms_azi:.3f}"
            )
    assert n_runs >= 20
    assert set(per_sensor) == set(ALL_SENSORS)
    assert n_held >= 0.8 * n_all
    assert max(inc_err) <= 0.2
    assert max(azi_err) <= 1.0
