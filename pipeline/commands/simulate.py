"""`pipeline simulate`: the built-in simulated tool, a downhole run or a calibration stand."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from estimators.errors import InputError
from pipeline.files.bench_csv import write_columns
from pipeline.files.calibration_file import save_calibration
from pipeline.files.outputs import replacing_path
from pipeline.messages import info
from pipeline.sim import Scenario, simulate_run, simulate_stand
from pipeline.sim.args import add_scenario_args, floats, scenario_from_args
from pipeline.sim.can_outputs import send_run
from pipeline.sim.outputs import DEFAULT_OUTPUTS, WRITERS, write_outputs
from pipeline.sim.run import scenario_reference
from pipeline.sim.stand import random_attitudes, stand_grid
from pipeline.sim.tool import draw_tool

BAD_INPUT = 2


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "simulate",
        help="simulate a tool: a downhole run, or a calibration stand",
        description="Simulate an MWD tool with known truth. A run writes station averages "
        "(bench CSV), truth.json and the true and nominal calibrations.",
    )
    p.add_argument("-o", "--out", required=True, type=Path, metavar="DIR", help="output folder")
    p.add_argument(
        "--kind",
        choices=("run", "stand"),
        default="run",
        help="a run in a well (telemetry) or a calibration stand session (bench CSV)",
    )
    p.add_argument("--quiet", action="store_true", help="no summary lines on stderr")
    add_scenario_args(p.add_argument_group("the simulated tool (the stand: --seed, --serial)"))
    r = p.add_argument_group("run")
    r.add_argument(
        "--outputs",
        default=",".join(DEFAULT_OUTPUTS),
        help=f"comma-separated, of: {', '.join(sorted(WRITERS))}",
    )
    r.add_argument(
        "--send",
        metavar="SRC",
        help="also play the run's CAN frames onto a live bus, e.g. can:slcan:/dev/pts/3 or "
        "can:virtual:bench",
    )
    r.add_argument(
        "--speed",
        type=float,
        default=0.0,
        metavar="X",
        help="with --send: X times real time (default 0: as fast as the bus takes them)",
    )
    s = p.add_argument_group("stand")
    s.add_argument("--tilts", default="0,45,90,135", help="stand tilts, deg")
    s.add_argument("--rolls", type=int, default=12, help="roll positions per tilt (count)")
    s.add_argument("--temps", default="25,36,47,58,69,80", help="temperatures, degC")
    s.add_argument("--heading", type=float, default=30.0, help="stand heading (magnetic), deg")
    s.add_argument(
        "--noise-g",
        type=float,
        default=20e-6,
        metavar="G",
        help="white noise on each accelerometer reading, g (1 sigma; default %(default)g)",
    )
    s.add_argument(
        "--noise-nt",
        type=float,
        default=3.0,
        metavar="NT",
        help="white noise on each magnetometer reading, nT (1 sigma; default %(default)g)",
    )
    s.add_argument(
        "--random",
        type=int,
        metavar="N",
        help="N random attitudes (uniform over the sphere, any heading) instead of the grid: "
        "an independent validation set",
    )
    s.add_argument(
        "--temp-range",
        default="24,81",
        metavar="LO,HI",
        help="temperature range of --random, degC",
    )
    s.add_argument(
        "--noise-seed",
        type=int,
        metavar="N",
        help="seed of the stand's reading noise (default --seed): give a validation set its own",
    )
    s.add_argument(
        "--offset",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="shift a true coefficient, e.g. B_A=0.005 (a 5 mG bias shift); repeatable",
    )
    return p


def run(args: argparse.Namespace) -> int:
    if args.kind == "stand":
        return _stand(args)
    outputs = tuple(o.strip() for o in args.outputs.split(",") if o.strip())
    unknown = [o for o in outputs if o not in WRITERS]
    if unknown:
        raise InputError(f"unknown output {unknown[0]!r}; choose from {', '.join(sorted(WRITERS))}")
    result = simulate_run(scenario_from_args(args))
    written = write_outputs(result, args.out, outputs)
    info(
        "simulate",
        f"{len(result.samples)} samples, {len(result.stations)} stations, "
        f"{result.samples.t_s[-1]:.0f} s; wrote " + ", ".join(str(w) for w in written),
        args.quiet,
    )
    if args.send:
        sent = send_run(result, args.send, args.speed)
        info("simulate", f"sent {sent} frames on {args.send}", args.quiet)
    return 0


def parse_offsets(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = out.get(name.strip(), 0.0) + float(value)
        except ValueError:
            raise InputError(f"--offset {item!r} is not NAME=VALUE") from None
        if not sep:
            raise InputError(f"--offset {item!r} is not NAME=VALUE")
    return out


def _stand(args: argparse.Namespace) -> int:
    tool = draw_tool(args.seed, args.serial).with_offsets(parse_offsets(args.offset))
    ref = scenario_reference(Scenario(seed=args.seed))
    if args.random is not None:
        lo_hi = floats(args.temp_range, "--temp-range")
        if len(lo_hi) != 2 or args.random < 1:
            raise InputError("--random N needs N >= 1 and --temp-range LO,HI")
        positions = random_attitudes(args.random, args.seed, (lo_hi[0], lo_hi[1]))
    else:
        positions = stand_grid(
            floats(args.tilts, "--tilts"),
            args.rolls,
            floats(args.temps, "--temps"),
            args.heading,
        )
    noise_seed = args.seed if args.noise_seed is None else args.noise_seed
    rows = simulate_stand(tool, positions, ref, args.noise_g, args.noise_nt, noise_seed)
    args.out.mkdir(parents=True, exist_ok=True)
    with replacing_path(args.out / "bench.csv") as tmp:
        write_columns(tmp, rows.columns())
    save_calibration(tool.calibration(), args.out / "cal_true.json")
    info(
        "simulate",
        f"{len(rows)} stand rows; wrote {args.out / 'bench.csv'} and "
        f"{args.out / 'cal_true.json'} (reference {ref.field_nt:.0f} nT, "
        f"dip {ref.dip_deg:.2f} deg)",
        args.quiet,
    )
    return 0
