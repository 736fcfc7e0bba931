"""`pipeline recover`: save what an MCAP recording holds when it was never closed or was cut."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pipeline.files.outputs import PendingFile, refuse_overwrite
from pipeline.messages import info, warn
from transports.errors import RecordingError

BAD_INPUT = 2
NOTHING_SAVED = 1  # not bad input: a file cut before its first whole message
COMMAND = "recover"


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "recover",
        help="save what a truncated MCAP recording holds as a clean file",
        description="Read an MCAP recording front to back (a crash or a cut leaves it without "
        "its index), keep every whole record, including those of a cut last chunk, and write "
        "them as a clean, indexed MCAP file that every MCAP tool opens. A damaged chunk of a "
        "whole file is stepped over with its index and named with the time span it held. Exit "
        "0 saved, 1 nothing to save (OUT not written), 2 bad input.",
    )
    p.add_argument("recording", type=Path, metavar="IN.mcap", help="a damaged MCAP recording")
    p.add_argument(
        "-o", "--out", required=True, type=Path, metavar="OUT.mcap", help="what could be saved"
    )
    p.add_argument("--quiet", action="store_true", help="no summary line on stderr")
    return p


def run(args: argparse.Namespace) -> int:
    from transports.mcap.source import recover, status_text  # noqa: PLC0415 - the MCAP libraries

    refuse_overwrite([("IN.mcap", args.recording)], [("-o", args.out)])
    if not args.recording.is_file():
        raise RecordingError("no such file", where=str(args.recording))
    out = PendingFile(args.out, open_file=False)
    try:
        status = recover(args.recording, out.temp)
    except BaseException:
        out.discard()
        raise
    for problem in status.damaged + status.problems:
        warn(COMMAND, f"{args.recording}: {problem}")
    if not status.complete:
        warn(COMMAND, status_text(status, str(args.recording)))
    saved = status.messages - status.orphans
    if saved == 0:
        out.discard()
        warn(
            COMMAND,
            f"{args.recording}: saved nothing (no whole message in it): {args.out} not written",
        )
        return NOTHING_SAVED
    out.commit()
    if status.complete and not status.damaged:
        info(
            COMMAND,
            f"{args.recording} was whole: {saved} messages copied to {args.out}",
            args.quiet,
        )
    else:
        info(COMMAND, f"saved {saved} messages to {args.out}", args.quiet)
    return 0
