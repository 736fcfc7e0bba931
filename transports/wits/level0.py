"""WITS Level 0 (rig.md): ASCII records, parsed line by line, and written.

A record is a line ``&&``, one line per item ``RRIIvalue`` (record number, item number, two
digits each, then the value as text), and a line ``!!``; lines end in CR LF (LF alone is
accepted). The parser is fed one line at a time, as they arrive, and never raises: what it
cannot use is a :class:`LineProblem` naming the line, and the record it was in is dropped
whole (a cut or garbled record never yields values), while the next good record is kept.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field

BEGIN = "&&"
END = "!!"
_ITEM = re.compile(r"(\d{2})(\d{2})(.*)")


@dataclass(frozen=True)
class WitsRecord:
    """One whole record: its number, its items (item number -> value text), where it was.

    ``first_line`` / ``last_line``: 1-based line numbers of its ``&&`` and ``!!`` in the feed;
    ``t_s``: when its ``!!`` arrived (the feed's clock).
    """

    number: int
    items: Mapping[int, str]
    first_line: int
    last_line: int
    t_s: float


@dataclass(frozen=True)
class LineProblem:
    """A line the parser could not use. ``what``: ``garbage`` (not WITS), ``cut`` (a record
    that ended without its ``!!``), ``stray_end`` (``!!`` outside a record), ``mixed`` (items
    of two record numbers in one record), ``empty`` (a record without items)."""

    line: int
    what: str
    detail: str
    t_s: float


@dataclass
class Level0Parser:
    """Lines in, whole records and problems out (``push``); state carries across calls."""

    line: int = 0  # lines seen so far
    _open: int | None = None  # line of the current record's ``&&``
    _items: dict[int, str] = field(default_factory=dict)
    _numbers: set[int] = field(default_factory=set)
    _bad: bool = False

    def push(self, text: str, t_s: float) -> tuple[list[WitsRecord], list[LineProblem]]:
        """One line as received (its line end included or not), arrived at ``t_s``."""
        self.line += 1
        line = text.rstrip("\r\n")
        records: list[WitsRecord] = []
        problems: list[LineProblem] = []
        stripped = line.strip()
        if not stripped:
            return records, problems
        if stripped == BEGIN:
            if self._open is not None:
                problems.append(self._cut(t_s, "a new record began"))
            self._start()
            return records, problems
        if stripped == END:
            if self._open is None:
                problems.append(LineProblem(self.line, "stray_end", "'!!' outside a record", t_s))
                return records, problems
            rec, problem = self._close(t_s)
            records += [rec] if rec is not None else []
            problems += [problem] if problem is not None else []
            return records, problems
        m = _ITEM.fullmatch(line)
        if m is None:
            problems.append(
                LineProblem(self.line, "garbage", f"not a WITS line: {line[:40]!r}", t_s)
            )
            if self._open is not None:  # the record it is in can no longer be trusted
                self._bad = True
            return records, problems
        if self._open is None:
            problems.append(
                LineProblem(self.line, "garbage", f"item outside a record: {line[:40]!r}", t_s)
            )
            return records, problems
        self._numbers.add(int(m.group(1)))
        self._items[int(m.group(2))] = m.group(3).strip()
        return records, problems

    def finish(self, t_s: float) -> list[LineProblem]:
        """End of the feed: a record still open was cut short."""
        return [self._cut(t_s, "the feed ended")] if self._open is not None else []

    def _start(self) -> None:
        self._open, self._items, self._numbers, self._bad = self.line, {}, set(), False

    def _cut(self, t_s: float, why: str) -> LineProblem:
        first = self._open
        self._open = None
        return LineProblem(
            self.line, "cut", f"record begun on line {first} cut short ({why}): dropped", t_s
        )

    def _close(self, t_s: float) -> tuple[WitsRecord | None, LineProblem | None]:
        first = self._open
        assert first is not None
        self._open = None
        if self._bad:
            return None, LineProblem(
                self.line, "garbage", f"record begun on line {first} held garbage: dropped", t_s
            )
        if len(self._numbers) != 1:
            what = "empty" if not self._numbers else "mixed"
            detail = (
                f"record begun on line {first} has no items"
                if not self._numbers
                else f"record begun on line {first} mixes records {sorted(self._numbers)}"
            )
            return None, LineProblem(self.line, what, detail + ": dropped", t_s)
        return WitsRecord(next(iter(self._numbers)), dict(self._items), first, self.line, t_s), None


def encode(number: int, items: Mapping[int, str]) -> bytes:
    """One record as WITS Level 0 bytes: ``&&``, ``RRIIvalue`` per item in item order, ``!!``,
    each line ending in CR LF."""
    lines = [BEGIN, *(f"{number:02d}{k:02d}{v}" for k, v in sorted(items.items())), END]
    return "".join(f"{line}\r\n" for line in lines).encode("ascii")
