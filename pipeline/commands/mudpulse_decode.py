"""`pipeline mudpulse-decode`: the surface decoder, standpipe pressure to frames on Zenoh.

Reads pressure from a file (``.npz`` as ``pipeline simulate --outputs mudpulse`` writes it, or a
``time_s,pressure_psi`` CSV), from the built-in simulated tool (``sim``), or leading-edge times
(``--pulses``). Publishes raw pressure blocks at ``mwd/<rig>/<tool>/pressure`` and every decoded
frame, valid or not, at ``mwd/<rig>/<tool>/frames/<type>`` (mudpulse.md), and/or writes the
frames as JSON lines.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from estimators.errors import InputError
from pipeline.files.outputs import PendingFile, refuse_overwrite
from pipeline.messages import info, warn
from pipeline.progress import ProgressLine, progress_line
from pipeline.sim.args import add_scenario_args, scenario_from_args
from transports.base import RawFrame
from transports.mudpulse.frames import frame_json
from transports.mudpulse.pressurefile import PressureRecord, load_pressure, load_pulse_times
from transports.mudpulse.timing import decode_pulse_times

if TYPE_CHECKING:
    from transports.mudpulse.surface_decoder import MudpulseDecoder
    from transports.zenoh.transport import ZenohTransport

NO_VALID_FRAME = 1  # the input was read, but nothing in it decoded with a good CRC
COMMAND = "mudpulse-decode"

# The simulator, the pressure decoder (scipy.ndimage) and Zenoh are imported on the paths that
# use them, not for the parser.

BAD_INPUT = 2
SIM_STATIONS = 10  # the simulated tool's stations here (a short run), not the scenario's 48


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "mudpulse-decode",
        help="decode mud-pulse standpipe pressure into frames and publish them on Zenoh",
        description="The surface decoder: pressure (or pulse times) in, mud-pulse frames out, "
        "CRC checked, published on Zenoh at the keys of mudpulse.md. Exit 0 some frame valid, "
        "1 no frame valid, 2 bad input.",
    )
    p.add_argument(
        "source",
        help="sim, PRESSURE.npz, PRESSURE.csv, or (with --pulses) a file of leading-edge times",
    )
    p.add_argument("--pulses", action="store_true", help="SOURCE holds leading-edge times, s")
    z = p.add_argument_group("zenoh")
    z.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    z.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="where a peer or router listens (repeatable; default: 127.0.0.1 only, "
        "tcp/127.0.0.1:7447 for a router)",
    )
    z.add_argument(
        "--mode",
        choices=("client", "peer", "router"),
        default="client",
        help="the Zenoh session's mode (client: through a router)",
    )
    z.add_argument("--rig", default="rig1", help="rig name in the keys (mwd/RIG/TOOL/...)")
    z.add_argument("--tool", help="tool name in the keys (default: the record's, else tool1)")
    z.add_argument("--no-pressure", action="store_true", help="do not publish raw pressure")
    z.add_argument(
        "--linger-s",
        type=float,
        default=0.5,
        help="keep the session open this long after the last frame",
    )
    o = p.add_argument_group("pacing and output")
    o.add_argument("--block-s", type=float, default=1.0, help="pressure block length, s")
    o.add_argument(
        "--speed",
        type=float,
        default=0.0,
        help="replay at this multiple of real time (0: as fast as possible)",
    )
    o.add_argument("--frames", type=Path, metavar="OUT.jsonl", help="write the frames here")
    o.add_argument("--json", action="store_true", help="print the frames on stdout")
    o.add_argument("--quiet", action="store_true", help="no summary line, no progress line")
    add_scenario_args(p.add_argument_group("sim source (the simulated tool's flags)"))
    p.set_defaults(stations=SIM_STATIONS)
    return p


def _record(args: argparse.Namespace) -> PressureRecord:
    if args.source == "sim":
        from pipeline.sim import simulate_run  # noqa: PLC0415
        from pipeline.sim.mudpulse import simulate_mudpulse  # noqa: PLC0415

        run = simulate_run(scenario_from_args(args))
        mp = simulate_mudpulse(run)
        return PressureRecord(mp.t_start_s, mp.rate_hz, mp.pressure_psi, str(run.tool.serial))
    return load_pressure(args.source)


class _Out:
    """Where frames go: Zenoh, a JSON-lines file, stdout."""

    def __init__(self, args: argparse.Namespace, tool: str) -> None:
        self.stream = f"{args.rig}/{tool}"
        self.zenoh: ZenohTransport | None = None
        if args.connect or args.listen:
            from transports.zenoh.transport import ZenohTransport  # noqa: PLC0415

            self.zenoh = ZenohTransport(
                args.connect, listen=args.listen, mode=args.mode, subscribe=False
            )
            self.zenoh.open()
        self.files: list[IO[str]] = []
        self.frames_file: PendingFile | None = None  # renamed into place when closed
        if args.frames:
            args.frames.parent.mkdir(parents=True, exist_ok=True)
            self.frames_file = PendingFile(args.frames)
            assert self.frames_file.file is not None
            self.files.append(self.frames_file.file)
        if args.json:
            self.files.append(sys.stdout)
        self.counts: Counter[str] = Counter()

    def pressure(self, t0: float, rate: float, block: np.ndarray) -> None:
        if self.zenoh is not None:
            from transports.zenoh.transport import PRESSURE_CHANNEL, pressure_block  # noqa: PLC0415

            data = pressure_block(t0, rate, block)
            self.zenoh.send(RawFrame(t0, PRESSURE_CHANNEL, data, stream=self.stream))

    def frames(self, frames: list[dict[str, Any]]) -> None:
        for f in frames:
            data = frame_json(f)
            self.counts[f["error"] or "valid"] += 1
            if self.zenoh is not None:
                channel = f"mudpulse/{f['type']}"
                self.zenoh.send(RawFrame(f["time_s"], channel, data, stream=self.stream))
            for fh in self.files:
                fh.write(data.decode() + "\n")

    def close(self, linger_s: float, failed: bool) -> None:
        """Files closed (the frames file renamed into place, or left out if ``failed``), then
        the session."""
        sys.stdout.flush()
        if self.frames_file is not None:
            if failed:
                self.frames_file.discard()
            else:
                self.frames_file.commit()
        if self.zenoh is not None:
            time.sleep(max(0.0, linger_s))  # let the last samples leave before the link closes
            self.zenoh.close()


def run(args: argparse.Namespace) -> int:
    if not args.block_s > 0:
        raise InputError(f"--block-s {args.block_s} must be positive")
    source = None if args.source == "sim" and not args.pulses else args.source
    refuse_overwrite([("SOURCE", source)], [("--frames", args.frames)])
    if args.pulses:
        times = load_pulse_times(args.source)
        out = _Out(args, args.tool or "tool1")
        failed = True
        try:
            out.frames(decode_pulse_times(times))
            failed = False
        finally:
            out.close(args.linger_s, failed)
        return _summary(args, out, f"{times.size} pulse times")
    with progress_line(f"pipeline {COMMAND}", quiet=args.quiet) as line:
        if line is not None:
            line.show("simulating the tool" if args.source == "sim" else f"reading {args.source}")
        rec = _record(args)
        out = _Out(args, args.tool or rec.tool or "tool1")
        dec = _decode(args, rec, out, line)
    dur = rec.pressure_psi.size / rec.rate_hz
    return _summary(
        args, out, f"{dur:.0f} s of pressure at {rec.rate_hz:g} Hz, {dec.n_pulses} pulses"
    )


def _decode(
    args: argparse.Namespace, rec: PressureRecord, out: _Out, line: ProgressLine | None
) -> MudpulseDecoder:
    """The pressure through the decoder block by block (paced by ``--speed``), each block's
    frames out as they come; the progress line told once a block."""
    from transports.mudpulse.surface_decoder import MudpulseDecoder  # noqa: PLC0415

    dec = MudpulseDecoder(rec.rate_hz, rec.t_start_s)
    n = max(1, round(args.block_s * rec.rate_hz))
    wall0 = time.monotonic()
    failed = True
    try:
        for i0 in range(0, rec.pressure_psi.size, n):
            block = rec.pressure_psi[i0 : i0 + n]
            t0 = rec.t_start_s + i0 / rec.rate_hz
            if args.speed > 0:
                ahead = (i0 + block.size) / rec.rate_hz / args.speed - (time.monotonic() - wall0)
                time.sleep(max(0.0, ahead))
            if not args.no_pressure:
                out.pressure(t0, rec.rate_hz, block)
            out.frames(dec.push(block))
            if line is not None and line.due():
                line.show(_decoding_text(i0 + block.size, rec, out.counts))
        out.frames(dec.flush())
        failed = False
    except KeyboardInterrupt:
        failed = False  # a clean stop: the frames decoded so far are the file
    finally:
        out.close(args.linger_s, failed)
    return dec


def _decoding_text(done: int, rec: PressureRecord, counts: Counter[str]) -> str:
    """``42% of 3600 s of pressure decoded, 17 frames (16 valid)``."""
    pct = 100 * done / max(1, rec.pressure_psi.size)
    total_s = rec.pressure_psi.size / rec.rate_hz
    frames = f"{sum(counts.values())} frames ({counts['valid']} valid)"
    return f"{pct:.0f}% of {total_s:.0f} s of pressure decoded, {frames}"


def _summary(args: argparse.Namespace, out: _Out, what: str) -> int:
    """The run's one line, and its exit code: ``NO_VALID_FRAME`` when no frame was valid."""
    c = out.counts
    total = sum(c.values())
    bad = ", ".join(f"{k} {v}" for k, v in sorted(c.items()) if k != "valid") or "none"
    where = f"; published on {', '.join(args.connect + args.listen)}" if out.zenoh else ""
    line = f"{what}: {total} frames, {c['valid']} valid, invalid: {bad}{where}"
    if not c["valid"]:
        warn(COMMAND, f"no valid frame: {line}")
        return NO_VALID_FRAME
    info(COMMAND, line, args.quiet)
    return 0
