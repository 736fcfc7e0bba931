"""The `pipeline` command: one subcommand per module in :mod:`pipeline.commands`.

Every error a user can cause prints one line, ``pipeline CMD: error: WHERE: WHAT``, and exits
with the command's bad-input code (cli.md); tracebacks are for bugs only.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from types import ModuleType

from estimators.errors import MwdError
from pipeline import __version__

COMMANDS = (
    "simulate",
    "survey",
    "reference",
    "calibrate",
    "qc",
    "record",
    "replay",
    "recover",
    "mudpulse_decode",
    "doctor",
    "monitor",
    "uncertainty",
    "clearance",
)


def _modules(argv: Sequence[str] | None = None) -> list[ModuleType]:
    """The command modules the parser needs: only the invoked command's when the first argument
    names one, else all of them, for the help and the list of commands.

    A command module imports at its top only what its parser needs; its ``run`` imports the
    rest (the runtime, rerun, Zenoh, python-can), so `pipeline replay --help` reads no more than
    the flags' defaults."""
    names = list(COMMANDS)
    if argv:
        first = argv[0].replace("-", "_")
        if first in COMMANDS:
            names = [first]
    return [importlib.import_module(f"pipeline.commands.{name}") for name in names]


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pipeline",
        description="MWD directional-sensor pipeline: calibration, surveys, "
        "drift tracking, monitoring and shock diagnosis.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod in _modules(argv):
        cmd = mod.register(sub)
        cmd.set_defaults(_module=mod)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    mod: ModuleType = args._module
    bad_input: int = getattr(mod, "BAD_INPUT", 2)
    try:
        code: int = mod.run(args)
    except MwdError as exc:
        print(f"pipeline {args.command}: error: {exc}", file=sys.stderr)
        return bad_input
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"pipeline {args.command}: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return bad_input
    except BrokenPipeError:
        # the reader of stdout went away (`| head`): not an error of ours, and no traceback;
        # stdout is pointed at devnull so that the interpreter's final flush stays quiet
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    return code


__all__ = ["build_parser", "main"]


if __name__ == "__main__":
    sys.exit(main())
