"""The rig's depth through the run: bit depth against time, checked as it comes in.

One track per run, shared by every tool's depth stage (the rig's depth is not a tool's). The
engine adds what the depth feed's decoder read (:class:`transports.decode.DepthReading`, in the
feed's units and clock); the track converts them (feet to metres, local time to UTC) and keeps
a reading only if it is plausible: its time after the last one kept (a date that goes
backwards is refused) and its bit depth within a stand (``STAND_M``, 30 m: one joint triple, the
length the rig adds at each connection) of the last one kept, since no rig moves the bit a stand
between two records seconds apart. Refused readings, and the lines the decoder could not use,
are problems naming their line (``problems``), reported by the depth stage, never depths.

A jump the feed then holds is the feed's, not noise: when ``LEVEL_RECORDS`` records in a row
are refused as jumps from the kept depth and agree with each other (each within a stand of the
one before), they are taken as depths after all (the rig's depth system re-zeroed, or the
kept depth was the bad one). Where what was kept before them is only the feed's first one or
two records, those are the bad ones: they are taken out of the track and reported.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from transports.decode import DepthReading, FrameProblem
from transports.wits import FT_M

STAND_M = 30.0  # a stand: three joints of drill pipe (~9.1 m each), about 30 m
NEAR_S = 60.0  # a station's depth must come from readings this close to its mid-time (rig.md)
# a feed silent this long (wall clock) is given up on for the stations it has not reached: a
# rig's depth system sends every 1-10 s, and a live run's start can hold lines up in a buffer
SILENT_S = 10.0
LEVEL_RECORDS = 3  # jumps in a row that agree make the feed's new depth: 3 to 30 s of records


@dataclass
class DepthTrack:
    """Bit depth (m) against time (s since the run's first message), as the feed gave it."""

    t_s: list[float] = field(default_factory=list)
    bit_depth_m: list[float] = field(default_factory=list)
    hole_depth_m: list[float] = field(default_factory=list)
    line: list[int] = field(default_factory=list)  # each reading's line in the feed
    problems: list[FrameProblem] = field(default_factory=list)
    heard_wall_s: float = field(default_factory=time.monotonic)  # the feed's last word, or start
    seen: bool = False  # a depth feed has come in (a recording may carry one unasked)
    reported: int = 0  # problems a depth stage has reported so far (each once a run)
    # records refused as jumps in a row, agreeing with each other: (t_s, bit_m, hole_m, line)
    _jumped: list[tuple[float, float, float, int]] = field(default_factory=list)

    def add(
        self,
        readings: list[DepthReading],
        problems: list[FrameProblem],
        *,
        utc_offset_h: float = 0.0,
        feet: bool = False,
    ) -> None:
        """A decoding step's readings and problems, in the order they came."""
        self.seen = True
        self.heard_wall_s = time.monotonic()
        self.problems += problems
        scale = FT_M if feet else 1.0
        for r in readings:
            t = r.t_s - (3600.0 * utc_offset_h if r.clock == "record" else 0.0)
            bit, hole = r.bit_depth * scale, r.hole_depth * scale
            why = self._refusal(t, bit)
            if why:
                self.problems.append(FrameProblem(t, why[0], f"line {r.index}: {why[1]}", r.index))
                if why[0] == "wits_depth_jump":
                    self._held_jump(t, bit, hole, r.index)
                continue
            self._jumped.clear()
            self._keep(t, bit, hole, r.index)

    def _keep(self, t_s: float, bit_m: float, hole_m: float, line: int) -> None:
        self.t_s.append(t_s)
        self.bit_depth_m.append(bit_m)
        self.hole_depth_m.append(hole_m)
        self.line.append(line)

    def _held_jump(self, t_s: float, bit_m: float, hole_m: float, line: int) -> None:
        """A refused jump; the run of them that the feed holds becomes its depth."""
        if self._jumped and abs(bit_m - self._jumped[-1][1]) > STAND_M:
            self._jumped.clear()
        self._jumped.append((t_s, bit_m, hole_m, line))
        if len(self._jumped) < LEVEL_RECORDS:
            return
        first, from_m = self._jumped[0], self.bit_depth_m[-1]
        if len(self.t_s) < LEVEL_RECORDS:
            for t_bad, bit_bad, line_bad in zip(self.t_s, self.bit_depth_m, self.line, strict=True):
                self.problems.append(
                    FrameProblem(
                        t_bad,
                        "wits_depth_first",
                        f"line {line_bad}: the feed's first bit depth {bit_bad:.2f} m disagrees "
                        f"with the {LEVEL_RECORDS} records after it, which agree near "
                        f"{bit_m:.2f} m: taken out, not a depth",
                        line_bad,
                    )
                )
            for kept in (self.t_s, self.bit_depth_m, self.hole_depth_m, self.line):
                kept.clear()
        lines = [j[3] for j in self._jumped]
        self.problems.append(
            FrameProblem(
                first[0],
                "wits_depth_level",
                f"lines {', '.join(map(str, lines))}: the feed held its bit depth near "
                f"{bit_m:.2f} m after the jump from {from_m:.2f} m: taken as depths after all, "
                f"from line {first[3]} on",
                first[3],
            )
        )
        for t, bit, hole, at_line in self._jumped:
            self._keep(t, bit, hole, at_line)
        self._jumped.clear()

    def _refusal(self, t_s: float, bit_m: float) -> tuple[str, str] | None:
        if not self.t_s:
            return None
        if t_s < self.t_s[-1]:
            return (
                "wits_time_backwards",
                f"record time {t_s:.1f} s is before the last one kept ({self.t_s[-1]:.1f} s): "
                "not a depth",
            )
        jump = bit_m - self.bit_depth_m[-1]
        if abs(jump) > STAND_M:
            return (
                "wits_depth_jump",
                f"bit depth {bit_m:.2f} m jumps {jump:+.2f} m from {self.bit_depth_m[-1]:.2f} m, "
                f"more than a stand ({STAND_M:g} m): not a depth",
            )
        return None

    def unreported(self) -> list[FrameProblem]:
        """The problems no depth stage has reported yet (and now counted as reported)."""
        new = self.problems[self.reported :]
        self.reported = len(self.problems)
        return new

    @property
    def silent(self) -> bool:
        """Whether the feed has said nothing for ``SILENT_S`` (wall clock)."""
        return time.monotonic() - self.heard_wall_s > SILENT_S

    @property
    def last_t_s(self) -> float:
        """The latest reading's time, -inf before the first."""
        return self.t_s[-1] if self.t_s else -math.inf

    def bit_depth_at(self, t_s: float) -> float | None:
        """Bit depth at ``t_s``: linear between the readings either side where both are within
        ``NEAR_S``, the nearer one's where only one side is (no extrapolation), None where no
        reading is within ``NEAR_S``."""
        if not self.t_s:
            return None
        t = np.asarray(self.t_s)
        k = int(np.searchsorted(t, t_s, side="right"))
        before = k - 1 if k > 0 and t_s - t[k - 1] <= NEAR_S else None
        after = k if k < len(t) and t[k] - t_s <= NEAR_S else None
        if before is not None and after is not None:
            t0, t1 = t[before], t[after]
            d0, d1 = self.bit_depth_m[before], self.bit_depth_m[after]
            w = 0.0 if t1 == t0 else (t_s - t0) / (t1 - t0)
            return float(d0 + w * (d1 - d0))
        if before is not None:
            return self.bit_depth_m[before]
        if after is not None:
            return self.bit_depth_m[after]
        return None
