"""The simulated tool's rig: its depth system's WITS feed, on file and served over TCP.

The rig sends WITS record 01 every ``WITS_PERIOD_S`` of the run: date and time (UTC, on the rig
logger's clock, the same as the tool's CAN frames), bit depth and hole depth (m, two decimals).
The bit is ``sensor_offset_m`` below the directional sensors, which sit at the trajectory's MD:
still at station k's depth through its static station, drilled down to station k+1's over the
stretch between; the hole depth is the deepest the bit has been. ``truth.json`` says, per
station, the true sensor MD and bit depth (``sensor_md_m``, ``bit_depth_m``).

``pipeline simulate --outputs wits`` writes ``depth.wits`` (the lines as a rig sends them, CR
LF); :class:`RigServer` serves the same lines on 127.0.0.1 in step with a live
:class:`~pipeline.sim.live.SimulatedSource` (``pipeline monitor``'s built-in run).
"""

from __future__ import annotations

import contextlib
import math
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from estimators.core.sensor_model import FloatArray
from pipeline.files.outputs import replacing
from pipeline.sim.can_outputs import run_epoch_s
from pipeline.sim.live import SimulatedSource
from pipeline.sim.outputs import register
from pipeline.sim.run import RunTruth, SimulatedRun
from transports.wits import depth_record

WITS_PERIOD_S = 5.0  # a depth system's usual record 01 rate is 1-10 s
_RECORDS_AT_ONCE = 1000


def bit_depth_m(run: RunTruth, t_s: FloatArray) -> FloatArray:
    """The bit's measured depth at run times ``t_s`` (s since the run's start)."""
    t = np.ravel([(s.t_start_s, s.t_end_s) for s in run.stations])
    md = np.repeat([s.md_m for s in run.stations], 2)
    return np.asarray(np.interp(t_s, t, md) + run.scenario.sensor_offset_m, dtype=np.float64)


def depth_records(run: RunTruth) -> list[tuple[float, bytes]]:
    """Record 01 every ``WITS_PERIOD_S`` over the run: (its time on the logger's clock, bytes)."""
    return list(iter_depth_records(run))


def iter_depth_records(run: RunTruth) -> Iterator[tuple[float, bytes]]:
    """:func:`depth_records`, made ``_RECORDS_AT_ONCE`` at a time as they are asked for (a
    day's run has 17,000): what the rig's server holds is flat in the run's length."""
    t_end = run.stations[-1].t_end_s
    # the times np.arange(0, t_end + WITS_PERIOD_S / 2, WITS_PERIOD_S) gives, a piece at a time
    n = max(0, math.ceil((t_end + WITS_PERIOD_S / 2) / WITS_PERIOD_S))
    epoch = run_epoch_s(run)
    hole_before = -math.inf
    for i0 in range(0, n, _RECORDS_AT_ONCE):
        t = np.arange(i0, min(n, i0 + _RECORDS_AT_ONCE)) * WITS_PERIOD_S
        bit = bit_depth_m(run, t)
        hole = np.maximum(np.maximum.accumulate(bit), hole_before)
        hole_before = float(hole[-1])
        for tk, b, h in zip(t.tolist(), bit.tolist(), hole.tolist(), strict=True):
            yield epoch + tk, depth_record(epoch + tk, b, h)


@register("wits")
def write_wits(run: SimulatedRun, folder: Path) -> list[Path]:
    """``depth.wits``: the rig's WITS depth feed of the run (record 01, CR LF lines)."""
    path = folder / "depth.wits"
    with replacing(path, binary=True) as f:
        for _, data in iter_depth_records(run):
            f.write(data)
    return [path]


class RigServer:
    """The simulated rig's WITS server on 127.0.0.1: each record sent to the client once the
    live source has played the run up to its time (at once where it plays as fast as it can).

    One client at a time (the monitor's); a client that goes away is waited for again and
    carries on from the next record. ``port``: where it listens (chosen by the system).
    """

    def __init__(self, run: RunTruth, source: SimulatedSource) -> None:
        self._records = iter_depth_records(run)
        self._record = next(self._records, None)  # the next to send
        self.source = source
        self.server = socket.create_server(("127.0.0.1", 0))
        self.server.settimeout(0.2)
        self.port: int = self.server.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="sim-rig-wits", daemon=True)
        self._thread.start()

    @property
    def spec(self) -> str:
        return f"wits:tcp:127.0.0.1:{self.port}"

    def _serve(self) -> None:
        while not self._stop.is_set() and self._record is not None:
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with conn:
                self._send(conn)

    def _send(self, conn: socket.socket) -> None:
        while not self._stop.is_set() and self._record is not None:
            t, data = self._record
            due = self.source.wall_time_of(t)
            if not self.source.started or (due is not None and due > time.monotonic()):
                wait = 0.02 if due is None else min(0.05, due - time.monotonic())
                time.sleep(max(0.0, wait))
                continue
            try:
                conn.sendall(data)
            except OSError:
                return
            self._record = next(self._records, None)

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self.server.close()
        self._thread.join(timeout=2.0)
