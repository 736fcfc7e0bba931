"""The one small interface every transport implements, and the registry of transports by name.

Modelled on python-can's ``BusABC`` (a registry of interfaces opened by name) and httpx's
``BaseTransport`` (with an in-memory ``MockTransport`` for tests): a transport is opened, yields
timestamped raw frames from ``receive(timeout_s)`` until its input ends, and is closed; it is a
context manager and an iterator. Decoding raw frames into samples is a separate stage.

A source spec is ``SCHEME:REST`` (cli.md): ``can:INTERFACE:CHANNEL``, ``zenoh:ENDPOINT``,
``memory:NAME``; a file path opens the transport registered for its suffix.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import ClassVar, Self

from estimators.errors import TransportError


@dataclass(frozen=True)
class RawFrame:
    """One unit of raw telemetry exactly as it arrived, before anything can reject it.

    Attributes
    ----------
    t_s : receive time in seconds on the source's clock (log timestamp, wall clock)
    channel : what kind of bytes: ``"can"``, ``"mudpulse/survey"``, ``"mudpulse/pressure"`` ...
    data : the bytes (a CAN payload, a JSON document, a packed block)
    can_id : CAN arbitration id, or -1 for non-CAN frames
    stream : which tool the frame belongs to (e.g. ``"can0"``, ``"rig1/tool7"``); "" if one tool
    """

    t_s: float
    channel: str
    data: bytes
    can_id: int = -1
    stream: str = ""


class Transport(ABC):
    """A source of raw frames (and, where the medium allows, a sink: ``send``)."""

    scheme: ClassVar[str] = ""

    def open(self) -> None:  # noqa: B027 - optional hook, most transports open in __init__
        """Acquire the medium (bus, session, file). Idempotent."""

    def close(self) -> None:  # noqa: B027
        """Release the medium. Idempotent; after it ``receive`` returns None."""

    @abstractmethod
    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        """The next frame, or None if none arrived within ``timeout_s`` or the input ended."""

    @property
    def at_end(self) -> bool:
        """True once a finite input (a file, a list) has no more frames. Live media never end."""
        return False

    def send(self, frame: RawFrame) -> None:
        raise TransportError(f"the {self.scheme or type(self).__name__} transport cannot send")

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __iter__(self) -> Iterator[RawFrame]:
        """Every frame until the input ends (for live media: until closed)."""
        while True:
            frame = self.receive(timeout_s=0.1)
            if frame is not None:
                yield frame
            elif self.at_end:
                return


Opener = Callable[[str], Transport]
_SCHEMES: dict[str, Opener] = {}
_SUFFIXES: dict[str, Opener] = {}


def register(
    scheme: str | None = None, suffixes: tuple[str, ...] = ()
) -> Callable[[Opener], Opener]:
    """Register an opener for ``scheme:REST`` specs and/or file suffixes (``".mcap"``)."""

    def deco(opener: Opener) -> Opener:
        if scheme:
            _SCHEMES[scheme] = opener
        for suffix in suffixes:
            _SUFFIXES[suffix.lower()] = opener
        return opener

    return deco


def schemes() -> list[str]:
    return sorted(_SCHEMES)


def open_transport(spec: str) -> Transport:
    """Open a source from its spec (``can:virtual:bench``, ``zenoh:tcp/...``, ``run.mcap``)."""
    scheme, sep, rest = spec.partition(":")
    if sep and scheme in _SCHEMES:
        return _SCHEMES[scheme](rest)
    suffix = "".join(Path(spec).suffixes[-1:]).lower()
    if suffix in _SUFFIXES:
        return _SUFFIXES[suffix](spec)
    known = ", ".join(f"{s}:..." for s in schemes()) or "none registered"
    raise TransportError(
        f"no transport for {spec!r} (known: {known}; or a recording file with "
        f"suffix {', '.join(sorted(_SUFFIXES)) or '-'})"
    )
