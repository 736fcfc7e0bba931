"""What a monitor's rerun recording holds, and the layout it opens with (one per tool).

Every tool (stream) is a recording of its own under application id ``mwd_monitor``, with this
entity tree (the same in every recording, so one blueprint fits all of them):

======================================  ==========================================================
``/well/path``                          minimum-curvature path, one segment per course, coloured
                                        by the QC of the station it ends at (``LineStrips3D``)
``/well/stations``                      the stations, labelled, coloured by QC (``Points3D``)
``/well/tool``                          the tool's attitude and position (``Transform3D``), with
                                        ``body`` (``Cylinders3D``) and ``toolface``, the scribe
                                        line that turns with toolface (``Arrows3D``)
``/well/axes``                          north, east and down (``Arrows3D``)
``/attitude/{inc,azi,toolface}/...``    ``live`` (raw samples, reduced), ``survey`` (the best
                                        estimate and the bench-only value: two series)
``/qc/{gl,hl,dip}/...``                 G_L, H_L, dip minus their references (``value``: best
                                        estimate and bench only) and the tolerance band
                                        (``band``: +tol and -tol)
``/sensors/{temp,shock}/...``           temperature; shock peaks and the shock-event level
``/drift/<group>/{value,band}``         each tracked state (the group's three sensors, three
                                        series) and its 1-sigma band (``band``: +1 sigma of each,
                                        then -1 sigma of each)
``/drift/{soft_iron,ref_offset}/...``   the same for the tracker's optional states, where it
                                        has them (``--soft-iron``: axial and cross-axial, ppm;
                                        ``--reference-offsets``: gravity mG, field nT, dip deg)
``/drift/nis/{value,gate}``             NIS per station and the gate
``/events/log``                         stations, surveys, rejections, QC failures, shocks,
                                        warnings, alerts (``TextLog``)
``/events/marks/<kind>``                the same events as markers on a time axis
``/status``                             the last survey and the tool's state (``TextDocument``)
``/well/uncertainty/{iscwsa,tool}``     with ``--offsets``: every station's ellipsoid, both models
``/clearance/sf``                       with ``--offsets``: SF to each offset, 1.5 and 1.0 lines
``/directional/plan_view/...``          north (up) against east, m: ``plan`` (``LineStrips2D``)
                                        and ``well`` (``LineStrips2D``: the actual path and its
                                        projection to the bit; ``Points2D``: the stations
                                        coloured by QC, then the bit, labelled)
``/directional/section/...``            the same in the vertical section: TVD (down) against the
                                        displacement along the plan's azimuth (without a plan,
                                        the well's closure azimuth), m
``/directional/to_plan``                high (+) / low, right (+) / left and 3D distance to the
                                        plan, m (three series)
``/directional/dls``                    dogleg severity from the previous survey, deg/30 m
======================================  ==========================================================

The well frame is north, east, down (true north; metres) from the first station (the 2D views:
true vertical depth, tied on to the plan at the first survey's MD where there is a plan).
Timelines: ``md``, the sensor's measured depth in whole metres (every survey at its own; live
rows at the last survey's: the tool sends no depth between surveys), the one the viewer opens
on, so the survey plots are against MD; ``time``, seconds since the recording's first message;
``clock``, the source's clock.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

APPLICATION_ID = "mwd_monitor"
MD = "md"
TIMELINE = "time"
CLOCK = "clock"

WELL = "/well"
PATH = "/well/path"
STATIONS = "/well/stations"
TOOL = "/well/tool"
TOOL_BODY = "/well/tool/body"
TOOL_FACE = "/well/tool/toolface"
AXES = "/well/axes"

INC = "/attitude/inc"
AZI = "/attitude/azi"
TOOLFACE = "/attitude/toolface"
GL = "/qc/gl"
HL = "/qc/hl"
DIP = "/qc/dip"
TEMP = "/sensors/temp"
SHOCK = "/sensors/shock"
DRIFT_GROUPS = {
    "accel_bias": ("A", "B", "C"),
    "mag_bias": ("X", "Y", "Z"),
    "accel_sf": ("A", "B", "C"),
    "mag_sf": ("X", "Y", "Z"),
}
DRIFT_TITLES = {  # short enough for half the plots' width (the bands: +-1 sigma)
    "accel_bias": "Accel bias, mG: A red, B green, C blue",
    "mag_bias": "Mag bias, nT: X orange, Y purple, Z cyan",
    "accel_sf": "Accel SF, ppm: A red, B green, C blue",
    "mag_sf": "Mag SF, ppm: X orange, Y purple, Z cyan",
}
# the tracker's optional states, a plot a group where the run has them: the series' names
OPTIONAL_DRIFT_GROUPS = {
    "soft_iron": ("axial", "cross"),
    "ref_offset": ("gravity, mG", "total field, nT", "dip, deg"),
}
OPTIONAL_DRIFT_TITLES = {
    "soft_iron": "Soft iron, ppm of the earth's field: axial, cross",
    "ref_offset": "Reference offsets: gravity mG, field nT, dip deg",
}
NIS = "/drift/nis"
EVENTS_LOG = "/events/log"
MARKS = "/events/marks"
MARK_KINDS = ("station", "qc_fail", "rejected", "shock", "warning", "alert")
STATUS = "/status"
UNCERTAINTY = "/well/uncertainty"
SF = "/clearance/sf"
DIRECTIONAL = "/directional"
PLAN_VIEW = "/directional/plan_view"
SECTION = "/directional/section"
TO_PLAN = "/directional/to_plan"
DLS = "/directional/dls"


def drift_path(group: str, part: str = "value") -> str:
    """``/drift/<group>/value`` (one series per sensor of the group, ``DRIFT_GROUPS`` order)
    or ``.../band`` (+1 sigma of each, then -1 sigma of each)."""
    return f"/drift/{group}/{part}"


def _whole_run() -> rrb.TimeAxis:
    """Every plot shows the run from its start to the time cursor (the latest data, live), on
    whichever timeline the viewer is on."""
    so_far = rr.encodings.TimeRange(
        start=rr.encodings.TimeRangeBoundary.infinite(),
        end=rr.encodings.TimeRangeBoundary.cursor_relative(),
    )
    return rrb.TimeAxis(view_range=so_far)


def _series(origin: str, name: str, legend: bool = False) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        origin=origin,
        name=name,
        axis_x=_whole_run(),
        plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop, visible=legend),
    )


def section_title(plan_azimuth_deg: float | None) -> str:
    """The vertical section's title: which azimuth it is along (true north)."""
    if plan_azimuth_deg is None:
        return "Section along closure azi (true), m"
    return f"Section along plan azi {plan_azimuth_deg:.1f} true, m"


def directional(plan_azimuth_deg: float | None = None) -> rrb.Grid:
    """The directional driller's tab: where the well is against the plan, in plan view and in
    the vertical section, and the distance to the plan and the dogleg severity against MD."""
    return rrb.Grid(
        rrb.Spatial2DView(origin=PLAN_VIEW, name="Plan view: N up, E right (true), m"),
        rrb.Spatial2DView(origin=SECTION, name=section_title(plan_azimuth_deg)),
        _series(TO_PLAN, "To plan vs MD, m (high, right, 3D)", legend=True),
        _series(DLS, "Dogleg severity vs MD, deg/30 m"),
        grid_columns=2,
        name="Directional",
    )


def blueprint(
    plan_azimuth_deg: float | None = None, drift_groups: Sequence[str] = ()
) -> rrb.Blueprint:
    """The layout: the well and the tool on the left with the status and the events, the
    driller's plots against MD on the right, the directional view (plan view, section) and
    drift tracking on tabs of their own. ``plan_azimuth_deg``: the vertical section's
    direction where there is a plan (the plan's closure azimuth, deg true); ``drift_groups``:
    the tracker's optional states it has (``OPTIONAL_DRIFT_GROUPS``), a plot each."""
    surveys = rrb.Grid(
        _series(INC, "Inclination vs MD, deg", legend=True),
        _series(AZI, "Azimuth vs MD, deg true", legend=True),
        _series(TOOLFACE, "Gravity toolface vs MD, deg", legend=True),
        _series(GL, "G_L - g, mG (QC band)", legend=True),
        _series(HL, "H_L - F, nT (QC band)", legend=True),
        _series(DIP, "Dip - reference, deg (QC band)", legend=True),
        _series(TEMP, "Temperature, degC"),
        _series(SHOCK, "Shock peak, g"),
        _series(MARKS, "Events", legend=True),
        grid_columns=3,
        name="Surveys and QC",
    )
    drift = rrb.Grid(
        *(_series(f"/drift/{g}", DRIFT_TITLES[g]) for g in DRIFT_GROUPS),
        *(_series(f"/drift/{g}", OPTIONAL_DRIFT_TITLES[g], legend=True) for g in drift_groups),
        _series(NIS, "NIS per station and gate", legend=True),
        grid_columns=2,
        name="Drift tracking",
    )
    clearance = rrb.TimeSeriesView(
        origin=SF,
        name="Separation factor to each offset (timeline md: against MD), 1.5 and 1.0",
        plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop, visible=True),
    )
    left = rrb.Vertical(
        rrb.Spatial3DView(origin=WELL, name="Attitude and well path (N, E, down)"),
        rrb.TextDocumentView(origin=STATUS, name="Status"),
        rrb.TextLogView(
            origin=EVENTS_LOG,
            name="Events",
            columns=rrb.TextLogColumns(
                # no timeline column: too narrow for its values; the lines say when and where
                timeline_columns=[
                    rrb.encodings.TimelineColumn(name, visible=False)
                    for name in (MD, TIMELINE, CLOCK)
                ],
                text_log_columns=[
                    rrb.encodings.TextLogColumn("EntityPath", visible=False),
                    rrb.encodings.TextLogColumn("LogLevel"),
                    rrb.encodings.TextLogColumn("Body"),
                ],
            ),
        ),
        row_shares=[4, 3, 3],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            left,
            rrb.Tabs(surveys, directional(plan_azimuth_deg), drift, clearance, active_tab=0),
            column_shares=[2, 3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        # on MD, following: the viewer opens at the live edge and stays there
        rrb.TimePanel(state="collapsed", timeline=MD, play_state="following"),
    )


def expected_entities() -> list[str]:
    """Every entity the blueprint's views show (what a test looks for in a recording)."""
    out = [PATH, STATIONS, TOOL, TOOL_BODY, TOOL_FACE, AXES]
    out += [f"{INC}/{p}" for p in ("live", "survey")]
    out += [f"{AZI}/{p}" for p in ("live", "survey")]
    out += [f"{TOOLFACE}/{p}" for p in ("live", "survey")]
    for q in (GL, HL, DIP):
        out += [f"{q}/{p}" for p in ("value", "band")]
    out += [f"{TEMP}/live", f"{TEMP}/station", f"{SHOCK}/peak", f"{SHOCK}/limit"]
    for g in DRIFT_GROUPS:
        out += [drift_path(g, p) for p in ("value", "band")]
    out += [f"{NIS}/value", f"{NIS}/gate", EVENTS_LOG, f"{MARKS}/station", STATUS]
    for view in (PLAN_VIEW, SECTION):
        out.append(f"{view}/well")
    out += [DLS]
    return out
