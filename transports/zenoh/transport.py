"""Zenoh: the mud-pulse keys of mudpulse.md, sessions on explicit endpoints, and a transport.

Keys: ``mwd/<rig>/<tool>/pressure`` (raw standpipe pressure blocks) and
``mwd/<rig>/<tool>/frames/<type>`` (decoded frames, valid or not). As raw frames, they become
channel ``mudpulse/pressure`` or ``mudpulse/<type>`` with stream ``<rig>/<tool>``; any other
key under the subscription becomes channel ``zenoh/<key>``. Beyond mudpulse.md, the pipeline
also carries a tool's raw CAN bus (a rig gateway forwarding it, or the simulated tool): key
``mwd/<rig>/<tool>/can``, each sample a block of CAN frames as an ``mwd.RawCanBlock`` (the
JSON block of the MCAP recordings, :mod:`transports.mcap.format`), received as a
``FrameBlock`` of stream ``<rig>/<tool>`` that keeps the frames' own receive times; a block
that does not parse is kept as raw bytes on the ``unparsed`` channel and counted.

Time: publishers stamp every sample with their session's timestamp (Zenoh's hybrid logical
clock, the publishing host's wall clock), and a frame's ``t_s`` is that stamp (a router stamps
samples that come without one), else the receive time: the time the rig sent it, which is what
a recording keeps and what the monitor's latency is measured from.

Source spec ``zenoh:ENDPOINT[@KEYEXPR]`` (e.g. ``zenoh:tcp/127.0.0.1:7447``, or
``zenoh:tcp/127.0.0.1:7447@mwd/rig1/**``): a client session connected to that endpoint,
subscribed to ``KEYEXPR`` (default ``mwd/**``). Multicast scouting is always off: sessions meet
only where they are told to. ``zenoh:`` alone reads the session config from ``ZENOH_CONFIG``.

History (:mod:`transports.zenoh.history`): a publishing session keeps what it sent and answers
queries for it; a subscribing one takes each tool's history before its live samples, so a
monitor that starts late, or again, loses nothing its tools' publishers still hold.
"""

from __future__ import annotations

import dataclasses
import json
import os
import queue
import re
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import zenoh
from numpy.typing import ArrayLike

from transports.base import FrameBlock, Item, RawFrame, Transport
from transports.errors import RecordingError, TransportError
from transports.frame_json import decode_can_block, encode_can_block
from transports.unparsed import problem_frame
from transports.zenoh.history import (
    HISTORY_TIMEOUT_S,
    Arrival,
    CatchUp,
    PublicationCache,
    order_key,
    stream_prefix,
)

DEFAULT_KEY = "mwd/**"
PRESSURE_CHANNEL = "mudpulse/pressure"
CAN_CHANNEL = "can"


def frames_key(rig: str, tool: str, frame_type: str) -> str:
    return f"mwd/{rig}/{tool}/frames/{frame_type}"


def pressure_key(rig: str, tool: str) -> str:
    return f"mwd/{rig}/{tool}/pressure"


def can_key(rig: str, tool: str) -> str:
    return f"mwd/{rig}/{tool}/can"


def key_to_channel(key: str) -> tuple[str, str]:
    """``(channel, stream)`` of a key: mudpulse frames and pressure by the spec, else generic."""
    parts = key.split("/")
    if len(parts) == 5 and parts[0] == "mwd" and parts[3] == "frames":
        return f"mudpulse/{parts[4]}", f"{parts[1]}/{parts[2]}"
    if len(parts) == 4 and parts[0] == "mwd" and parts[3] == "pressure":
        return PRESSURE_CHANNEL, f"{parts[1]}/{parts[2]}"
    if len(parts) == 4 and parts[0] == "mwd" and parts[3] == "can":
        return CAN_CHANNEL, f"{parts[1]}/{parts[2]}"
    return f"zenoh/{key}", ""


def channel_to_key(channel: str, stream: str) -> str:
    """Inverse of :func:`key_to_channel` for the mud-pulse channels."""
    rig, _, tool = stream.partition("/")
    if not rig or not tool:
        raise TransportError(f"stream {stream!r} is not RIG/TOOL")
    if channel == PRESSURE_CHANNEL:
        return pressure_key(rig, tool)
    if channel == CAN_CHANNEL:
        return can_key(rig, tool)
    if channel.startswith("mudpulse/"):
        return frames_key(rig, tool, channel.removeprefix("mudpulse/"))
    if channel.startswith("zenoh/"):
        return channel.removeprefix("zenoh/")
    raise TransportError(f"channel {channel!r} has no Zenoh key")


def pressure_block(t_start_s: float, rate_hz: float, pressure_psi: ArrayLike) -> bytes:
    """One raw pressure block as published: start time, sample rate and the samples (psi)."""
    p = np.asarray(pressure_psi, dtype=np.float64)
    doc = {"t_start_s": t_start_s, "rate_hz": rate_hz, "pressure_psi": np.round(p, 3).tolist()}
    return json.dumps(doc, separators=(",", ":")).encode()


# where a peer or router listens when not told: this host only (Zenoh's own default is every
# interface, tcp/[::]; a rig network is reached by naming the endpoint with --listen)
DEFAULT_LISTEN = {"peer": ("tcp/127.0.0.1:0",), "router": ("tcp/127.0.0.1:7447",)}


def session_config(
    connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "client"
) -> zenoh.Config:
    """A session config on explicit endpoints only (no multicast scouting); a peer or router
    not told where to listen listens on 127.0.0.1 (``DEFAULT_LISTEN``)."""
    if not connect and not listen and os.environ.get("ZENOH_CONFIG"):
        cfg = zenoh.Config.from_env()
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps(mode))
        listen = listen or DEFAULT_LISTEN.get(mode, ())
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return cfg


def open_session(
    connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "client"
) -> zenoh.Session:
    try:
        return zenoh.open(session_config(connect, listen, mode))
    except zenoh.ZError as exc:  # bad endpoint, address in use, nobody listening
        where = ", ".join([*connect, *listen]) or "ZENOH_CONFIG"
        why = str(exc).split(" at /", 1)[0]  # drop the Rust source location
        raise TransportError(f"cannot open a Zenoh {mode} session on {where}: {why}") from None


class ZenohTransport(Transport):
    """Subscribes to a key expression and yields every sample as a :class:`RawFrame`.

    ``send`` publishes a raw frame back at the key of its channel and stream (``send_block``
    a block of CAN frames), so the decoder process and the pipeline use the same class.
    Samples are queued by Zenoh's callback thread and never dropped; publishers block rather
    than drop when the link is congested. ``history`` (default on): a publisher keeps what it
    sent for subscribers that come late, a subscriber takes each tool's history first.
    ``quiet_s``: at most every that many seconds, when nothing is waiting, ``receive_batch``
    hands over nothing at once (the runtime's quiet moment: its sinks do their periodic work
    between frames, not on one; None, the default: never).
    """

    scheme = "zenoh"

    def __init__(
        self,
        connect: Sequence[str] = (),
        key_expr: str = DEFAULT_KEY,
        *,
        listen: Sequence[str] = (),
        mode: str = "client",
        subscribe: bool = True,
        history: bool = True,
    ) -> None:
        self.connect, self.listen, self.mode = tuple(connect), tuple(listen), mode
        self.key_expr = key_expression(key_expr)
        self._subscribe = subscribe
        self._history = history
        self._queue: queue.SimpleQueue[Arrival] = queue.SimpleQueue()
        self._ready: deque[Item] = deque()  # admitted, not yet taken
        self._pending: list[RawFrame] = []
        self._session: zenoh.Session | None = None
        self._subscriber: Any = None
        self._publishers: dict[str, Any] = {}
        self._cache: PublicationCache | None = None
        self._catch_up = CatchUp(self._fetch) if history else None
        self._closed = False
        self.quiet_s: float | None = None
        self._t_quiet = time.monotonic()

    @property
    def duplicates(self) -> int:
        """Live samples dropped because a tool's history had already given them."""
        return 0 if self._catch_up is None else self._catch_up.duplicates

    def open(self) -> None:
        if self._session is not None:
            return
        self._session = open_session(self.connect, self.listen, self.mode)
        if self._history:
            self._cache = PublicationCache(self._session, _bulky)
        if self._subscribe:
            self._subscriber = self._session.declare_subscriber(self.key_expr, self._on_sample)
            if self._catch_up is not None:
                self._ready.extend(self._catch_up.start(self.key_expr))

    def _on_sample(self, sample: Any) -> None:
        key = str(sample.key_expr)
        try:
            self._queue.put(self._arrival(key, sample))
        except Exception as exc:  # an exception here would lose the sample inside zenoh
            raw = bytes(sample.payload.to_bytes())
            item = problem_frame(time.time(), key, "unreadable", repr(exc), text=repr(raw[:80]))
            self._queue.put(Arrival(None, None, item))

    def _arrival(self, key: str, sample: Any) -> Arrival:
        stamp = sample.timestamp
        order = order_key(stamp) if stamp is not None else None
        return Arrival(stream_prefix(key), order, self._take(key, sample))

    def _take(self, key: str, sample: Any) -> Item:
        channel, stream = key_to_channel(key)
        payload = sample.payload.to_bytes()
        stamp = sample.timestamp
        t_s = stamp.get_time_as_ntp64().as_secs_f64() if stamp is not None else time.time()
        if channel == CAN_CHANNEL:
            try:
                block = decode_can_block(payload)
            except RecordingError as exc:
                return problem_frame(
                    t_s, key, "unreadable", str(exc), text=repr(payload[:80]), stream=stream
                )
            return dataclasses.replace(block, stream=stream, channel=CAN_CHANNEL)
        return RawFrame(t_s, channel, payload, stream=stream)

    def _fetch(self, selector: str) -> list[Arrival]:
        """Every publisher's history of ``selector``, within the subscription."""
        assert self._session is not None
        wanted = zenoh.KeyExpr(self.key_expr)
        replies = self._session.get(
            selector,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=HISTORY_TIMEOUT_S,
        )
        out = []
        for reply in replies:
            sample = reply.ok
            if sample is None or not wanted.intersects(sample.key_expr):
                continue
            key = str(sample.key_expr)
            try:
                out.append(self._arrival(key, sample))
            except Exception:  # the live copy of a sample that does not convert is reported
                continue
        return out

    def _get(self, timeout_s: float | None) -> Item | None:
        while not self._ready:
            try:
                a = self._queue.get(timeout=timeout_s) if timeout_s else self._queue.get_nowait()
            except queue.Empty:
                return None
            self._ready.extend(self._catch_up.admit(a) if self._catch_up is not None else [a.item])
        return self._ready.popleft()

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        if self._closed:
            return None
        self.open()
        if not self._pending:
            item = self._get(timeout_s)
            if item is None:
                return None
            self._pending = item.frames() if isinstance(item, FrameBlock) else [item]
        return self._pending.pop(0) if self._pending else None

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        """Whatever has arrived (CAN blocks as they came, one item each), up to ``max_frames``;
        nothing at once at a quiet moment (``quiet_s``)."""
        if self._closed:
            return []
        self.open()
        if self._quiet():
            return []
        out: list[Item] = list(self._pending)
        self._pending = []
        if not out:
            first = self._get(timeout_s)
            if first is None:
                return []
            out.append(first)
        n = sum(len(i) if isinstance(i, FrameBlock) else 1 for i in out)
        while n < max_frames:
            item = self._get(0.0)
            if item is None:
                break
            out.append(item)
            n += len(item) if isinstance(item, FrameBlock) else 1
        return out

    def _quiet(self) -> bool:
        """Whether this call is a quiet moment (``quiet_s``): due, and nothing waiting."""
        if self.quiet_s is None or time.monotonic() - self._t_quiet < self.quiet_s:
            return False
        if self._pending or self._ready or not self._queue.empty():
            return False
        self._t_quiet = time.monotonic()
        return True

    @property
    def at_end(self) -> bool:
        """A live subscription ends only when closed."""
        return self._closed

    def send(self, frame: RawFrame) -> None:
        if frame.channel == CAN_CHANNEL:
            self.send_block(FrameBlock.from_frames([frame]))
            return
        self.publish(channel_to_key(frame.channel, frame.stream), frame.data)

    def send_block(self, block: FrameBlock) -> None:
        """A block of CAN frames of one tool (``block.stream`` is ``<rig>/<tool>``)."""
        self.publish(channel_to_key(CAN_CHANNEL, block.stream), encode_can_block(block))

    def _publisher(self, key: str) -> Any:
        self.open()
        assert self._session is not None
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )
            self._publishers[key] = pub
        return pub

    def publish(self, key: str, data: bytes) -> None:
        assert self._session is not None or not self._closed
        pub = self._publisher(key)
        assert self._session is not None
        stamp = self._session.new_timestamp()
        if self._cache is not None:
            self._cache.add(key, data, stamp)
        pub.put(data, timestamp=stamp)

    def matched(self, key: str) -> bool:
        """Whether any subscriber is interested in ``key`` yet (publish nothing until then)."""
        return bool(self._publisher(key).matching_status.matching)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._session is not None:
            for pub in self._publishers.values():
                pub.undeclare()
            if self._subscriber is not None:
                self._subscriber.undeclare()
            if self._cache is not None:
                self._cache.close()
            self._session.close()  # type: ignore[no-untyped-call]
            self._session = None


def _bulky(key: str) -> bool:
    """Raw pressure and CAN blocks: a publisher keeps less of them (``HISTORY_BULK``)."""
    return key_to_channel(key)[0] in (PRESSURE_CHANNEL, CAN_CHANNEL)


def key_expression(text: str) -> str:
    """A key expression as Zenoh takes it, ``*`` within a chunk written as a shell glob.

    ``mwd/rig-0*/**`` (the rigs whose names start with rig-0) is Zenoh's ``mwd/rig-0$*/**``:
    a lone ``*`` or ``**`` is a whole chunk, ``$*`` is any part of one.
    """
    chunks = [c if c in ("*", "**") else re.sub(r"(?<!\$)\*", "$*", c) for c in text.split("/")]
    key = "/".join(chunks)
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        why = str(exc).split(" at /", 1)[0]
        raise TransportError(f"{text!r} is not a Zenoh key expression: {why}") from None
    return key


def parse_spec(rest: str) -> tuple[list[str], str]:
    """``ENDPOINT[,ENDPOINT...][@KEYEXPR]`` -> endpoints, key expression."""
    endpoints, _, key = rest.partition("@")
    return [e for e in endpoints.split(",") if e], key_expression(key or DEFAULT_KEY)


def open_spec(rest: str) -> ZenohTransport:
    """The transport of a ``zenoh:ENDPOINT[@KEYEXPR]`` spec, its session open."""
    connect, key = parse_spec(rest)
    t = ZenohTransport(connect, key)
    t.open()
    return t
