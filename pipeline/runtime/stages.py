"""Stages: the per-stream steps between decoding and the sinks.

A stage is made once per stream (tool) by its factory, ``factory(ctx, state)``; a ``Stage``
subclass is its own factory. The runtime hands every ``StreamBatch`` of that stream through
the stages in order (``process``), and at the end of input one final, empty batch
(``finish``: flush what is held back, run offline passes, revise surveys). The default chain:

1. ``stations``: station detection on the samples (stations that came ready-made from a
   decoder, mud-pulse SURVEY frames, are already in the batch and pass through);
2. ``survey``: the bench calibration applied to every station (``inc_bench_deg`` ...);
3. ``qc``: field QC of the best estimate against the references.

A drift tracker goes between ``survey`` and ``qc`` (``insert_before(stages, "qc", ...)``):
it corrects each survey's ``G``/``H`` and angles, and may revise earlier surveys in
``finish`` (an RTS pass) by adding them again with a higher ``revision``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import ClassVar

import numpy as np

from estimators.reference import qc_flags, qc_text
from estimators.stations import StationDetector, StationReading
from estimators.survey import compute_surveys, true_azimuth_deg
from pipeline.runtime.model import RunContext, StreamBatch, StreamState, Survey
from transports.decode import Event


class Stage(ABC):
    """One step of per-stream processing; one instance per stream."""

    name: ClassVar[str] = ""
    extra_columns: ClassVar[tuple[str, ...]] = ()  # survey CSV columns this stage adds

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        self.ctx = ctx
        self.state = state

    @abstractmethod
    def process(self, batch: StreamBatch) -> None:
        """Read what earlier stages put in ``batch``, add or correct what this stage knows."""

    def finish(self, batch: StreamBatch) -> None:
        """End of input (``batch.final``): flush held-back data; by default, ``process``.

        The final batch may carry what earlier stages flushed (the last station, its survey):
        a stage that overrides ``finish`` processes the batch too.
        """
        self.process(batch)


StageFactory = Callable[[RunContext, StreamState], Stage]


def stage_name(factory: StageFactory) -> str:
    return str(getattr(factory, "name", "") or getattr(factory, "__name__", ""))


def insert_before(
    stages: Sequence[StageFactory], name: str, factory: StageFactory
) -> list[StageFactory]:
    """``stages`` with ``factory`` before the stage called ``name`` (at the end if none is)."""
    out = list(stages)
    names = [stage_name(s) for s in out]
    out.insert(names.index(name) if name in names else len(out), factory)
    return out


def insert_after(
    stages: Sequence[StageFactory], name: str, factory: StageFactory
) -> list[StageFactory]:
    out = list(stages)
    names = [stage_name(s) for s in out]
    out.insert(names.index(name) + 1 if name in names else len(out), factory)
    return out


class StationDetection(Stage):
    """Static survey stations found in the stream's samples (estimators.stations)."""

    name = "stations"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        self.detector = StationDetector(ctx.station_criteria, state.stream)

    def _add(self, batch: StreamBatch, found: list[StationReading]) -> None:
        if found:
            batch.stations = sorted(batch.stations + found, key=lambda s: s.t_mid_s)

    def process(self, batch: StreamBatch) -> None:
        self._add(batch, self.detector.feed(batch.samples))

    def finish(self, batch: StreamBatch) -> None:
        self._add(batch, self.detector.feed(batch.samples) + self.detector.flush())


class BenchSurvey(Stage):
    """Every station surveyed with the bench calibration: the ``*_bench_*`` values, and the
    best estimate until a later stage corrects it. Stations are numbered per stream from 0."""

    name = "survey"

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        if ctx.calibration is None:
            raise ValueError("the survey stage needs a calibration")
        self.cal = ctx.calibration.require("accel")
        self._serial_checked = False

    def _check_serial(self, batch: StreamBatch) -> None:
        cal = self.ctx.calibration
        for e in batch.events:
            if e.kind != "tool" or cal is None or cal.serial is None:
                continue
            said = str(e.data.get("serial"))
            if said != cal.serial:
                batch.events.append(
                    Event(
                        e.t_s,
                        "warning",
                        f"the calibration is for serial {cal.serial}, but the tool on "
                        f"{self.state.stream or 'the bus'} says serial {said}",
                        self.state.stream,
                        {"calibration_serial": cal.serial, "tool_serial": said},
                    )
                )

    def process(self, batch: StreamBatch) -> None:
        self._check_serial(batch)
        if not batch.stations:
            return
        cal = self.ctx.calibration
        assert cal is not None
        v = np.array([s.v for s in batch.stations])
        temp = np.array([s.temp_c for s in batch.stations])
        G = cal.gravity(v[:, :3], temp)
        H = cal.field(v[:, 3:], temp) if cal.mag is not None else np.full_like(G, np.nan)
        sv = compute_surveys(G, H, self.ctx.min_inc_deg)
        azi_true = true_azimuth_deg(sv.azi_deg, self.ctx.reference.declination_deg)
        for k, st in enumerate(batch.stations):
            note = ""
            if np.isnan(sv.gtf_deg[k]):
                note = (
                    f"inclination below {self.ctx.min_inc_deg:g} deg: "
                    "azimuth and gravity toolface undefined"
                )
            survey = Survey(
                stream=self.state.stream,
                station=self.state.stations,
                reading=st,
                G_bench=G[k].copy(),
                H_bench=H[k].copy(),
                inc_bench_deg=float(sv.inc_deg[k]),
                azi_bench_deg=float(sv.azi_deg[k]),
                gtf_bench_deg=float(sv.gtf_deg[k]),
                G=G[k].copy(),
                H=H[k].copy(),
                inc_deg=float(sv.inc_deg[k]),
                azi_deg=float(sv.azi_deg[k]),
                gtf_deg=float(sv.gtf_deg[k]),
                mtf_deg=float(sv.mtf_deg[k]),
                gl_g=float(sv.gl_g[k]),
                hl_nt=float(sv.hl_nt[k]),
                dip_deg=float(sv.dip_deg[k]),
                azi_true_deg=float(azi_true[k]),
                note=note,
            )
            self.state.stations += 1
            batch.surveys.append(survey)


class FieldQC(Stage):
    """Field QC (G_L, H_L, dip against the references) of every survey's best estimate."""

    name = "qc"

    def process(self, batch: StreamBatch) -> None:
        if not batch.surveys:
            return
        ref, tol = self.ctx.reference, self.ctx.tolerances
        gl = np.array([s.gl_g for s in batch.surveys])
        hl = np.array([s.hl_nt for s in batch.surveys])
        dip = np.array([s.dip_deg for s in batch.surveys])
        flags = qc_flags(gl, hl, dip, ref, tol)
        if self.ctx.calibration is None or self.ctx.calibration.mag is None:
            flags = {k: f for k, f in flags.items() if k == "gl"}
        text = qc_text(flags)
        for k, s in enumerate(batch.surveys):
            s.qc = text[k]
            s.qc_flags = {name: bool(f[k]) for name, f in flags.items()}
            batch.events.append(
                Event(
                    s.time_s,
                    "survey",
                    f"station {s.station}{' rev ' + str(s.revision) if s.revision else ''}"
                    f" at {s.time_s:.1f} s: inc {s.inc_deg:.3f} azi {_deg(s.azi_deg)}"
                    f" gtf {_deg(s.gtf_deg)} G_L {s.gl_g:.5f} g H_L {s.hl_nt:.0f} nT"
                    f" dip {s.dip_deg:.3f}  {s.qc}",
                    s.stream,
                    {"station": s.station, "qc": s.qc, "revision": s.revision},
                )
            )


def _deg(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.3f}"


def default_stages() -> list[StageFactory]:
    """The chain a replay runs: station detection, bench survey, field QC."""
    return [StationDetection, BenchSurvey, FieldQC]
