"""Turning a run's summary into the lines a user reads: counts of bad frames, a few examples."""

from __future__ import annotations

from collections import Counter

from pipeline.runtime.records import RunSummary
from transports.decode import FrameProblem

# problems that mean the input itself is bad (exit code 2), as opposed to a lossy bus
BAD_INPUT = ("garbage", "truncated", "damaged", "unreadable", "dlc", "range", "invalid", "crc")
LOSSY = (
    *("incomplete", "orphan", "seq_gap", "gap", "duplicate", "late"),
    *("error_frame", "remote", "timing"),
)
_LABELS = {
    "garbage": "garbage lines",
    "truncated": "truncation",
    "damaged": "damaged records in the file",
    "unreadable": "unreadable",
    "dlc": "wrong DLC",
    "range": "values outside the DBC range",
    "unknown_id": "unknown ids",
    "incomplete": "samples dropped (frames lost or reordered)",
    "orphan": "frames without their sample",
    "seq_gap": "samples never received (SEQ gaps)",
    "gap": "gaps of more than 1 s (each with its length below)",
    "duplicate": "duplicated frames (left out: their samples arrived)",
    "late": "frames out of order by more than the reorder window",
    "error_frame": "error frames",
    "remote": "remote frames",
    "invalid": "invalid frames",
    "crc": "CRC errors",
    "timing": "timing errors",
}
EXAMPLES_PER_KIND = 5


def problem_line(where: str, p: FrameProblem, line_numbers: bool) -> str:
    if p.what in ("garbage", "truncated", "damaged", "unreadable"):
        return p.detail  # already names the file and line
    if p.index >= 0:
        place = f"{where}:{p.index}" if line_numbers else f"{where}: frame {p.index}"
    else:
        place = where
    return f"{place}: {p.what.replace('_', ' ')}: {p.detail} (t = {p.t_s:.3f} s)"


def count_text(summary: RunSummary, told: tuple[str, ...] = ()) -> str:
    """``3 garbage lines, 5 unknown ids (0x7FF x3, 0x123 x2), 2 wrong DLC`` (empty if clean);
    ``told``: kinds of problem already said in a line of their own, left out."""
    totals = summary.totals
    parts = []
    for key in (*BAD_INPUT, "unknown_id", *LOSSY):
        n = 0 if key in told else totals.get(key, 0)
        if not n:
            continue
        text = f"{n} {_LABELS.get(key, key)}"
        if key == "unknown_id":
            ids = Counter(
                {
                    k[len("unknown_id[") : -1]: v
                    for k, v in totals.items()
                    if k.startswith("unknown_id[")
                }
            )
            shown = ", ".join(f"{i} x{c}" for i, c in ids.most_common(5))
            more = f", {len(ids) - 5} more" if len(ids) > 5 else ""
            text += f" ({shown}{more})"
        parts.append(text)
    no_decoder = {k: v for k, v in totals.items() if k.startswith("no_decoder[")}
    for k, v in no_decoder.items():
        parts.append(f"{v} frames on channel {k[len('no_decoder[') : -1]} nothing decodes")
    return ", ".join(parts)


def examples(summary: RunSummary, where: str, line_numbers: bool) -> list[str]:
    seen: Counter[str] = Counter()
    out = []
    for _, p in summary.problems:
        seen[p.what] += 1
        if seen[p.what] <= EXAMPLES_PER_KIND:
            out.append(problem_line(where, p, line_numbers))
    return out


def bad_input(summary: RunSummary) -> bool:
    totals = summary.totals
    return any(totals.get(k, 0) for k in BAD_INPUT)


def progress_text(summary: RunSummary, fraction: float | None = None) -> str:
    """How far a run has got, for a progress line: ``42% read, 2010 s of the tool's time,
    124620 frames, 11 surveys`` (the part of the file read where ``fraction`` is known: a
    recording's transport says, :attr:`transports.base.Transport.fraction_read`)."""
    t0_s, t_s = summary.t0_s, summary.t_last_s
    span_s = 0.0 if t0_s is None or t_s is None else t_s - t0_s
    n = len(summary.surveys)
    read = "" if fraction is None else f"{100 * fraction:.0f}% read, "
    return (
        f"{read}{span_s:.0f} s of the tool's time, {summary.frames} frames, "
        f"{n} survey{'' if n == 1 else 's'}"
    )
