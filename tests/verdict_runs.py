"""Simulated runs with a jar impact and a damaged sensor, through the replay chain with the
doctor's alerts, scored against the simulator's truth: what the verdict-driven stream does
before and after the impact, live and smoothed, relative to the bench calibration alone."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from estimators.core.survey import wrap_deg
from estimators.doctor.sensor_judgement import DoctorConfig
from estimators.drift.tracker import DriftTracker
from pipeline.runtime import RunContext, StreamState
from pipeline.runtime.context import DriftSettings
from pipeline.runtime.records import StreamBatch, Survey
from pipeline.runtime.stages.chains import tracking_stages, with_alerts
from pipeline.sim import FaultSpec, Scenario, simulate_run
from pipeline.sim.run import SimulatedRun
from tests.doctor_cases import short_run
from tests.drift_helpers import rms

BLOCK_S = 10.0  # the samples reach the chain in blocks of this much tool time, as from a bus


def fault_scenario(seed: int, fault: FaultSpec | None, n: int = 20, after: int = 9) -> Scenario:
    """``n`` stations, 120 s drilling between, the jar after station ``after`` (10 stations
    either side by default): :func:`tests.doctor_cases.short_run`."""
    return short_run(seed, n=n, drill_s=120.0, impact_after=after, fault=fault)


@dataclass(frozen=True)
class Streamed:
    """A run through the chain: every station's survey as the stream last had it before the
    end of input (``live``) and after the RTS pass (``smoothed``), in station order."""

    run: SimulatedRun
    live: list[Survey]
    smoothed: list[Survey]
    tracker: DriftTracker

    @property
    def after(self) -> np.ndarray:
        t_s = self.run.impacts[0].time_s
        return np.array([s.time_s > t_s for s in self.smoothed])

    def errors(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        """Inclination and azimuth errors (deg) per station: 'bench', 'live', 'smoothed'."""
        surveys = self.live if which == "live" else self.smoothed
        inc_t = np.array([s.inc_deg for s in self.run.stations])
        azi_t = np.array([s.azi_deg for s in self.run.stations])
        if which == "bench":
            inc = np.array([s.inc_bench_deg for s in surveys])
            azi = np.array([s.azi_bench_deg for s in surveys])
        else:
            inc = np.array([s.inc_deg for s in surveys])
            azi = np.array([s.azi_deg for s in surveys])
        return inc - inc_t, wrap_deg(azi - azi_t)

    def ratios(self, which: str, after: bool) -> tuple[float, float]:
        """RMS inclination and azimuth error of ``which`` over the stations before (after) the
        impact, each relative to the bench calibration alone on the same stations."""
        m = self.after if after else ~self.after
        inc_b, azi_b = self.errors("bench")
        inc, azi = self.errors(which)
        return rms(inc[m]) / rms(inc_b[m]), rms(azi[m]) / rms(azi_b[m])


def stream(run: SimulatedRun) -> Streamed:
    """The run's samples through the replay chain with the doctor's alerts
    (``with_alerts(tracking_stages(True))``, RTS pass at the end), block by block."""
    ctx = RunContext(
        calibration=run.tool.calibration(),
        reference=run.reference,
        drift=DriftSettings(smooth=True),
    )
    state = StreamState("")
    chain = [f(ctx, state) for f in with_alerts(tracking_stages(True))]
    live: dict[int, Survey] = {}
    t = run.samples.t_s
    edges = np.arange(t[0], t[-1] + BLOCK_S, BLOCK_S)
    for lo, hi in itertools.pairwise(edges):
        batch = StreamBatch("", run.samples.select((t >= lo) & (t < hi)))
        for stage in chain:
            stage.process(batch)
        live.update({s.station: s for s in batch.surveys})
    last = StreamBatch("", final=True)
    for stage in chain:
        stage.finish(last)
    smoothed = dict(live)
    smoothed.update({s.station: s for s in last.surveys if s.revision})
    live.update({s.station: s for s in last.surveys if not s.revision})
    assert state.drift is not None
    keys = sorted(smoothed)
    return Streamed(run, [live[k] for k in keys], [smoothed[k] for k in keys], state.drift)


def streamed(seed: int, fault: FaultSpec | None) -> Streamed:
    return stream(simulate_run(fault_scenario(seed, fault)))


@contextmanager
def tilts_at_the_quarter() -> Iterator[None]:
    """Within it, the doctor corrects an accelerometer's tilt only where its fit's sigma is
    within a quarter of the tolerance, as every other change (main before issue 16's rule):
    the runs it leaves out a sensor on, for what surveying without it does there."""
    init, limit = DoctorConfig.__init__, DoctorConfig().well_determined

    def quarter(self: DoctorConfig, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("well_determined_accel_tilt", limit)
        init(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DoctorConfig, "__init__", quarter)
        yield
