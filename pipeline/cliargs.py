"""The common reference and QC-tolerance flags of cli.md, and turning them into a ``Reference``
and ``Tolerances``; the offset wells and error model of a live run (read by
:func:`pipeline.wells.live_clearance`); the flags that end a live run (record, monitor); the
drift tracker's optional states and BHA changes (replay, monitor)."""

from __future__ import annotations

import argparse
import datetime as dt
import math
from collections.abc import Callable
from pathlib import Path

from estimators.core.reference import Reference, Tolerances, normal_gravity_g
from estimators.core.stations import StationCriteria
from estimators.drift.second_shot import MAX_SHOT_GAP_S
from estimators.drift.tracker import (
    DRIFT_RATE_TAU_S,
    REFERENCE_OFFSET_SIGMA,
    STEEL_BHA_SOFT_IRON_PPM,
    TrackerConfig,
)
from estimators.errors import ReferenceValueError
from pipeline.geomag import igrf_field

# --error-model's names for the models of --model (pipeline.wells.MODELS)
ERROR_MODELS = {"rev4": "iscwsa-mwd-rev4", "rev5": "iscwsa-mwd-rev5", "tool": "tool"}


def add_tolerance_args(g: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--tol-gl/--tol-hl/--tol-dip``: the QC band of every survey (defaults: ``Tolerances``)."""
    tol = Tolerances()
    g.add_argument("--tol-gl", type=float, default=tol.gl_g, metavar="G", help="G_L tolerance, g")
    g.add_argument(
        "--tol-hl", type=float, default=tol.hl_nt, metavar="NT", help="H_L tolerance, nT"
    )
    g.add_argument(
        "--tol-dip", type=float, default=tol.dip_deg, metavar="DEG", help="dip tolerance, deg"
    )


def add_live_stop_args(p: argparse.ArgumentParser) -> None:
    """``--duration``, ``--idle-timeout`` and ``--warn-idle``: when a live run stops, and how
    often it says that nothing is coming (``Runtime.run``'s ``quiet_every_s``)."""
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--idle-timeout",
        type=float,
        metavar="S",
        help="stop after S s without frames (counted from the start if none ever comes)",
    )
    p.add_argument(
        "--warn-idle",
        type=float,
        default=10.0,
        metavar="S",
        help="say 'no frames for N s' on stderr every S s without frames (default 10; 0 never)",
    )


def add_cal_arg(p: argparse.ArgumentParser) -> None:
    """``--cal CAL.json``, required: the calibration a command surveys or judges with."""
    p.add_argument(
        "--cal",
        required=True,
        type=Path,
        metavar="CAL.json",
        help="the calibration file written by pipeline calibrate",
    )


MIN_INC_HELP = "below this inclination, deg, azimuth and gravity toolface are undefined"


def add_station_args(p: argparse.ArgumentParser) -> None:
    """``--min-inc`` and ``--min-station-s``: what the runtime surveys (monitor and replay)."""
    p.add_argument("--min-inc", type=float, default=0.05, metavar="DEG", help=MIN_INC_HELP)
    p.add_argument(
        "--min-station-s",
        type=float,
        default=StationCriteria.min_duration_s,
        metavar="S",
        help="shortest static window surveyed as a station, s",
    )


def station_criteria_from_args(args: argparse.Namespace) -> StationCriteria:
    return StationCriteria(min_duration_s=args.min_station_s)


def tolerances_from_args(args: argparse.Namespace) -> Tolerances:
    return Tolerances(args.tol_gl, args.tol_hl, args.tol_dip)


def add_reference_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("references")
    g.add_argument(
        "--ref-gravity",
        default="1.0",
        metavar="G",
        help="gravity reference in g (default 1.0), or 'normal' for WGS84 normal gravity at --site",
    )
    g.add_argument("--ref-field", type=float, metavar="NT", help="total field reference, nT")
    g.add_argument("--ref-dip", type=float, metavar="DEG", help="dip reference, deg (down +)")
    g.add_argument(
        "--declination",
        type=float,
        metavar="DEG",
        help="declination, deg east + (magnetic to true azimuth)",
    )
    g.add_argument(
        "--site",
        metavar="LAT,LON[,ALT_M]",
        help="compute field, dip and declination from IGRF-14 (with --date)",
    )
    g.add_argument("--date", metavar="YYYY-MM-DD", help="date for the geomagnetic model")


def parse_site(text: str) -> tuple[float, float, float]:
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise ReferenceValueError(f"--site {text!r} is not LAT,LON[,ALT_M]") from None
    if len(parts) not in (2, 3):
        raise ReferenceValueError(f"--site {text!r} is not LAT,LON[,ALT_M]")
    return parts[0], parts[1], parts[2] if len(parts) == 3 else 0.0


def reference_from_args(args: argparse.Namespace) -> Reference:
    site, field, dip, declination, source = _site_field(args)
    gravity = _gravity(args.ref_gravity, site)
    if args.ref_field is not None:
        if not 10000 <= args.ref_field <= 70000:
            raise ReferenceValueError(
                f"--ref-field {args.ref_field} is outside the Earth's "
                "10,000-70,000 nT (units are nT)"
            )
        field = args.ref_field
        source = "explicit" if site is None else source + ", field overridden"
    if args.ref_dip is not None:
        if not -90 <= args.ref_dip <= 90:
            raise ReferenceValueError(f"--ref-dip {args.ref_dip} is not within -90..90 deg")
        dip = args.ref_dip
    if args.declination is not None:
        declination = args.declination
    return Reference(gravity, field, dip, declination, source)


def _site_field(
    args: argparse.Namespace,
) -> tuple[tuple[float, float, float] | None, float | None, float | None, float, str]:
    """``--site`` and ``--date``: the site, and IGRF's field, dip and declination there
    (``None``, ``None``, 0 without a site) with the source's words."""
    if not args.site:
        if args.date:
            raise ReferenceValueError("--date is only used with --site")
        return None, None, None, 0.0, "explicit"
    site = parse_site(args.site)
    if not args.date:
        raise ReferenceValueError("--site needs --date YYYY-MM-DD for the geomagnetic model")
    try:
        date = dt.date.fromisoformat(args.date)
    except ValueError:
        raise ReferenceValueError(f"--date {args.date!r} is not YYYY-MM-DD") from None
    field, dip, declination = igrf_field(*site, date)
    return site, field, dip, declination, f"IGRF-14 at {args.site} on {args.date}"


def _gravity(text: str, site: tuple[float, float, float] | None) -> float:
    """``--ref-gravity``: a number of g, or ``normal`` (WGS84 normal gravity at the site)."""
    if text == "normal":
        if site is None:
            raise ReferenceValueError("--ref-gravity normal needs --site")
        gravity = normal_gravity_g(site[0], site[2])
    else:
        try:
            gravity = float(text)
        except ValueError:
            raise ReferenceValueError(
                f"--ref-gravity {text!r} is not a number or 'normal'"
            ) from None
    if not 0.9 <= gravity <= 1.1:
        raise ReferenceValueError(f"--ref-gravity {gravity} g is not near 1 g (units are g)")
    return gravity


def add_offset_args(p: argparse.ArgumentParser) -> None:
    """``--offsets`` and ``--error-model`` of a live run (monitor, replay)."""
    p.add_argument(
        "--offsets",
        nargs="+",
        default=[],
        metavar="WELL.csv|WELL.xml",
        help="offset wells (well files: md_m, inc_deg, azi_deg true, the tie-on n_m, e_m, "
        "tvd_m on the first row, in the frame whose origin is above this well's first survey; "
        "or WITSML 2.1 Trajectories, true north, tied on at that origin): "
        "the separation factor to each after every survey, alerts below 1.5 and 1.0",
    )
    p.add_argument(
        "--error-model",
        choices=tuple(ERROR_MODELS),
        metavar="{rev4,rev5,tool}",
        help="the position uncertainty after every survey and the separation factors under "
        "ISCWSA MWD Rev 4, Rev 5 (default with --offsets) or the tool's own (Rev 5 with drift "
        "tracking's sensor errors)",
    )


__all__ = [
    "ERROR_MODELS",
    "MIN_INC_HELP",
    "add_cal_arg",
    "add_depth_args",
    "add_drift_args",
    "add_live_stop_args",
    "add_offset_args",
    "add_reference_args",
    "add_station_args",
    "add_tolerance_args",
    "parse_bha_change",
    "reference_from_args",
    "station_criteria_from_args",
    "tolerances_from_args",
    "tracker_config_from_args",
]


def add_depth_args(p: argparse.ArgumentParser, *, sim: bool = False) -> None:
    """The rig's depth in and surveys out (cli.md, rig.md): ``--depth``, ``--sensor-offset-m``,
    how to read the feed, ``--wits-out``."""
    g = p.add_argument_group("the rig: depth in, surveys out (WITS Level 0)")
    g.add_argument(
        "--depth",
        metavar="SRC",
        help="the rig's depth feed: a WITS Level 0 recording file, wits:tcp:HOST:PORT (client "
        "of the rig's WITS server) or wits:serial:DEVICE[:BAUD]"
        + ("; default for sim: the simulated rig's, over TCP on 127.0.0.1" if sim else "")
        + "; without one, MDs are the course-length estimate (md_source 'estimated')",
    )
    g.add_argument(
        "--sensor-offset-m",
        type=float,
        metavar="M",
        help="distance from the bit back to the directional sensors: survey MD = bit depth at "
        "the station's mid-time - M (default 0" + ("; sim: the scenario's" if sim else "") + ")",
    )
    g.add_argument(
        "--wits-utc-offset",
        type=float,
        default=0.0,
        metavar="H",
        help="the WITS feed's dates and times are local time, UTC+H (default 0: UTC)",
    )
    g.add_argument(
        "--wits-units",
        choices=("m", "ft"),
        default="m",
        help="the WITS feed's depth unit (default m)",
    )
    g.add_argument(
        "--wits-out",
        metavar="DEST",
        help="send each accepted survey to the rig as WITS record 07: tcp:HOST:PORT or "
        "serial:DEVICE[:BAUD]",
    )


def _positive_s(what: str) -> Callable[[str], float]:
    """An argparse ``type``: one time in seconds, > 0 and finite."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"a positive time in seconds, not {text!r}")
        return value

    return parse


def _floats(n: int, what: str) -> Callable[[str], tuple[float, ...]]:
    """An argparse ``type``: ``n`` comma-separated numbers, each > 0."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) != n or not all(v > 0 for v in values):
            raise argparse.ArgumentTypeError(f"{what}: {n} positive numbers, not {text!r}")
        return values

    return parse


def parse_bha_change(text: str) -> tuple[float, str]:
    """``--bha-change``'s value: ``5400s`` (tool time, s) or ``720m`` (measured depth, m)."""
    unit = text[-1:]
    try:
        at = float(text[:-1])
    except ValueError:
        at = math.nan
    if unit not in ("s", "m") or not math.isfinite(at):
        raise argparse.ArgumentTypeError(
            f"a tool time in s (5400s) or a measured depth in m (720m), not {text!r}"
        )
    return at, unit


def add_drift_args(p: argparse.ArgumentParser) -> None:
    """The drift tracker's optional states and the BHA changes a run is told of (replay,
    monitor, doctor): ``--soft-iron[-ppm]``, ``--reference-offsets``/``--reference-offset-sigma``,
    ``--bha-change``, ``--drift-rates``, ``--second-shots``."""
    soft, ref = STEEL_BHA_SOFT_IRON_PPM, REFERENCE_OFFSET_SIGMA
    g = p.add_argument_group("drift tracking: drillstring interference, references, BHA changes")
    g.add_argument(
        "--soft-iron",
        action="store_true",
        help="track the drillstring's soft iron (two more states, si_axial_ppm and "
        "si_cross_ppm: the induced field along and across the tool axis, ppm of the earth's "
        "field, constant while a BHA is in the hole) with a typical steel BHA's prior "
        f"({soft[0]:g} and {soft[1]:g} ppm 1 sigma), and the BHA's hard iron (ISCWSA's AMIL, "
        "220 nT axial) in the magnetometer biases' prior",
    )
    g.add_argument(
        "--soft-iron-ppm",
        type=_floats(2, "--soft-iron-ppm"),
        metavar="AXIAL,CROSS",
        help="--soft-iron with this 1-sigma prior, ppm of the earth's field (e.g. 2000,400 for "
        "a string with more non-magnetic collar)",
    )
    g.add_argument(
        "--reference-offsets",
        action="store_true",
        help="track constant offsets of the references over the run (three more states, "
        "ref_g_mg, ref_field_nt, ref_dip_deg: a geomagnetic model's error at the site), 1 sigma "
        f"{ref[0]:g} mG, {ref[1]:g} nT, {ref[2]:g} deg (half the field QC bands)",
    )
    g.add_argument(
        "--reference-offset-sigma",
        type=_floats(3, "--reference-offset-sigma"),
        metavar="G_MG,F_NT,DIP_DEG",
        help="--reference-offsets with this 1 sigma: gravity mG, total field nT, dip deg",
    )
    g.add_argument(
        "--bha-change",
        action="append",
        default=[],
        type=parse_bha_change,
        metavar="Ts|MDm",
        help="a BHA change (a trip for a new BHA) at tool time T s (since the run's first "
        "message, as the survey CSV's time_s: 5400s) or measured depth MD m (720m): the first "
        "station after it is the new BHA's; the tracker resets the soft iron to its prior and "
        "opens the magnetometer biases by a BHA's hard iron there, and leaves out the rotating "
        "stretch that holds the trip; repeatable (replay and doctor: default, the changes the "
        "recorded run was told of)",
    )
    g.add_argument(
        "--drift-rates",
        nargs="?",
        type=_positive_s("--drift-rates"),
        const=DRIFT_RATE_TAU_S,
        metavar="TAU_S",
        help="drift as smooth rates (each bias and scale factor moves along a rate of its own, "
        "a first-order Gauss-Markov process of correlation time TAU_S seconds, default "
        f"{DRIFT_RATE_TAU_S:g} s) in place of the random walk: over hours it walks at the "
        "sheets' rate, between stations it moves smoothly (default: the random walk)",
    )
    g.add_argument(
        "--second-shots",
        action="store_true",
        help=f"take a station that follows the last one within {MAX_SHOT_GAP_S:g} s with no "
        "pumping between as a second shot at its depth (the tool turned on bottom): the tracker "
        "learns the cross-axial biases from the two shots' agreement on the attitude (monitor: "
        "implied by the simulated tool's --second-shot)",
    )


def tracker_config_from_args(args: argparse.Namespace) -> TrackerConfig:
    """The drift tracker's knobs of :func:`add_drift_args` (none given: the default 12 states)."""
    soft = args.soft_iron_ppm or (STEEL_BHA_SOFT_IRON_PPM if args.soft_iron else None)
    ref = args.reference_offset_sigma or (
        REFERENCE_OFFSET_SIGMA if args.reference_offsets else None
    )
    return TrackerConfig(
        soft_iron_prior_ppm=soft, reference_offset_sigma=ref, drift_rate_tau_s=args.drift_rates
    )
