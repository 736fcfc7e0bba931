"""Every argument of every command says what it is in ``--help``: a flag without help text is
one a driller has to guess (its unit above all, which the help names where a value has one)."""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator

from pipeline.cli import build_parser

# metavars that are a unit's name: the help must say the unit too (DEG: "deg", S: " s" ...)
UNIT_METAVARS = {"DEG": "deg", "S": "s", "M": "m", "NT": "nt", "G": "g", "HZ": "hz", "MS": "ms"}
# cli.md fixes `--min-sf S`: there S is the separation factor, which has no unit
NOT_A_UNIT = {("pipeline clearance", "--min-sf")}


def _arguments(
    p: argparse.ArgumentParser, command: str = "pipeline"
) -> Iterator[tuple[str, argparse.Action]]:
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _arguments(sub, f"{command} {name}")
        elif not isinstance(a, argparse._HelpAction):
            yield command, a


def test_every_argument_has_help_text() -> None:
    missing = [
        f"{command} {'/'.join(a.option_strings) or a.dest}"
        for command, a in _arguments(build_parser())
        if not a.help or not a.help.strip()
    ]
    assert missing == []


def test_a_flag_whose_value_has_a_unit_names_it() -> None:
    unnamed = []
    for command, a in _arguments(build_parser()):
        unit = UNIT_METAVARS.get(str(a.metavar))
        words = re.split(r"[\s,.;:()/]+", (a.help or "").lower())
        flag = (command, a.option_strings[0] if a.option_strings else a.dest)
        if unit is not None and unit not in words and flag not in NOT_A_UNIT:
            unnamed.append(f"{command} {'/'.join(a.option_strings)}: {a.help}")
    assert unnamed == []
