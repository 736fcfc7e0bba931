"""A live CAN bus through python-can: ``can:INTERFACE:CHANNEL`` (cli.md).

Any python-can interface: ``can:socketcan:can0``, ``can:slcan:/dev/ttyACM0``,
``can:virtual:bench``, ``can:pcan:PCAN_USBBUS1`` ... Keyword arguments for the interface follow
a ``?``: ``can:slcan:/dev/ttyACM0?bitrate=500000&sleep_after_open=0``. Leaving parts out lets
python-can's own configuration fill them in (``~/can.conf``, ``can.ini``, the ``CAN_INTERFACE``
/ ``CAN_CHANNEL`` / ``CAN_CONFIG`` environment variables): ``can:`` takes everything from there,
``can:socketcan`` only the channel; ``?context=NAME`` picks a section of the config file.
``?stream=NAME`` names the tool on this bus (default: the channel python-can reports, if any).
``?batch_s=S`` gathers frames for up to S seconds after the first (default 0.2), ``?gap_s=G``
stops gathering sooner, once the bus has been quiet G seconds (default: never). A gather also
ends at a frame that closes a sample (can.md: AUX), once the frames already waiting are taken:
nothing more of that sample is to come, so a live sample goes on without waiting out the gap.
``?quiet_s=Q``: at most every Q seconds, when no frame is waiting, a gather hands over nothing
at once (the runtime's quiet moment: its sinks do their periodic work between frames, not on
one; default: never).
"""

from __future__ import annotations

import contextlib
import time
from typing import Any

import can

from transports.base import FrameBlock, Item, RawFrame, Transport
from transports.can.candump import BlockBuilder, stream_name
from transports.can.dbc import mwd_database
from transports.can.logs import message_fields, to_message
from transports.errors import TransportError

_OUR_KEYS = ("stream", "context", "batch_s", "gap_s", "quiet_s")


def _value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_can_spec(rest: str) -> tuple[str | None, str | None, dict[str, Any]]:
    """``INTERFACE:CHANNEL?k=v&...`` -> (interface or None, channel or None, keyword arguments)."""
    body, _, query = rest.partition("?")
    interface, _, channel = body.partition(":")
    kwargs: dict[str, Any] = {}
    for pair in filter(None, query.split("&")):
        key, eq, value = pair.partition("=")
        if not eq or not key:
            raise TransportError(f"can:{rest}: option {pair!r} is not KEY=VALUE")
        kwargs[key] = _value(value)
    return (interface or None if interface != "default" else None), (channel or None), kwargs


class _ReadAhead:
    """A serial port whose ``read`` takes every byte waiting in one call and hands them out
    from a buffer. python-can's slcan bus reads its port a byte at a time (``read(1)``, some
    30 system calls a frame, about a millisecond a sample at 100 Hz); through this the bytes,
    their order and the port's timeouts are the same. Everything else is the port's own."""

    def __init__(self, port: Any) -> None:
        self._port = port
        self._buffer = bytearray()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._port, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("_port", "_buffer"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._port, name, value)

    @property
    def in_waiting(self) -> int:
        return len(self._buffer) + int(self._port.in_waiting)

    def read(self, size: int = 1) -> bytes:
        if len(self._buffer) < size:
            waiting = int(self._port.in_waiting)
            self._buffer += self._port.read(max(size - len(self._buffer), waiting))
        out = bytes(self._buffer[:size])
        del self._buffer[:size]
        return out

    def reset_input_buffer(self) -> None:
        self._buffer.clear()
        self._port.reset_input_buffer()


class CanBusTransport(Transport):
    """Frames from (and to) a python-can bus. Receive times are the bus's timestamps."""

    scheme = "can"

    def __init__(self, rest: str = "") -> None:
        self.spec = f"can:{rest}"
        interface, channel, kwargs = parse_can_spec(rest)
        ours = {k: kwargs.pop(k) for k in _OUR_KEYS if k in kwargs}
        self.stream_override: str | None = ours.get("stream")
        self.batch_s = float(ours.get("batch_s", 0.2))
        self.gap_s = float(ours.get("gap_s", self.batch_s))
        self.quiet_s: float | None = float(ours["quiet_s"]) if "quiet_s" in ours else None
        self._t_quiet = time.monotonic()
        self._held: can.Message | None = None  # read to see that one had come, not yet taken
        try:
            self.bus = can.Bus(
                channel=channel,
                interface=interface,
                config_context=ours.get("context"),
                **kwargs,
            )
        except (can.CanError, ValueError, OSError, ImportError, KeyError, TypeError) as exc:
            # named without its options: the bus is the interface and channel the user gave
            where = "can:" + rest.partition("?")[0]
            raise TransportError(f"{where}: cannot open the bus: {exc}") from None
        port = getattr(self.bus, "serialPortOrig", None)  # an slcan adapter's serial port
        self._port = None if port is None else _ReadAhead(port)
        if self._port is not None:
            setattr(self.bus, "serialPortOrig", self._port)  # noqa: B010 - not in BusABC
        self._closing_id = mwd_database()["AUX"].frame_id
        self._closed = False

    def _stream(self, msg: can.Message) -> str:
        return (
            self.stream_override if self.stream_override is not None else stream_name(msg.channel)
        )

    def _recv(self, timeout_s: float | None) -> can.Message | None:
        if self._closed:
            return None
        if self._held is not None:
            msg, self._held = self._held, None
            return msg
        try:
            return self.bus.recv(timeout=timeout_s)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportError(f"{self.spec}: receive failed: {exc}") from None

    def _come(self) -> can.Message | None:
        """A frame that has come already, read without waiting for one (None: none has). On
        an slcan adapter only where its port holds bytes: its read would otherwise block for
        the port's timeout, a millisecond, to find none; other buses answer at once."""
        if self._port is not None and self._held is None and self._port.in_waiting == 0:
            return None
        return self._recv(0.0)

    def _quiet(self) -> bool:
        """Whether this gather is a quiet moment (``quiet_s``): due, and no frame waiting."""
        if self.quiet_s is None or time.monotonic() - self._t_quiet < self.quiet_s:
            return False
        self._held = self._come()
        if self._held is not None:
            return False
        self._t_quiet = time.monotonic()
        return True

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        msg = self._recv(timeout_s)
        if msg is None:
            return None
        t_s, can_id, payload, _ = message_fields(msg)
        return RawFrame(t_s, "can", payload, can_id, self._stream(msg))

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        """Frames for up to ``batch_s`` after the first one, or until the bus has been quiet
        ``gap_s``, or up to a frame that closes a sample and what is waiting behind it: blocks,
        one per stream; nothing at once at a quiet moment (``quiet_s``).

        Gathering a fraction of a second keeps blocks (and recorded messages) a useful size on
        a slow bus without adding latency a driller would notice; a gap ends the gather at the
        end of what the tool sent together (a sample's frames), not later, and the frame that
        closes a sample ends it at once when nothing else has come.
        """
        if self._quiet():
            return []
        first = self._recv(timeout_s)
        if first is None:
            return []
        builders: dict[str, BlockBuilder] = {}
        order: list[str] = []
        deadline = time.monotonic() + self.batch_s
        msg: can.Message | None = first
        n = 0
        while msg is not None:
            stream = self._stream(msg)
            b = builders.get(stream)
            if b is None:
                b = builders[stream] = BlockBuilder(stream)
                order.append(stream)
            t_s, can_id, payload, flags = message_fields(msg)
            b.add(t_s, can_id, payload, flags, -1)
            n += 1
            remaining = deadline - time.monotonic()
            if n >= max_frames or remaining <= 0:
                break
            if can_id == self._closing_id:  # the sample is whole: only what is there already
                msg = self._come()
            else:
                msg = self._recv(min(remaining, self.gap_s))
        out: list[Item] = []
        for s in order:
            block = builders[s].build()
            out.append(FrameBlock(block.t_s, block.can_id, block.dlc, block.data, block.flags, s))
        return out

    def send(self, frame: RawFrame) -> None:
        try:
            self.bus.send(to_message(frame))
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportError(f"{self.spec}: send failed: {exc}") from None

    def send_block(self, block: FrameBlock) -> None:
        for f in block.frames():
            self.send(f)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            # an adapter that went away cannot be told to close its channel: nothing to do
            with contextlib.suppress(can.CanError, OSError):
                self.bus.shutdown()
