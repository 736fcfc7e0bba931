"""Position uncertainty and clearance after every survey (``--offsets``, ``--error-model``).

After QC, each survey's station joins the well: its position (minimum curvature from the tie-on,
the first survey, :class:`~pipeline.runtime.context.ClearanceSettings`) and its covariance,
station by station (:class:`estimators.uncertainty.IncrementalCovariance`), under the generic
ISCWSA model and, where drift tracking runs, under the tool's own (Rev 5 with the sensor terms
of the tracker's posterior covariance at the station, :func:`estimators.uncertainty.
tracker_sources`; with the tracker's soft-iron states, their uncertainty joins that of the
magnetometers' scale factors, :func:`sensor_covariance`). Against each offset well, the ISCWSA
separation factor at the new station and the offset's closest point
(:func:`estimators.uncertainty.separation`) under the model ``--error-model`` names. The survey
gets a :class:`~pipeline.runtime.records.ClearanceRow` and its terminal line the lowest SF.

Alerts (``EventKind.ALERT``, ``data["alert"] == "clearance"``): a ``warning`` at the first
station whose SF to a well is below ``WARNING_SF``, a ``critical`` one at the first below
``CRITICAL_SF``; once per level and well, again after the SF has been back above 1.5.

Surveys drift tracking rejected (interference) do not join the well. At the end of a replay the
RTS pass revises every survey: the well is computed again from the revised surveys, and they get
their own rows (no new alerts: they came live, or were not due).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.core.wellpath import minimum_curvature
from estimators.drift import BIAS_SCALE, SF_SCALE, STATE_NAMES, state_names
from estimators.uncertainty import (
    ISCWSA_MODELS,
    STANDARD_GRAVITY_MS2,
    TOOL_BASE,
    IncrementalCovariance,
    SourceTerms,
    StationAttitudes,
    hla_sigmas,
    sensor_jacobian,
    separation,
    tracker_sources,
)
from pipeline.files import VERTICAL_INC_DEG
from pipeline.runtime.context import ClearanceSettings, RunContext
from pipeline.runtime.records import (
    CLEARANCE_COLUMNS,
    ClearanceRow,
    OffsetSeparation,
    StreamBatch,
    StreamState,
    Survey,
)
from pipeline.runtime.stages.base import Stage
from transports.decode import Event, EventKind

WARNING_SF = 1.5  # ISCWSA's usual "minor risk" line: drilling on needs a plan
CRITICAL_SF = 1.0  # the ellipses of uncertainty touch: stop and plan
GENERIC_TOOL_BASE = "iscwsa-mwd-rev5"  # the model TOOL_BASE is Rev 5 without the sensor terms
# the tracker's states in mG, nT and ppm; tracker_sources takes g, nT and relative
_STATE_SCALE = np.concatenate([BIAS_SCALE, np.full(6, SF_SCALE)])
# the scale factors a soft-iron state acts like on a survey (estimators/drift/model.py: along
# the axis the stations see their sum)
_SOFT_AS_SF = {"si_axial_ppm": ("sf_Z_ppm",), "si_cross_ppm": ("sf_X_ppm", "sf_Y_ppm")}


def sensor_covariance(P: FloatArray) -> FloatArray:
    """The tracker's covariance ``(n, n)`` as the 12 sensor terms' ``(12, 12)`` that
    :func:`estimators.uncertainty.tracker_sources` takes (g, nT, relative).

    ``T P T^T`` with ``T`` the states' action on the survey: a soft-iron term scales the
    earth's field on its axes, which moves inclination and azimuth as the scale factors of
    those magnetometers do, to within the hard iron and bias over the field (a part in a
    hundred), so it joins their rows; reference offsets act on the references, not on the
    survey, and are marginalised out (their uncertainty stays in the sensor terms' through
    the correlations the stations made).
    """
    names = state_names(P.shape[0])
    T = np.zeros((len(STATE_NAMES), len(names)))
    for j, name in enumerate(names):
        for row in _SOFT_AS_SF.get(name, (name,) if name in STATE_NAMES else ()):
            k = STATE_NAMES.index(row)
            T[k, j] = _STATE_SCALE[k]
    return np.asarray(T @ P @ T.T, dtype=np.float64)


def _level(sf: float) -> int:
    """0 clear, 1 warning, 2 critical."""
    return 2 if sf < CRITICAL_SF else 1 if sf < WARNING_SF else 0


_LEVEL_NAMES = ("clear", "warning", "critical")


class _Well:
    """One stream's well so far: the last station and the covariance sums of both models."""

    def __init__(self, ctx: RunContext, cs: ClearanceSettings) -> None:
        self.settings = cs
        self.generic_name = cs.model if cs.model in ISCWSA_MODELS else GENERIC_TOOL_BASE
        self.generic = IncrementalCovariance(ISCWSA_MODELS[self.generic_name], cs.reference)
        self.tool = IncrementalCovariance(TOOL_BASE, cs.reference)
        self.tool_ok = True  # every station so far had the tracker's covariance
        self.cal = ctx.calibration
        self.gravity_g = ctx.reference.gravity_g
        self.last: tuple[float, float, float, FloatArray] | None = None  # md, inc, azi, NEV

    def add(self, s: Survey) -> ClearanceRow | None:
        """The station of ``s`` at its MD joined to the well; None if it cannot join (no MD
        known, no direction, rejected by drift tracking, or not deeper than the last)."""
        md_m, inc, azi = s.md_m, s.inc_deg, s.azi_true_deg
        if not math.isfinite(md_m):
            return None
        if math.isfinite(inc) and not math.isfinite(azi) and inc < VERTICAL_INC_DEG:
            azi = 0.0  # undefined at vertical, where it changes nothing (well_file's rule)
        if not (math.isfinite(inc) and math.isfinite(azi)) or s.drift_status == "rejected":
            return None
        if self.last is not None and md_m <= self.last[0]:
            return None
        position = self._position(md_m, inc, azi)
        self.last = (md_m, inc, azi, position)
        tvd = float(position[2])
        cov_generic = self.generic.add(md_m, inc, azi, tvd)
        extra = self._tool_terms(s)
        cov_tool = None
        if extra is not None and self.tool_ok:
            cov_tool = self.tool.add(md_m, inc, azi, tvd, extra)
        else:
            self.tool_ok = False
        inc_r, azi_r = np.radians([inc]), np.radians([azi])
        sigma_tool = None if cov_tool is None else hla_sigmas(cov_tool[None], inc_r, azi_r)[0]
        use_tool = self.settings.model == "tool" and cov_tool is not None
        cov = cov_tool if use_tool and cov_tool is not None else cov_generic
        offsets = []
        for name, path in self.settings.offsets.items():
            sep = separation(position[None], cov[None], path, self.settings.rule)
            offsets.append(
                OffsetSeparation(
                    name, float(sep.sf[0]), float(sep.offset_md_m[0]), float(sep.ctc_m[0])
                )
            )
        return ClearanceRow(
            md_m=md_m,
            position_m=position,
            iscwsa_cov_nev=cov_generic,
            iscwsa_sigma_hla_m=hla_sigmas(cov_generic[None], inc_r, azi_r)[0],
            tool_cov_nev=cov_tool,
            tool_sigma_hla_m=sigma_tool,
            model="tool" if use_tool else self.generic_name,
            offsets=tuple(offsets),
        )

    def _position(self, md_m: float, inc: float, azi: float) -> FloatArray:
        if self.last is None:
            return np.array([0.0, 0.0, md_m])  # the tie-on, vertically below the origin
        md0, inc0, azi0, p0 = self.last
        step = minimum_curvature([md0, md_m], [inc0, inc], [azi0, azi], tvd0_m=float(p0[2]))
        return np.array([p0[0] + step.north_m[1], p0[1] + step.east_m[1], step.tvd_m[1]])

    def _tool_terms(self, s: Survey) -> SourceTerms | None:
        """The tool's sensor terms at the station: the tracker's covariance through the
        station's sensor Jacobian (None without a tracker or magnetometers)."""
        ref = self.settings.reference
        if s.drift is None or not math.isfinite(s.hl_nt):
            return None
        att = StationAttitudes.of(
            inc_deg=[s.inc_deg],
            azi_mag_deg=[s.azi_deg],
            gtf_deg=[s.gtf_deg],
            gl_g=[s.gl_g],
            hl_nt=[s.hl_nt],
            dip_deg=[s.dip_deg if math.isfinite(s.dip_deg) else ref.dip_deg],
            temp_c=[s.temp_c],
        )
        jac = sensor_jacobian(att, self.cal, ref.gravity_ms2 / STANDARD_GRAVITY_MS2)
        return tracker_sources(jac, sensor_covariance(s.drift.P)[None])


class Clearance(Stage):
    """Position uncertainty and clearance per survey; see the module docstring."""

    name = "clearance"
    extra_columns: ClassVar[tuple[str, ...]] = CLEARANCE_COLUMNS

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        if ctx.clearance is None:
            raise ValueError("the clearance stage needs ctx.clearance")
        self.settings = ctx.clearance
        self.well = _Well(ctx, self.settings)
        self.latest: dict[int, Survey] = {}  # each station's last revision, for a recompute
        self.levels: dict[str, int] = {}  # the level last alerted, per offset well
        self._warned = False

    def process(self, batch: StreamBatch) -> None:
        rows: dict[tuple[int, int], ClearanceRow] = {}  # by station and revision
        for k, s in enumerate(batch.surveys):
            self.latest[s.station] = s
            if s.revision:
                continue
            row = self.well.add(s)
            if row is None:
                continue
            rows[(s.station, 0)] = row
            batch.surveys[k] = dataclasses.replace(s, clearance=row)
            batch.events += self._alerts(s, row)
        if any(s.revision for s in batch.surveys):
            rows.update(self._revised(batch))
        self._model_warning(batch)
        batch.events[:] = [_with_sf(e, rows) for e in batch.events]

    def _revised(self, batch: StreamBatch) -> dict[tuple[int, int], ClearanceRow]:
        """The well again from every station's last revision; the revised surveys' rows."""
        well = _Well(self.ctx, self.settings)
        rows = {}
        for k in sorted(self.latest):
            row = well.add(self.latest[k])
            if row is not None:
                rows[k] = row
        for k, s in enumerate(batch.surveys):
            if s.revision and s.station in rows:
                batch.surveys[k] = dataclasses.replace(s, clearance=rows[s.station])
        revised = [s for s in batch.surveys if s.revision and s.station in rows]
        return {(s.station, s.revision): rows[s.station] for s in revised}

    def _alerts(self, s: Survey, row: ClearanceRow) -> list[Event]:
        out = []
        for o in row.offsets:
            level, was = _level(o.sf), self.levels.get(o.well, 0)
            self.levels[o.well] = max(level, was) if level else 0
            if level <= was:
                continue
            name = _LEVEL_NAMES[level]
            limit = CRITICAL_SF if level == 2 else WARNING_SF
            out.append(
                Event(
                    s.time_s,
                    EventKind.ALERT,
                    f"{name.upper()}: separation factor {o.sf:.2f} to {o.well} at MD "
                    f"{row.md_m:.1f} m (station {s.station}), below {limit:g}: closest point "
                    f"MD {o.offset_md_m:.1f} m on {o.well}, {o.ctc_m:.1f} m centre to centre",
                    self.state.stream,
                    {
                        "alert": "clearance",
                        "level": name,
                        "well": o.well,
                        "station": s.station,
                        "md_m": row.md_m,
                        "sf": o.sf,
                        "offset_md_m": o.offset_md_m,
                        "ctc_m": o.ctc_m,
                        "model": row.model,
                    },
                )
            )
        return out

    def _model_warning(self, batch: StreamBatch) -> None:
        """Once: the tool's model was asked for and there is no tracker to give it."""
        if self._warned or self.settings.model != "tool" or self.well.tool_ok:
            return
        self._warned = True
        t = batch.surveys[0].time_s if batch.surveys else 0.0
        batch.events.append(
            Event(
                t,
                EventKind.WARNING,
                "--error-model tool needs drift tracking (a field reference, and not "
                f"--no-track): separation factors under {self.well.generic_name} instead",
                self.state.stream,
            )
        )


def _with_sf(e: Event, rows: dict[tuple[int, int], ClearanceRow]) -> Event:
    """A survey's line with its lowest separation factor."""
    if e.kind is not EventKind.SURVEY:
        return e
    row = rows.get((int(e.data.get("station", -1)), int(e.data.get("revision", 0))))
    c = row.closest if row is not None else None
    if c is None:
        return e
    return dataclasses.replace(e, text=f"{e.text} | SF {c.sf:.2f} to {c.well} ({c.ctc_m:.1f} m)")
