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
``/drift/nis/{value,gate}``             NIS per station and the gate
``/events/log``                         stations, surveys, rejections, QC failures, shocks,
                                        warnings, alerts (``TextLog``)
``/events/marks/<kind>``                the same events as markers on a time axis
``/status``                             the last survey and the tool's state (``TextDocument``)
``/well/uncertainty/{iscwsa,tool}``     with ``--offsets``: every station's ellipsoid, both models
``/clearance/sf``                       with ``--offsets``: SF to each offset, 1.5 and 1.0 lines
======================================  ==========================================================

The well frame is north, east, down (true north; metres) from the first station. Times:
timeline ``time``, seconds since the recording's first message, and ``clock``, the source's
clock.
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

APPLICATION_ID = "mwd_monitor"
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
DRIFT_TITLES = {
    "accel_bias": "Accel bias drift, mG (A red, B green, C blue; +-1 sigma)",
    "mag_bias": "Mag bias drift, nT (X orange, Y purple, Z cyan; +-1 sigma)",
    "accel_sf": "Accel scale-factor drift, ppm (A, B, C; +-1 sigma)",
    "mag_sf": "Mag scale-factor drift, ppm (X, Y, Z; +-1 sigma)",
}
NIS = "/drift/nis"
EVENTS_LOG = "/events/log"
MARKS = "/events/marks"
MARK_KINDS = ("station", "qc_fail", "rejected", "shock", "warning", "alert")
STATUS = "/status"
UNCERTAINTY = "/well/uncertainty"
SF = "/clearance/sf"
MD_TIMELINE = "md"  # whole metres: the separation factors against measured depth


def drift_path(group: str, part: str = "value") -> str:
    """``/drift/<group>/value`` (one series per sensor of the group, ``DRIFT_GROUPS`` order)
    or ``.../band`` (+1 sigma of each, then -1 sigma of each)."""
    return f"/drift/{group}/{part}"


def _whole_run() -> rrb.TimeAxis:
    """Every plot shows the run from its start to the time cursor (the latest data, live)."""
    so_far = rr.encodings.TimeRange(
        start=rr.encodings.TimeRangeBoundary.absolute(seconds=0.0),
        end=rr.encodings.TimeRangeBoundary.cursor_relative(seconds=0.0),
    )
    return rrb.TimeAxis(view_range=so_far)


def _series(origin: str, name: str, legend: bool = False) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        origin=origin,
        name=name,
        axis_x=_whole_run(),
        plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop, visible=legend),
    )


def blueprint() -> rrb.Blueprint:
    """The layout: the well and the tool on the left with the status and the events, the
    driller's plots on the right, drift tracking on a tab of its own."""
    surveys = rrb.Grid(
        _series(INC, "Inclination, deg"),
        _series(AZI, "Azimuth (magnetic), deg"),
        _series(TOOLFACE, "Toolface, deg"),
        _series(GL, "G_L - g, mG (QC band)"),
        _series(HL, "H_L - F, nT (QC band)"),
        _series(DIP, "Dip - reference, deg (QC band)"),
        _series(TEMP, "Temperature, degC"),
        _series(SHOCK, "Shock peak, g"),
        _series(MARKS, "Events", legend=True),
        grid_columns=3,
        name="Surveys and QC",
    )
    drift = rrb.Grid(
        *(_series(f"/drift/{g}", DRIFT_TITLES[g]) for g in DRIFT_GROUPS),
        _series(NIS, "NIS per station and gate", legend=True),
        grid_columns=3,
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
                text_log_columns=[
                    rrb.encodings.TextLogColumn("EntityPath", visible=False),
                    rrb.encodings.TextLogColumn("LogLevel"),
                    rrb.encodings.TextLogColumn("Body"),
                ]
            ),
        ),
        row_shares=[5, 2, 3],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            left, rrb.Tabs(surveys, drift, clearance, active_tab=0), column_shares=[2, 3]
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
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
    return out
