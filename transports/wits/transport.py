"""The rig's WITS feed as a source of raw frames, one line each (channel ``wits``).

Three media (cli.md ``--depth SRC``): a WITS Level 0 recording (a file of the lines as
received), ``wits:tcp:HOST:PORT`` (a client of the rig's WITS server) and
``wits:serial:DEVICE[:BAUD]`` (a serial line, pyserial; 9600 baud unless told). Every line is a
``RawFrame`` exactly as received, its line end included, so that the recording keeps it whole
and the parser (:mod:`transports.wits.level0`) sees what the rig sent.

Times: a live line is stamped with its arrival on ``clock`` (the wall clock unless the caller
gives the rig logger's); a recording has no arrival times, so each line is stamped with the
date and time of the record it is in (read as UTC, less ``utc_offset_h``), an undated record
with the time of the last dated one: a file then plays in step with the tool's recording.
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from transports.base import RawFrame, Transport
from transports.errors import TransportError
from transports.wits import items
from transports.wits.depth_decoder import CHANNEL, record_time_s
from transports.wits.level0 import BEGIN

STREAM = "rig"
DEFAULT_BAUD = 9600
CONNECT_S = 5.0  # how long a client tries to reach the rig's server before giving up
RETRY_S = 1.0  # between reconnection attempts once the server went away
_READ = 65536

Clock = Callable[[], float]


class WitsFileTransport(Transport):
    """A WITS Level 0 recording, line by line (finite)."""

    scheme = "wits"
    finite = True

    def __init__(self, path: str | Path, utc_offset_h: float = 0.0, stream: str = STREAM) -> None:
        self.path = Path(path)
        try:
            data = self.path.read_bytes()
        except OSError as exc:
            raise TransportError(
                f"{self.path}: cannot read the WITS feed: {exc.strerror}"
            ) from None
        lines = data.splitlines(keepends=True)
        stamps = _record_stamps(lines, utc_offset_h)
        self.frames = [
            RawFrame(t, CHANNEL, line, -1, stream) for t, line in zip(stamps, lines, strict=True)
        ]
        self._next = 0

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        if self._next >= len(self.frames):
            return None
        self._next += 1
        return self.frames[self._next - 1]

    @property
    def at_end(self) -> bool:
        return self._next >= len(self.frames)


def _record_stamps(lines: list[bytes], utc_offset_h: float) -> list[float]:
    """Each line's time: its record's date and time (UTC less the offset), else the last one's."""
    times: list[float | None] = []
    date = clock = None
    current: list[int] = []
    last: float | None = None
    for k, raw in enumerate(lines):
        text = raw.decode("ascii", errors="replace").strip()
        if text == BEGIN:
            date = clock = None
            current = []
        current.append(k)
        times.append(None)
        if text[:2] == f"{items.TIME_BASED:02d}" and text[2:4] == f"{items.DATE:02d}":
            date = text[4:]
        elif text[:2] == f"{items.TIME_BASED:02d}" and text[2:4] == f"{items.TIME:02d}":
            clock = text[4:]
        if date is not None and clock is not None:
            with contextlib.suppress(ValueError):
                last = record_time_s(date, clock) - 3600.0 * utc_offset_h
                for j in current:
                    times[j] = last
                current = []
        elif last is not None:
            times[k] = last
    first = next((t for t in times if t is not None), 0.0)
    out, prev = [], first
    for t in times:
        prev = prev if t is None else max(prev, t)  # a file plays forward, never back
        out.append(prev)
    return out


class _LiveLines(Transport):
    """A live byte stream cut into lines; each line a frame stamped with its arrival."""

    scheme = "wits"
    finite = False

    def __init__(self, clock: Clock | None, stream: str) -> None:
        self.clock: Clock = clock or time.time
        self.stream = stream
        self._buf = b""
        self._ready: list[RawFrame] = []
        self._closed = False

    def _read(self, timeout_s: float) -> bytes:
        raise NotImplementedError

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        if self._closed:
            return None
        if not self._ready:
            data = self._read(timeout_s or 0.0)
            if data:
                t = self.clock()
                lines = (self._buf + data).split(b"\n")
                self._buf = lines.pop()
                self._ready += [
                    RawFrame(t, CHANNEL, line + b"\n", -1, self.stream) for line in lines
                ]
        return self._ready.pop(0) if self._ready else None


class WitsTcpTransport(_LiveLines):
    """A client of the rig's WITS server (``wits:tcp:HOST:PORT``); reconnects if it goes away."""

    def __init__(
        self, host: str, port: int, clock: Clock | None = None, stream: str = STREAM
    ) -> None:
        super().__init__(clock, stream)
        self.address = (host, port)
        self.sock: socket.socket | None = None
        self._retry_at = 0.0
        self.sock = self._connect(CONNECT_S)
        if self.sock is None:
            raise TransportError(f"wits:tcp:{host}:{port}: no WITS server answers")

    def _connect(self, wait_s: float) -> socket.socket | None:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                return socket.create_connection(self.address, timeout=1.0)
            except OSError:
                if time.monotonic() >= deadline:
                    return None
                time.sleep(0.1)

    def _read(self, timeout_s: float) -> bytes:
        if self.sock is None:
            if time.monotonic() < self._retry_at:
                return b""
            self.sock = self._connect(0.0)
            if self.sock is None:
                self._retry_at = time.monotonic() + RETRY_S
                return b""
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if not ready:
            return b""
        try:
            data = self.sock.recv(_READ)
        except OSError:
            data = b""
        if not data:  # the server went away: try again later
            self.sock.close()
            self.sock = None
            self._retry_at = time.monotonic() + RETRY_S
        return data

    def close(self) -> None:
        self._closed = True
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class WitsSerialTransport(_LiveLines):
    """A serial line (``wits:serial:DEVICE[:BAUD]``), through pyserial."""

    def __init__(
        self,
        device: str,
        baud: int = DEFAULT_BAUD,
        clock: Clock | None = None,
        stream: str = STREAM,
    ) -> None:
        super().__init__(clock, stream)
        import serial  # noqa: PLC0415 - pyserial only for a serial feed

        try:
            self.port: Any = serial.serial_for_url(device, baudrate=baud, timeout=0)
        except (serial.SerialException, ValueError) as exc:
            raise TransportError(f"wits:serial:{device}: {exc}") from None

    def _read(self, timeout_s: float) -> bytes:
        deadline = time.monotonic() + timeout_s
        while True:
            data: bytes = self.port.read(_READ)
            if data or time.monotonic() >= deadline:
                return data
            time.sleep(min(0.02, max(0.0, deadline - time.monotonic())))

    def close(self) -> None:
        self._closed = True
        self.port.close()


def open_depth(spec: str, *, utc_offset_h: float = 0.0, clock: Clock | None = None) -> Transport:
    """The depth feed of ``--depth SRC``: ``wits:tcp:HOST:PORT``, ``wits:serial:DEVICE[:BAUD]``
    or a recording's path."""
    scheme, sep, rest = spec.partition(":")
    if sep and scheme == "wits":
        return open_spec(rest, clock=clock)
    return WitsFileTransport(spec, utc_offset_h)


def open_spec(rest: str, clock: Clock | None = None) -> Transport:
    """``tcp:HOST:PORT`` or ``serial:DEVICE[:BAUD]`` (the part after ``wits:``)."""
    kind, _, where = rest.partition(":")
    if kind == "tcp":
        host, _, port = where.rpartition(":")
        if not host or not port.isdigit():
            raise TransportError(f"wits:{rest}: expected wits:tcp:HOST:PORT")
        return WitsTcpTransport(host, int(port), clock)
    if kind == "serial":
        device, _, baud = where.rpartition(":")
        if not baud.isdigit():  # no baud rate given: the whole rest is the device
            device, baud = where, str(DEFAULT_BAUD)
        if not device:
            raise TransportError(f"wits:{rest}: expected wits:serial:DEVICE[:BAUD]")
        return WitsSerialTransport(device, int(baud), clock)
    raise TransportError(f"wits:{rest}: expected wits:tcp:HOST:PORT or wits:serial:DEVICE[:BAUD]")
