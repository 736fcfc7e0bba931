"""The simulated tool's command-line flags, shared by ``pipeline simulate`` and ``monitor``."""

from __future__ import annotations

import argparse
from typing import cast

from estimators.errors import InputError
from pipeline.sim.scenario import FaultKind, FaultSpec, ImpactSpec, Scenario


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
    )
    return sc.without_drift() if args.no_drift else sc
