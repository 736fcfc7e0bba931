"""The well against its plan, at every survey (``--plan``): after QC, on the best estimate.

The actual path is minimum curvature through every survey of the stream so far (MD, inclination,
true azimuth), tied on to the plan at the first survey's MD (the plan's position there is the
first survey's: the well was on plan where surveying began). Each survey gets a
:class:`~pipeline.runtime.records.PlanRow`: its offsets from the closest point on the plan, the
dogleg severity from the previous survey, and the bit projected over the sensor offset at the
last course's build and turn (:mod:`estimators.core.plan_compare`). A later revision of a survey
(the RTS pass at the end of a replay) is compared again with the revised path. The survey's
terminal line gets the same numbers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from estimators.core.plan_compare import Trajectory, closest_on_plan, project_to_bit
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import PLAN_COLUMNS, PlanRow, StreamBatch, StreamState
from pipeline.runtime.stages.base import Stage
from pipeline.runtime.text import deg_text
from transports.decode import Event, EventKind


class PlanComparison(Stage):
    """Each survey against the plan; see the module docstring."""

    name = "plan"
    extra_columns: ClassVar[tuple[str, ...]] = PLAN_COLUMNS

    def __init__(self, ctx: RunContext, state: StreamState) -> None:
        super().__init__(ctx, state)
        self.history: dict[int, tuple[float, float, float]] = {}  # station: md, inc, azi true

    def process(self, batch: StreamBatch) -> None:
        plan = self.ctx.plan.plan
        if plan is None or not batch.surveys:
            return
        for s in batch.surveys:
            self.history[s.station] = (s.md_m, s.inc_deg, s.azi_true_deg)
        rows = self._rows(plan, self.history)
        for k, s in enumerate(batch.surveys):
            row = rows.get(s.station)
            if row is not None:
                batch.surveys[k] = dataclasses.replace(s, plan=row)
        batch.events[:] = [_with_plan(e, rows) for e in batch.events]

    def _rows(
        self, plan: Trajectory, history: dict[int, tuple[float, float, float]]
    ) -> dict[int, PlanRow]:
        stations = [k for k in sorted(history) if all(map(math.isfinite, history[k][::2]))]
        if not stations:
            return {}
        a = np.array([history[k] for k in stations])
        keep = np.concatenate([[True], np.diff(a[:, 0]) > 0])  # one survey per MD
        stations = [k for k, ok in zip(stations, keep, strict=True) if ok]
        well = Trajectory.from_stations(a[keep, 0], a[keep, 1], a[keep, 2])
        tie, _ = plan.at([well.md_m[0]])
        xyz = well.xyz - well.xyz[0] + tie[0]
        off = closest_on_plan(plan, xyz)
        bit = project_to_bit(well, self.ctx.depth.sensor_offset_m)
        dls = well.path.dls_deg_per_30m
        return {
            k: PlanRow(
                plan_md_m=float(off.plan_md_m[i]),
                plan_high_m=float(off.high_m[i]),
                plan_right_m=float(off.right_m[i]),
                plan_dist_m=float(off.distance_m[i]),
                dls_deg_30m=float(dls[i]) if i else math.nan,
                bit_md_m=float(bit.md_m[i]),
                bit_inc_deg=float(bit.inc_deg[i]),
                bit_azi_deg=float(bit.azi_deg[i]),
            )
            for i, k in enumerate(stations)
        }


def plan_text(p: PlanRow) -> str:
    """The plan's part of a survey line: ``plan 2.3 m high 1.1 m left (2.5 m), DLS 1.23/30m,
    bit inc 45.20 azi 44.10``."""
    high = f"{abs(p.plan_high_m):.1f} m {'high' if p.plan_high_m >= 0 else 'low'}"
    right = f"{abs(p.plan_right_m):.1f} m {'right' if p.plan_right_m >= 0 else 'left'}"
    dls = f"DLS {p.dls_deg_30m:.2f}/30m" if math.isfinite(p.dls_deg_30m) else "DLS -"
    return (
        f"plan {high} {right} ({p.plan_dist_m:.1f} m), {dls}, "
        f"bit inc {p.bit_inc_deg:.2f} azi {deg_text(p.bit_azi_deg, 2)} true"
    )


def _with_plan(e: Event, rows: dict[int, PlanRow]) -> Event:
    if e.kind is not EventKind.SURVEY:
        return e
    row = rows.get(int(e.data.get("station", -1)))
    if row is None:
        return e
    return dataclasses.replace(e, text=f"{e.text} | {plan_text(row)}")
