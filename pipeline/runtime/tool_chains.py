"""Many tools on one source: each stream gets its own calibration, chain of stages and fate.

A monitor subscribed to ``mwd/**`` sees every tool of a rig (or of several rigs) at once. Each
stream (tool) is handled by one :class:`ToolChain`: it finds the tool's calibration by serial
number in a :class:`CalibrationBook`, then builds the tool's own chain (station detection, bench
survey, drift tracking, QC ... : any list of stage factories) with a context holding that
calibration. The tool's serial is the one its TOOL_ID frames say (CAN), else the last part of
its stream name (mud-pulse streams are ``<rig>/<tool>``, the tool named by its serial). Until
the serial is known the tool's data are held back (at most ``hold_s`` of tool time; TOOL_ID
comes every second), then handed to the new chain in order.

Isolation: a stream whose calibration is missing is still decoded, recorded and its stations
found, with a warning saying why it is not surveyed; a stream whose processing fails (a bug,
data no stage expected) stops being processed, with a warning and the error, and every other
stream goes on untouched. Its raw frames are recorded regardless (the raw taps come first).
"""

from __future__ import annotations

import dataclasses
import traceback
from collections.abc import Sequence
from pathlib import Path

from estimators.core.calibration import Calibration
from estimators.core.samples import Samples
from estimators.core.stations import StationReading
from estimators.errors import CalibrationFileError, InputError
from pipeline.files.calibration_file import load_calibration
from pipeline.messages import warn
from pipeline.runtime.context import RunContext
from pipeline.runtime.records import StreamBatch, StreamState
from pipeline.runtime.stages.base import Stage, StageFactory, stage_columns, through
from pipeline.runtime.stages.stations import StationDetection
from transports.decode import Event, EventKind

HOLD_S = 10.0  # tool time to wait for a TOOL_ID before giving up on choosing a calibration


class CalibrationBook:
    """Calibrations by tool serial number (each file's ``serial`` field).

    With one calibration, it is every tool's (a serial it disagrees with is warned about by the
    survey stage); with several, each tool gets the one with its serial, or none.
    """

    def __init__(self, entries: Sequence[tuple[str, Calibration]]) -> None:
        self.entries = list(entries)
        self.by_serial: dict[str, tuple[str, Calibration]] = {}
        for where, cal in self.entries:
            if len(self.entries) > 1 and cal.serial is None:
                raise CalibrationFileError(
                    "no 'serial' field: with several calibrations each must name its tool",
                    where=where,
                )
            if cal.serial is not None:
                if cal.serial in self.by_serial:
                    other = self.by_serial[cal.serial][0]
                    raise CalibrationFileError(
                        f"serial {cal.serial} has a calibration already ({other})", where=where
                    )
                self.by_serial[cal.serial] = (where, cal)

    @classmethod
    def load(cls, paths: Sequence[Path]) -> CalibrationBook:
        """Calibration files, or folders of them (every ``*.json`` inside)."""
        entries: list[tuple[str, Calibration]] = []
        for path in paths:
            if path.is_dir():
                files = sorted(path.glob("*.json"))
                if not files:
                    raise InputError("a folder without calibration files (*.json)", where=str(path))
            else:
                files = [path]
            for f in files:
                cal = load_calibration(f)
                cal.require("accel", str(f))
                entries.append((str(f), cal))
        return cls(entries)

    @property
    def single(self) -> Calibration | None:
        return self.entries[0][1] if len(self.entries) == 1 else None

    def lookup(self, serial: str | None) -> tuple[str, Calibration] | None:
        if len(self.entries) == 1:
            return self.entries[0]
        if serial is None:
            return None
        return self.by_serial.get(serial)

    def __len__(self) -> int:
        return len(self.entries)


def stream_serial(state: StreamState) -> str | None:
    """What the tool says its serial is (TOOL_ID), else the last part of the stream name."""
    if state.tool is not None:
        return str(state.tool.serial)
    tail = state.stream.rsplit("/", 1)[-1]
    return tail or None


def _batch_time(batch: StreamBatch) -> float | None:
    times = [float(batch.samples.t_s[-1])] if len(batch.samples) else []
    times += [s.t_end_s for s in batch.stations] + [e.t_s for e in batch.events]
    return max(times) if times else None


class ToolChain(Stage):
    """One tool's calibration and chain of stages (see the module docstring)."""

    name = "tool"

    def __init__(
        self,
        ctx: RunContext,
        state: StreamState,
        book: CalibrationBook,
        stages: Sequence[StageFactory],
        hold_s: float = HOLD_S,
    ) -> None:
        super().__init__(ctx, state)
        self.book = book
        self.stages = list(stages)
        self.hold_s = hold_s
        self.inner: list[Stage] | None = None
        self.calibration: Calibration | None = None
        self.failed: str | None = None
        self._held_samples: list[Samples] = []
        self._held_stations: list[StationReading] = []
        self._t_first: float | None = None
        self._pieces: list[StreamBatch] = []  # what the tool's chain made of the last batch

    # --- resolution ----------------------------------------------------------------------------
    def _resolve(self, batch: StreamBatch) -> bool:
        """Pick the tool's calibration and build its chain, if its serial is known by now."""
        serial = stream_serial(self.state)
        found = self.book.lookup(serial)
        t = _batch_time(batch)
        if self._t_first is None and t is not None:
            self._t_first = t
        waited = (t - self._t_first) if (t is not None and self._t_first is not None) else 0.0
        said = self.state.tool is not None
        if found is None and not said and waited < self.hold_s and not batch.final:
            return False  # a TOOL_ID may still come
        stream = self.state.stream or "the bus"
        if found is None:
            known = ", ".join(sorted(self.book.by_serial)) or "-"
            why = f"serial {serial}" if serial else "no serial"
            self._note(
                batch,
                f"{stream}: {why}: no calibration for this tool (have: {known}); "
                "its frames are recorded and its stations found, not surveyed",
                {"tool_serial": serial, "calibrations": sorted(self.book.by_serial)},
            )
            self.inner = [StationDetection(self.ctx, self.state)]
            return True
        where, cal = found
        self.calibration = cal
        tool_ctx = dataclasses.replace(self.ctx, calibration=cal)
        self.state.calibration_source = where
        self.inner = [f(tool_ctx, self.state) for f in self.stages]
        if len(self.book) > 1:
            batch.events.append(
                Event(
                    t if t is not None else 0.0,
                    EventKind.TOOL,
                    f"{stream}: serial {serial}, calibration {where}",
                    self.state.stream,
                    {"serial": serial, "calibration": where},
                )
            )
        return True

    def _note(self, batch: StreamBatch, text: str, data: dict[str, object]) -> None:
        t = _batch_time(batch)
        batch.events.append(
            Event(t if t is not None else 0.0, EventKind.WARNING, text, self.state.stream, data)
        )

    def _hold(self, batch: StreamBatch) -> None:
        if len(batch.samples):
            self._held_samples.append(batch.samples)
        self._held_stations += batch.stations
        batch.samples, batch.stations = Samples.empty(), []

    def _release(self, batch: StreamBatch) -> None:
        if self._held_samples:
            batch.samples = Samples.concatenate([*self._held_samples, batch.samples])
            self._held_samples = []
        if self._held_stations:
            batch.stations = sorted(self._held_stations + batch.stations, key=lambda s: s.t_mid_s)
            self._held_stations = []

    # --- the stage -----------------------------------------------------------------------------
    def process(self, batch: StreamBatch) -> None:
        """The batch through the tool's chain (``finish`` for the final one, by the base's
        ``finish``), which may cut it: the pieces are ``split``'s."""
        self._pieces = []
        if self.failed is not None:
            return
        if self.inner is None and not self._resolve(batch):
            self._hold(batch)
            return
        self._release(batch)
        assert self.inner is not None
        try:
            pieces: list[StreamBatch] = []
            through(self.inner, batch, pieces.append)
            self._pieces = pieces
        except InputError:  # bad input (another tool's calibration) stops the run
            raise
        except Exception as exc:  # one tool's failure must not stop the others
            self._fail(batch, exc)

    def split(self, batch: StreamBatch) -> list[StreamBatch]:
        """The pieces the tool's own chain cut the batch into (one station at a time)."""
        pieces, self._pieces = self._pieces, []
        return pieces or [batch]

    def _fail(self, batch: StreamBatch, exc: Exception) -> None:
        stream = self.state.stream or "the bus"
        self.failed = f"{type(exc).__name__}: {exc}"
        batch.surveys = []  # half-processed: not to be shown as results
        warn(
            "monitor",
            f"{stream}: processing stopped after an error; its raw frames are still recorded\n"
            + "".join(traceback.format_exception(exc)).rstrip(),
        )
        self._note(
            batch,
            f"{stream}: processing stopped after an error ({self.failed}); "
            "raw frames still recorded",
            {"error": self.failed},
        )


class ToolChains:
    """The factory of :class:`ToolChain` stages: what the runtime's stage list holds."""

    name = "tool"

    def __init__(
        self, book: CalibrationBook, stages: Sequence[StageFactory], hold_s: float = HOLD_S
    ) -> None:
        self.book = book
        self.stages = list(stages)
        self.hold_s = hold_s
        self.extra_columns = stage_columns(self.stages)

    def __call__(self, ctx: RunContext, state: StreamState) -> ToolChain:
        return ToolChain(ctx, state, self.book, self.stages, self.hold_s)
