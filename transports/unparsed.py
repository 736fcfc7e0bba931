"""What a source could not parse, kept as raw data on the ``unparsed`` channel.

A garbage line in a log, the cut end of a truncated file: nothing the pipeline can decode, but
raw input all the same, so it is recorded like every other frame (nothing is lost) and counted
by the decoding stage like every other bad frame. The frame's data is a JSON object:
``{"where": FILE, "line": N | null, "offset": BYTE | null, "what": "garbage" | "truncated" |
"unreadable", "detail": WHY, "text": THE RAW TEXT (cut to 200 characters)}``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from transports.base import RawFrame
from transports.decode import Decoded, FrameProblem

CHANNEL = "unparsed"
_TEXT_MAX = 200


def problem_frame(
    t_s: float,
    where: str,
    what: str,
    detail: str,
    *,
    line: int | None = None,
    offset: int | None = None,
    text: str = "",
    stream: str = "",
) -> RawFrame:
    doc = {
        "where": where,
        "line": line,
        "offset": offset,
        "what": what,
        "detail": detail,
        "text": text[:_TEXT_MAX],
    }
    return RawFrame(t_s, CHANNEL, json.dumps(doc).encode(), -1, stream)


def describe(doc: dict[str, Any]) -> str:
    """``FILE:LINE: DETAIL: 'TEXT'``, the way every other bad input is reported."""
    place = str(doc.get("where") or "")
    if doc.get("line") is not None:
        place += f":{doc['line']}"
    elif doc.get("offset") is not None and f"byte {doc['offset']}" not in str(doc.get("detail")):
        place += f": byte {doc['offset']}"
    text = f": {doc['text']!r}" if doc.get("text") else ""
    return f"{place}: {doc.get('detail', '')}{text}"


class UnparsedDecoder:
    """Turns ``unparsed`` frames into counted problems (what: garbage, truncated, ...), at
    seconds since the run's first message (``t0_s``, source clock)."""

    def __init__(self, stream: str = "", *, t0_s: float) -> None:
        self.stream = stream
        self.t0_s = t0_s

    def decode(self, frames: Sequence[RawFrame]) -> Decoded:
        out = Decoded()
        for f in frames:
            try:
                doc = json.loads(f.data)
                what = str(doc["what"])
            except (ValueError, KeyError, TypeError):
                doc, what = {"detail": "unreadable problem record"}, "garbage"
            line = doc.get("line") or -1
            out.problems.append(FrameProblem(f.t_s - self.t0_s, what, describe(doc), line))
            out.counters[what] = out.counters.get(what, 0) + 1
        return out

    def flush(self) -> Decoded:
        return Decoded()
