"""`pipeline recover`: save what an MCAP recording holds when it was never closed or was cut."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pipeline.files.outputs import refuse_overwrite, replacing_path
from pipeline.messages import info, warn
from transports.errors import RecordingError

BAD_INPUT = 2
COMMAND = "recover"


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "recover",
        help="save what a truncated MCAP recording holds as a clean file",
        description="Read an MCAP recording front to back (a crash or a cut leaves it without "
        "its index), keep every whole record, including those of a cut last chunk, and write "
        "them as a clean, indexed MCAP file that every MCAP tool opens.",
    )
    p.add_argument("recording", type=Path, metavar="IN.mcap")
    p.add_argument("-o", "--out", required=True, type=Path, metavar="OUT.mcap")
    p.add_argument("--quiet", action="store_true")
    return p


def run(args: argparse.Namespace) -> int:
    from transports.mcap.source import recover, status_text  # noqa: PLC0415 - the MCAP libraries

    refuse_overwrite([("IN.mcap", args.recording)], [("-o", args.out)])
    if not args.recording.is_file():
        raise RecordingError("no such file", where=str(args.recording))
    with replacing_path(args.out) as tmp:
        status = recover(args.recording, tmp)
    for problem in status.damaged + status.problems:
        warn(COMMAND, f"{args.recording}: {problem}")
    if status.complete and not status.damaged:
        info(
            COMMAND,
            f"{args.recording} was whole: {status.messages} messages copied to {args.out}",
            args.quiet,
        )
        return 0
    if not status.complete:
        warn(COMMAND, status_text(status, str(args.recording)))
    info(COMMAND, f"saved {status.messages} messages to {args.out}", args.quiet)
    return 0
