"""An in-memory transport for tests, as httpx's ``MockTransport``: frames from a list or a queue."""

from __future__ import annotations

import queue
from collections.abc import Iterable

from transports.base import RawFrame, Transport

_NAMED: dict[str, MemoryTransport] = {}


class MemoryTransport(Transport):
    """Frames handed in by the test: a finite list (``at_end`` when drained), or live via ``send``.

    ``MemoryTransport.named("bench")`` returns one shared instance per name, so that a writer and
    a reader in the same process meet, as python-can's ``virtual`` bus does.
    """

    scheme = "memory"

    def __init__(self, frames: Iterable[RawFrame] = (), *, live: bool = False) -> None:
        self._queue: queue.SimpleQueue[RawFrame] = queue.SimpleQueue()
        for f in frames:
            self._queue.put(f)
        self._live = live
        self._closed = False
        self.sent: list[RawFrame] = []

    @classmethod
    def named(cls, name: str) -> MemoryTransport:
        if name not in _NAMED or _NAMED[name]._closed:
            _NAMED[name] = cls(live=True)
        return _NAMED[name]

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        if self._closed:
            return None
        try:
            if self._live:
                return self._queue.get(timeout=timeout_s) if timeout_s else self._queue.get_nowait()
            return self._queue.get_nowait()
        except queue.Empty:
            return None

    @property
    def at_end(self) -> bool:
        return self._closed or (not self._live and self._queue.empty())

    def send(self, frame: RawFrame) -> None:
        self.sent.append(frame)
        self._queue.put(frame)

    def close(self) -> None:
        self._closed = True
