"""The simulated tool's command-line flags, shared by ``pipeline simulate`` and ``monitor``."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import cast

from estimators.errors import InputError
from pipeline.sim.interference import TYPICAL_STEEL_BHA, BhaSpec
from pipeline.sim.scenario import FAULT_KINDS, FaultKind, FaultSpec, ImpactSpec, Scenario


def add_scenario_args(group: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """The flags :func:`scenario_from_args` reads, on a parser or an argument group."""
    group.add_argument(
        "--seed",
        type=int,
        default=Scenario.seed,
        metavar="N",
        help="seed of the tool's coefficients, path and noise (integer; default %(default)s)",
    )
    group.add_argument(
        "--serial",
        type=int,
        default=Scenario.serial,
        metavar="N",
        help="the tool's serial number (integer; default %(default)s)",
    )
    group.add_argument(
        "--stations",
        type=int,
        default=Scenario.n_stations,
        metavar="N",
        help="number of survey stations (count; default %(default)s)",
    )
    group.add_argument(
        "--station-s",
        type=float,
        default=Scenario.station_s,
        metavar="S",
        help="static dwell at each station, s (default %(default)g)",
    )
    group.add_argument(
        "--drill-s",
        type=float,
        default=Scenario.drill_s,
        metavar="S",
        help="drilling stretch between stations, s (default %(default)g)",
    )
    group.add_argument(
        "--impact-after",
        type=int,
        action="append",
        default=[],
        metavar="K",
        help="a jar impact in the drilling stretch after station K (station index, from 0; "
        "repeatable)",
    )
    group.add_argument(
        "--impact-peak",
        type=float,
        default=ImpactSpec.peak_g,
        metavar="G",
        help="peak of each jar impact, g (default %(default)g)",
    )
    group.add_argument(
        "--fault",
        metavar="SENSOR:KIND[:SIZE]",
        help=f"damage from the first impact on: KIND one of {', '.join(FAULT_KINDS)}; "
        "SIZE in g or nT (bias_jump), relative (scale_change), x noise (noisy), "
        "deg (misalignment)",
    )
    group.add_argument(
        "--no-drift", action="store_true", help="hold every coefficient constant (no drift)"
    )
    group.add_argument(
        "--bha",
        action="append",
        default=[],
        metavar="K:HARD_NT:SOFT_AXIAL[:SOFT_CROSS]",
        help="drillstring interference of a BHA run from station K on (station index, from 0; "
        "repeat for a BHA change, which replaces it from its station on): HARD_NT the hard-iron "
        "field along the tool axis, nT (or X,Y,Z in the tool frame, nT), SOFT_AXIAL the induced "
        "field along the axis per unit of the earth's axial field (dimensionless: 0.005 is "
        "0.5 %%), SOFT_CROSS the same across the axis (default 0); K:typical for a typical "
        f"steel BHA ({TYPICAL_STEEL_BHA.hard_nt[2]:g} nT, {TYPICAL_STEEL_BHA.soft_axial:g}, "
        f"{TYPICAL_STEEL_BHA.soft_cross:g})",
    )
    group.add_argument(
        "--second-shot",
        type=float,
        metavar="DEG",
        help="a second survey at each station below DEG inclination (deg): the tool turned on "
        f"bottom, pumps off, by about {Scenario.second_shot_turn_deg:g} deg over "
        f"{Scenario.turn_s:g} s and surveyed again at the same depth (default: none)",
    )
    group.add_argument(
        "--second-shot-turn",
        type=float,
        default=Scenario.second_shot_turn_deg,
        metavar="DEG",
        help="the turn between the two shots, deg (default %(default)g)",
    )
    # One choice, two spellings: scripts written when the sheets' rate was an option keep
    # their --sheet-drift.
    rate = group.add_mutually_exclusive_group()
    rate.add_argument(
        "--sheet-drift",
        dest="run_end_drift",
        action="store_false",
        default=False,
        help="drift at the sensor sheets' rate, the default run's, whatever the run's length "
        "(the default)",
    )
    rate.add_argument(
        "--run-end-drift",
        dest="run_end_drift",
        action="store_true",
        default=False,
        help="every run ends with the default run's drift whatever its length, so a short run "
        "drifts fast: a stress test for the drift tracker",
    )


def floats(text: str, flag: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"{flag} {text!r} is not a comma-separated list of numbers") from None


def parse_fault(text: str) -> FaultSpec:
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise InputError(f"--fault {text!r} is not SENSOR:KIND[:SIZE]")
    size = 0.0
    if len(parts) == 3:
        try:
            size = float(parts[2])
        except ValueError:
            raise InputError(f"--fault size {parts[2]!r} is not a number") from None
    return FaultSpec(parts[0].upper(), cast(FaultKind, parts[1]), size)


def parse_bha(text: str) -> BhaSpec:
    """``K:HARD_NT:SOFT_AXIAL[:SOFT_CROSS]`` or ``K:typical`` (``--bha``)."""
    parts = text.split(":")
    try:
        station = int(parts[0])
    except ValueError:
        raise InputError(f"--bha {text!r}: station {parts[0]!r} is not an integer") from None
    if len(parts) == 2 and parts[1].strip().lower() == "typical":
        return replace(TYPICAL_STEEL_BHA, from_station=station)
    if len(parts) not in (3, 4):
        raise InputError(f"--bha {text!r} is not K:HARD_NT:SOFT_AXIAL[:SOFT_CROSS] or K:typical")
    hard = floats(parts[1], "--bha hard iron")
    if len(hard) == 1:
        hard = [0.0, 0.0, hard[0]]
    if len(hard) != 3:
        raise InputError(f"--bha {text!r}: hard iron is one number (axial) or X,Y,Z, nT")
    soft = floats(",".join(parts[2:]), "--bha soft iron")
    if len(soft) != len(parts) - 2:
        raise InputError(f"--bha {text!r}: the soft-iron terms are numbers")
    return BhaSpec(station, (hard[0], hard[1], hard[2]), soft[0], soft[1] if len(soft) > 1 else 0.0)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario of the simulated tool's flags (``simulate`` and ``monitor`` share them)."""
    sc = Scenario(
        seed=args.seed,
        serial=args.serial,
        n_stations=args.stations,
        station_s=args.station_s,
        drill_s=args.drill_s,
        impacts=tuple(ImpactSpec(k, peak_g=args.impact_peak) for k in args.impact_after),
        fault=parse_fault(args.fault) if args.fault else None,
        bha=tuple(sorted((parse_bha(b) for b in args.bha), key=lambda b: b.from_station)),
        second_shot_below_deg=args.second_shot,
        second_shot_turn_deg=args.second_shot_turn,
    )
    if args.no_drift:
        return sc.without_drift()
    return sc if args.run_end_drift else sc.at_default_drift_rate()
