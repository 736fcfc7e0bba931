"""`pipeline monitor`: the live run, the view a directional driller watches.

Telemetry in (the built-in simulated tool, a CAN bus, or every tool on a Zenoh router), the
whole chain per tool (decoding, stations, bench survey, drift tracking, QC, shock detection),
everything recorded to MCAP (raw frames first), and rerun: a ``.rrd`` file per tool, the native
viewer (``--spawn``) or the web viewer on 127.0.0.1 (``--serve``). Without an output flag the
``.rrd`` and the ``.mcap`` (and the surveys as CSV) go into a timestamped folder under
``runs/``. Ctrl-C stops cleanly: files flushed and closed, summary printed, exit 0.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from estimators.errors import InputError
from pipeline.cliargs import (
    add_depth_args,
    add_drift_args,
    add_live_stop_args,
    add_offset_args,
    add_reference_args,
    add_station_args,
    add_tolerance_args,
    reference_from_args,
    station_criteria_from_args,
    tolerances_from_args,
    tracker_config_from_args,
)
from pipeline.files.calibration_file import save_calibration
from pipeline.files.outputs import STDOUT, refuse_overwrite, write_text
from pipeline.messages import info, warn
from pipeline.sim.args import add_scenario_args

# The runtime (scipy, filterpy), rerun and the transports are imported by the functions that run
# the monitor, not for its parser: `pipeline monitor --help` starts in a fraction of a second.
if TYPE_CHECKING:
    from estimators.drift.tracker import TrackerConfig
    from pipeline.runtime import (
        McapSink,
        RunContext,
        Runtime,
        WellDepth,
    )
    from pipeline.runtime.records import RunSummary
    from pipeline.runtime.sinks.base import RawTap, Sink
    from pipeline.runtime.sinks.latency import LatencyProbe
    from pipeline.runtime.sinks.rerun_log import RerunSink, RerunTarget
    from pipeline.runtime.sinks.rerun_viewer import ViewerServer
    from pipeline.runtime.sinks.status import MonitorTerminal
    from pipeline.runtime.stages.base import StageFactory
    from pipeline.runtime.tool_chains import CalibrationBook
    from pipeline.sim import RigServer, RunTruth, Scenario
    from transports.base import Transport

BAD_INPUT = 2
SOURCE_FAILED = 1  # the source failed while running (an adapter unplugged): the files are whole
COMMAND = "monitor"
DEFAULT_SPEED = 300.0  # the default five-hour simulated run in about a minute


def monitor_stages(
    track: bool,
    clearance: bool = False,
    plan: bool = False,
    tracker: TrackerConfig | None = None,
    second_shots: bool = False,
) -> list[StageFactory]:
    """Each tool's chain: stations, the doctor's impact alerts, bench survey, drift tracking
    (``track``; ``tracker``: the run's ``ctx.drift.tracker`` where it has optional states;
    ``second_shots``: its ``ctx.drift.second_shots``, the pairs' columns), QC,
    the well plan (``plan``: ``--plan``), position uncertainty and clearance (``clearance``:
    ``--offsets``, ``--error-model``), live view.

    The one place the monitor's processing is listed. The alerts go right after station
    detection, so a sensor judged failed holds the drift tracker before it learns from the
    station (:mod:`pipeline.runtime.stages.alerts`); any stage that raises ``Event`` s of kind
    ``EventKind.ALERT`` is shown by the rerun sink and the terminal, in the log and as markers.
    """
    from pipeline.runtime.stages.base import insert_after  # noqa: PLC0415
    from pipeline.runtime.stages.chains import (  # noqa: PLC0415
        tracking_stages,
        with_alerts,
        with_clearance,
        with_plan,
    )
    from pipeline.runtime.stages.live_attitude import LiveAttitude  # noqa: PLC0415

    stages = with_alerts(tracking_stages(track, tracker, second_shots))
    if plan:
        stages = with_plan(stages)
    if clearance:
        stages = with_clearance(stages)
    last = "plan" if plan else "clearance" if clearance else "qc"  # qc, clearance, plan
    return insert_after(stages, last, LiveAttitude)


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "monitor",
        help="live run: telemetry in, surveys, drift tracking, QC and alerts out, in rerun",
        description="Monitor a live run: telemetry in (the built-in simulated tool by default, "
        "a CAN bus, or every tool on a Zenoh router), stations surveyed with each tool's "
        "calibration, drift tracked, QC'd, shocks and alerts raised; everything recorded to "
        "MCAP and shown in rerun. Without --rrd/--spawn a .rrd and an .mcap are "
        "saved in a timestamped folder. Ctrl-C stops cleanly (exit 0); a source that fails "
        "while running (an adapter unplugged) ends the run with the files whole, exit 1.",
    )
    p.add_argument(
        "--source",
        default="sim",
        metavar="SRC",
        help="sim (the built-in simulated tool, default), can:INTERFACE:CHANNEL, "
        "zenoh:ENDPOINT (every tool under mwd/**)",
    )
    p.add_argument(
        "--key",
        metavar="KEYEXPR",
        help="with a zenoh source, the tools to follow: a Zenoh key expression over the keys "
        "mwd/<rig>/<tool>/... (default mwd/**, every tool; e.g. 'mwd/rig-0*/**', the rigs "
        "whose names start with rig-0)",
    )
    p.add_argument(
        "--cal",
        action="append",
        type=Path,
        default=[],
        metavar="CAL.json|DIR",
        help="calibration (repeatable), or a folder of them: each tool gets the one whose "
        "'serial' is its serial; default for sim: the simulated tool's true bench calibration",
    )
    p.add_argument("--record", type=Path, metavar="OUT.mcap", help="the MCAP recording")
    view = p.add_mutually_exclusive_group()
    view.add_argument(
        "--rrd",
        type=Path,
        metavar="OUT.rrd",
        help="rerun recording to this file (one tool; with several, OUT-<tool>.rrd each)",
    )
    view.add_argument("--spawn", action="store_true", help="show it in the native rerun viewer")
    view.add_argument(
        "--serve",
        action="store_true",
        help="serve the web viewer on 127.0.0.1 (URL printed); the run is kept in DIR/run.rrd "
        "as well, compacted at the end",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="folder for what no other flag places (default runs/monitor-YYYYMMDD-HHMMSS)",
    )
    p.add_argument("--surveys", metavar="OUT.csv", help="survey rows (default DIR/surveys.csv)")
    p.add_argument(
        "--witsml",
        type=Path,
        metavar="OUT.xml",
        help="the run's surveys as a WITSML 2.1 Trajectory (rig.md), written at the end",
    )
    p.add_argument(
        "--plan",
        type=Path,
        metavar="FILE",
        help="the well plan (CSV md_m,inc_deg,azi_deg or a WITSML 2.1 Trajectory): distance "
        "to it, dogleg severity and the projection to the bit at each survey",
    )
    p.add_argument(
        "--grpc-port", type=int, default=9876, metavar="PORT", help="--serve: rerun's gRPC port"
    )
    p.add_argument(
        "--web-port", type=int, default=9090, metavar="PORT", help="--serve: the web viewer's port"
    )
    add_live_stop_args(p)
    p.add_argument("--quiet", action="store_true", help="no live lines, only the summary")
    p.add_argument("--no-track", action="store_true", help="bench calibration only")
    add_station_args(p)
    add_tolerance_args(p)
    add_drift_args(p)
    add_offset_args(p)
    p.add_argument(
        "--md-start",
        type=float,
        metavar="M",
        help="measured depth of the first station, m (default 0; sim: the scenario's)",
    )
    p.add_argument(
        "--course-m",
        type=float,
        metavar="M",
        help="measured depth between stations, m: one stand (default 30; sim: the scenario's)",
    )
    p.add_argument(
        "--view-rate",
        type=float,
        default=2.0,
        metavar="HZ",
        help="live values shown per second of tool time, Hz (raw samples reduced to it)",
    )
    s = p.add_argument_group("the simulated tool (--source sim)")
    s.add_argument(
        "--speed",
        type=float,
        default=DEFAULT_SPEED,
        metavar="X",
        help=f"X times real time (default {DEFAULT_SPEED:g}; 1 real time, 0 as fast as it goes)",
    )
    add_scenario_args(s)
    add_depth_args(p, sim=True)
    add_reference_args(p)
    return p


# --- the source ------------------------------------------------------------------------------
def _no_reference_flags(args: argparse.Namespace) -> bool:
    return all(
        getattr(args, k) is None for k in ("site", "date", "ref_field", "ref_dip", "declination")
    )


def _check_live(spec: str) -> None:
    if spec.partition(":")[0] not in ("can", "zenoh", "memory"):
        if Path(spec).exists():
            raise InputError(f"{spec!r} is a recording: `pipeline replay` takes recordings")
        raise InputError(f"--source {spec!r}: sim, can:INTERFACE:CHANNEL or zenoh:ENDPOINT")


def _keyed(args: argparse.Namespace) -> str:
    """The source spec with ``--key`` as its key expression (``zenoh:ENDPOINT@KEYEXPR``)."""
    if args.key is None:
        return str(args.source)
    if not args.source.startswith("zenoh:") or "@" in args.source:
        raise InputError(f"--key {args.key!r} is for a zenoh:ENDPOINT source, not {args.source}")
    return f"{args.source}@{args.key}"


# --- outputs -----------------------------------------------------------------------------------
class _Outputs:
    """Where everything goes: flags first, the run's folder for the rest.

    Only named here; ``make_folders`` makes the folders once no output was found to be an input.
    The MCAP recording and the survey CSV are written in place as the run goes (a kill -9 loses
    at most 2 s of the recording); ``summary.json`` and the simulated tool's ``cal_true.json``
    and ``truth.json`` are renamed into place whole (:mod:`pipeline.files.outputs`).
    """

    def __init__(self, args: argparse.Namespace, multi_tool: bool) -> None:
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        self.folder = args.out or Path("runs") / f"monitor-{stamp}"
        self.multi_tool = multi_tool
        self.record = args.record or self.folder / "run.mcap"
        self.surveys = args.surveys or str(self.folder / "surveys.csv")
        self.summary = self.folder / "summary.json"
        self.rrd: Path | None = None
        if not args.spawn:  # a served run is kept too, compacted at the end
            self.rrd = args.rrd or self.folder / "run.rrd"

    def named(self, truth: bool) -> list[tuple[str, Path | str | None]]:
        """Every output with the flag that places it (``truth``: the simulated tool's files)."""
        out: list[tuple[str, Path | str | None]] = [
            ("--record", self.record),
            ("--surveys", self.surveys),
            ("--rrd", self.rrd),
            ("--out", self.summary),
        ]
        if truth:
            out += [("--out", self.folder / "cal_true.json"), ("--out", self.folder / "truth.json")]
        return out

    def make_folders(self) -> None:
        for path in (self.record, Path(self.surveys), self.rrd, self.summary):
            if path is not None and str(path) != STDOUT:
                path.parent.mkdir(parents=True, exist_ok=True)

    def rrd_for(self, stream: str) -> Path:
        from pipeline.runtime.sinks.rerun_log import slug  # noqa: PLC0415

        assert self.rrd is not None
        if not self.multi_tool:
            return self.rrd
        return self.rrd.with_name(f"{self.rrd.stem}-{slug(stream)}{self.rrd.suffix or '.rrd'}")


def _signals(stop: threading.Event) -> dict[int, Any]:
    """Ctrl-C (and SIGTERM) ask the run to stop; a second Ctrl-C interrupts at once."""
    old: dict[int, Any] = {}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, on_signal)
    return old


@dataclass
class MonitorPipeline:
    """The monitor's runtime and the sinks a caller may want to read after the run."""

    runtime: Runtime
    latency: LatencyProbe
    terminal: MonitorTerminal
    mcap: McapSink
    rerun: RerunSink | None


def build_pipeline(
    ctx: RunContext,
    book: CalibrationBook,
    track: bool,
    *,
    record: Path,
    surveys: str | None,
    rerun: RerunTarget | None,
    wall_clock_stamps: bool,
    terminal: MonitorTerminal | None = None,
) -> MonitorPipeline:
    """Everything a monitor runs, in order: the MCAP recorder first as raw tap, then per tool
    the chain of :func:`monitor_stages`, then the sinks (MCAP derived channels, survey CSV,
    rerun, terminal: a ``MonitorTerminal()`` unless given) and, last, the latency probe (so
    "logged" means after all of them); the clearance stage where ``ctx.clearance`` is set."""
    from pipeline.runtime import McapSink, Runtime, SurveyCsvSink  # noqa: PLC0415
    from pipeline.runtime.sinks.latency import LatencyProbe  # noqa: PLC0415
    from pipeline.runtime.sinks.rerun_log import RerunSink  # noqa: PLC0415
    from pipeline.runtime.sinks.status import MonitorTerminal  # noqa: PLC0415
    from pipeline.runtime.tool_chains import ToolChains  # noqa: PLC0415

    mcap = McapSink(record, flush_interval_s=2.0)
    for where, cal in book.entries if book.single is None else []:
        mcap.recorder.add_metadata(
            f"mwd.calibration.{cal.serial}",
            {"json": json.dumps(cal.to_mapping(), sort_keys=True), "file": where},
        )
    rerun_sink = RerunSink(rerun) if rerun is not None else None
    terminal = terminal or MonitorTerminal()
    latency = LatencyProbe(wall_clock_stamps=wall_clock_stamps)
    sinks: list[Sink] = [mcap]
    if surveys is not None:
        sinks.append(SurveyCsvSink(surveys))
    sinks += [s for s in (rerun_sink, terminal, latency) if s is not None]
    taps: list[RawTap] = [mcap, terminal, latency]
    chain = monitor_stages(
        track,
        ctx.clearance is not None,
        ctx.plan.plan is not None,
        ctx.drift.tracker,
        ctx.drift.second_shots,
    )
    runtime = Runtime(ctx, stages=[ToolChains(book, chain)], sinks=sinks, taps=taps)
    return MonitorPipeline(runtime, latency, terminal, mcap, rerun_sink)


# --- the command -------------------------------------------------------------------------------
@dataclass
class _Live:
    """What the run reads from: the source (with the rig's depth feed beside it), each tool's
    calibration, the measured depths, the surveys out to the rig and, for the simulated tool,
    what it really did and its rig's WITS server."""

    source: Transport
    book: CalibrationBook
    depth: WellDepth
    rig_sinks: list[Sink]
    scenario: Scenario | None = None
    truth: RunTruth | None = None
    rig: RigServer | None = None


def run(args: argparse.Namespace) -> int:
    from pipeline.files.well_plan import read_plan  # noqa: PLC0415
    from pipeline.runtime import (  # noqa: PLC0415
        BhaChange,
        ClearanceSettings,
        DriftSettings,
        LiveViewSettings,
        PlanSettings,
        RunContext,
    )
    from pipeline.wells import live_clearance  # noqa: PLC0415

    scenario = _scenario(args)
    ref = reference_from_args(args)
    clearance = live_clearance(args, ref)  # bad offset files stop the run before it starts
    plan = read_plan(args.plan) if args.plan is not None else None
    live = _open(args, scenario)
    if not ref.has_field:
        warn(
            COMMAND,
            "no field reference (--ref-field and --ref-dip, or --site and --date): "
            "H_L and dip not checked, drift not tracked",
        )
    out = _Outputs(args, multi_tool=args.source.startswith("zenoh"))
    refuse_overwrite(
        [
            *(("--cal", where) for where, _ in live.book.entries if args.cal),
            ("--depth", args.depth),
            ("--plan", args.plan),
            *(("--offsets", w) for w in args.offsets or ()),
        ],
        [*out.named(truth=live.truth is not None), ("--witsml", args.witsml)],
    )
    out.make_folders()
    if live.truth is not None:
        _save_truth(live.truth, out.folder)
    ctx = RunContext(
        calibration=live.book.single,
        reference=ref,
        tolerances=tolerances_from_args(args),
        min_inc_deg=args.min_inc,
        station_criteria=station_criteria_from_args(args),
        source=args.source,
        command="pipeline monitor",
        live=True,
        live_view=LiveViewSettings(dt_s=1.0 / args.view_rate),
        drift=DriftSettings(
            tracker_config_from_args(args),
            bha_changes=tuple(BhaChange(at, unit) for at, unit in args.bha_change),
            # the simulated tool's second shots are taken as such by the tracker
            second_shots=args.second_shots or args.second_shot is not None,
        ),
        depth=live.depth,
        plan=PlanSettings(plan, str(args.plan or "")),
    )
    if clearance is not None:
        ctx.clearance = ClearanceSettings(
            clearance.offsets, clearance.model_name, clearance.reference
        )
    try:
        return _monitor(args, live, ctx, out, scenario)
    finally:
        if live.rig is not None:
            live.rig.close()


def _monitor(
    args: argparse.Namespace,
    live: _Live,
    ctx: RunContext,
    out: _Outputs,
    scenario: Scenario | None,
) -> int:
    from pipeline.runtime.sinks.rerun_log import RerunTarget  # noqa: PLC0415
    from pipeline.runtime.sinks.status import MonitorTerminal  # noqa: PLC0415

    viewer, url = _viewer(args, out.folder)
    pipe = build_pipeline(
        ctx,
        live.book,
        ctx.reference.has_field and not args.no_track,
        record=out.record,
        surveys=out.surveys,
        rerun=RerunTarget(
            rrd=out.rrd_for if out.rrd is not None else None,
            url=url,
            run_id=f"monitor-{dt.datetime.now():%Y%m%d-%H%M%S}",
        ),
        wall_clock_stamps=scenario is None,
        terminal=MonitorTerminal(quiet=args.quiet),
    )
    pipe.runtime.sinks[1:1] = live.rig_sinks  # after the recording, before the views
    if args.witsml is not None:  # written at the end, before the summary lines
        from pipeline.runtime.sinks.witsml_out import WitsmlSink  # noqa: PLC0415

        pipe.runtime.sinks.insert(-2, WitsmlSink(args.witsml))
    summary, stopped = _run_until_stopped(args, pipe.runtime, live, viewer)
    assert pipe.rerun is not None
    _summary(args, summary, pipe.latency, out, pipe.rerun, stopped)
    _summary_json(args, summary, pipe, out, stopped)
    if summary.source_error is not None:
        print(f"pipeline {COMMAND}: error: {summary.source_error}", file=sys.stderr)
        return SOURCE_FAILED
    return 0


def _scenario(args: argparse.Namespace) -> Scenario | None:
    """The simulated tool's scenario (``--source sim``), with its site and date as the
    references' unless the references are given; None for a live source."""
    from pipeline.sim.args import scenario_from_args  # noqa: PLC0415

    if not args.view_rate > 0:
        raise InputError(f"--view-rate {args.view_rate} must be positive")
    if args.source.startswith("sim:"):
        raise InputError("--source sim takes its settings from flags (--stations, --speed ...)")
    if args.source != "sim":
        return None
    scenario = scenario_from_args(args)
    if _no_reference_flags(args):
        args.site = f"{scenario.site_lat_deg},{scenario.site_lon_deg}"
        args.date = scenario.date
    return scenario


def _open(args: argparse.Namespace, scenario: Scenario | None) -> _Live:
    """The source and the calibrations (the simulated tool's own unless ``--cal``)."""
    from pipeline.runtime import WellDepth, open_live, open_rig  # noqa: PLC0415
    from pipeline.runtime.tool_chains import CalibrationBook  # noqa: PLC0415
    from pipeline.sim import RigServer, plan_run  # noqa: PLC0415
    from pipeline.sim.live import SimulatedSource  # noqa: PLC0415

    spec = _keyed(args)
    if scenario is None:
        _check_live(args.source)
        if not args.cal:
            raise InputError(f"--cal CAL.json (or a folder of them) is needed for {args.source}")
    book = CalibrationBook.load(args.cal) if args.cal else None
    if scenario is None:
        assert book is not None
        depth = WellDepth.from_flags(
            args, md_start_m=args.md_start or 0.0, course_m=args.course_m or 30.0
        )
        source, rig_sinks = open_rig(open_live(spec), depth, args.wits_out, COMMAND)
        return _Live(source, book, depth, rig_sinks)
    plan = plan_run(scenario)  # its frames made as it plays: memory flat in the run's length
    truth = plan.truth
    if book is None:
        book = CalibrationBook(
            [("the simulated tool's true bench calibration", truth.tool.calibration())]
        )
    sim = SimulatedSource(plan, args.speed)
    # the simulated tool comes with its rig: its WITS depth feed served on 127.0.0.1, the
    # monitor its client, unless --depth names another feed
    rig = RigServer(truth, sim) if args.depth is None else None
    if rig is not None:
        args.depth = rig.spec
    depth = WellDepth.from_flags(
        args,
        md_start_m=scenario.md_start_m if args.md_start is None else args.md_start,
        course_m=scenario.stand_m if args.course_m is None else args.course_m,
        sensor_offset_m=scenario.sensor_offset_m,
    )
    try:
        source, rig_sinks = open_rig(sim, depth, args.wits_out, COMMAND, clock=sim.clock_s)
    except BaseException:
        if rig is not None:
            rig.close()
        raise
    return _Live(source, book, depth, rig_sinks, scenario, truth, rig)


def _save_truth(truth: RunTruth, folder: Path) -> None:
    """The simulated tool's true calibration and what it really did, to score the run against."""
    save_calibration(truth.tool.calibration(), folder / "cal_true.json")
    write_text(folder / "truth.json", json.dumps(truth.truth_mapping(), indent=1) + "\n")


def _viewer(args: argparse.Namespace, folder: Path) -> tuple[ViewerServer | None, str | None]:
    """The web viewer's server (``--serve``, started) or the native viewer (``--spawn``), and
    the gRPC URL the recordings go to (None: to files)."""
    from pipeline.runtime.sinks.rerun_viewer import ViewerServer, spawn_viewer  # noqa: PLC0415

    if args.serve:
        viewer = ViewerServer(args.grpc_port, args.web_port, folder / "rerun-server.log")
        viewer.start()
        return viewer, viewer.grpc_url
    if args.spawn:
        return None, spawn_viewer(args.grpc_port)
    return None, None


def _run_until_stopped(
    args: argparse.Namespace, runtime: Runtime, live: _Live, viewer: ViewerServer | None
) -> tuple[RunSummary, bool]:
    """The run, until its source ends, ``--duration``, ``--idle-timeout`` or Ctrl-C; with
    ``--serve`` the viewer then serves until Ctrl-C. Returns the summary, and whether stopped."""
    stop = threading.Event()
    old = _signals(stop)
    try:
        scenario = live.scenario
        where = (
            f"the simulated tool (serial {scenario.serial}, {scenario.n_stations} stations, "
            f"{_speed(args.speed)})"
            if scenario is not None
            else args.source
        )
        info(COMMAND, f"listening on {where}", args.quiet and not viewer)
        if viewer is not None:
            info(COMMAND, f"web viewer: {viewer.web_url}")
        with live.source:  # the runtime leaves start-up out of the collector's passes
            summary = runtime.run(
                live.source,
                stop,
                max_frames=65536,
                poll_s=0.1,
                idle_timeout_s=args.idle_timeout,
                duration_s=args.duration,
                on_quiet=lambda s: warn(COMMAND, f"no frames for {s:g} s"),
                quiet_every_s=args.warn_idle,
            )
        if viewer is not None and not stop.is_set():
            info(COMMAND, f"the run has ended; still serving {viewer.web_url} (Ctrl-C to stop)")
            while not stop.wait(0.5):
                pass
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if viewer is not None:
            viewer.stop()
    return summary, stop.is_set()


def _speed(speed: float) -> str:
    if speed <= 0:
        return "as fast as it goes"
    return "real time" if speed == 1 else f"{speed:g}x real time"


def _summary(
    args: argparse.Namespace,
    summary: RunSummary,
    latency: LatencyProbe,
    out: _Outputs,
    rerun_sink: RerunSink,
    stopped: bool,
) -> None:
    from pipeline.runtime.summary_text import count_text  # noqa: PLC0415
    from transports.decode import EventKind  # noqa: PLC0415

    for e in summary.events:
        if e.kind in (EventKind.WARNING, EventKind.ALERT) and args.quiet:
            warn(COMMAND, f"{e.stream + ': ' if e.stream else ''}{e.text}")
    counts = count_text(summary)
    if counts:
        warn(COMMAND, f"{args.source}: {counts}")
    surveys = list(summary.surveys.values())
    for stream, state in sorted(summary.streams.items()):
        mine = [s for s in surveys if s.stream == stream]
        fails = sum(bool(s.qc and s.qc != "pass") for s in mine)
        rejected = sum(s.drift_status == "rejected" for s in mine)
        cal = state.calibration_source or "-"
        info(
            COMMAND,
            f"{stream or 'tool'}: {len(mine)} surveys ({fails} fail QC, {rejected} rejected), "
            f"{state.counters.get('samples', 0)} samples; calibration {cal}",
        )
    why = "stopped" if stopped else "end of input"
    if summary.source_error is not None:
        why = "source failed"
    lat = latency.text()
    info(
        COMMAND,
        f"{why}: {len(summary.streams)} tool(s), {summary.frames} frames, {len(surveys)} surveys "
        f"in {summary.wall_s:.1f} s" + (f"; latency {lat}" if lat else ""),
    )
    wrote = [str(p) for p in rerun_sink.files.values()]
    wrote += [str(out.record), str(out.surveys), str(out.summary)]
    info(COMMAND, "wrote " + ", ".join(wrote))


def _summary_json(
    args: argparse.Namespace,
    summary: RunSummary,
    pipe: MonitorPipeline,
    out: _Outputs,
    stopped: bool,
) -> None:
    """``DIR/summary.json``: the run's totals per tool, latency, files (for scripts)."""
    surveys = list(summary.surveys.values())
    latency = pipe.latency
    files = pipe.rerun.files if pipe.rerun is not None else {}
    streams: dict[str, Any] = {}
    for stream, state in sorted(summary.streams.items()):
        mine = [s for s in surveys if s.stream == stream]
        seen = pipe.terminal.tools.get(stream)
        streams[stream] = {
            "serial": state.tool.serial if state.tool is not None else None,
            "calibration": state.calibration_source,
            "frames": seen.frames if seen is not None else None,
            "surveys": len(mine),
            "qc_fail": sum(bool(s.qc and s.qc != "pass") for s in mine),
            "rejected": sum(s.drift_status == "rejected" for s in mine),
            "counters": dict(sorted(state.counters.items())),
            "latency_ms": {"survey": latency.percentiles("survey", stream)},
            "rrd": str(files[stream]) if stream in files else None,
        }
    doc = {
        "format": "mwd-monitor-summary/1",
        "source": args.source,
        "stopped": stopped,
        "wall_s": summary.wall_s,
        "frames": summary.frames,
        "surveys": len(surveys),
        "latency_ms": {k: latency.percentiles(k) for k in ("survey", "batch")},
        "streams": streams,
        "files": {"mcap": str(out.record), "surveys": str(out.surveys)},
    }
    write_text(out.summary, json.dumps(doc, indent=1) + "\n")
