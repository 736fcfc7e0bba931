"""Messages to the user on stderr, prefixed with the command, so stdout stays data."""

from __future__ import annotations

import sys


def warn(command: str, text: str) -> None:
    print(f"pipeline {command}: warning: {text}", file=sys.stderr)


def info(command: str, text: str, quiet: bool = False) -> None:
    if not quiet:
        print(f"pipeline {command}: {text}", file=sys.stderr)


__all__ = [
    "info",
    "warn",
]
