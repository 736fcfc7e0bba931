"""The decoding stage: raw frames in, samples and station readings out, problems counted.

Each kind of raw frame has a decoder registered by channel prefix (``"can"``, ``"mudpulse/"``,
in :mod:`transports.registry`: a decoder's module is imported when its channel first comes by);
the runtime hands every block of frames to the decoder of its channel. A decoder never raises
on bad frames: it counts them in ``Decoded.problems`` (the raw frames are already recorded).

Time bases, one per type, never both under one name: raw frames (``RawFrame``, ``FrameBlock``)
carry the source's clock (a log's timestamps, a bus's wall clock); everything a decoder makes
(samples, station readings, events, problems) is in seconds since the run's first message
(``time_s`` of conventions.md) from the moment it is made. A decoder is told that first message's
time on the source's clock (``t0_s``) when it is created, and subtracts it from the source-clock
time of whatever it makes, so that nothing downstream ever sees a source-clock time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, cast

from estimators.core.samples import Samples
from estimators.core.stations import StationReading
from transports import registry
from transports.base import RawFrame


class EventKind(StrEnum):
    """What an :class:`Event` reports; a ``StrEnum``, so text and JSON show the value."""

    TOOL = "tool"  # the tool's identity seen or changed (or a calibration chosen for it)
    RATE = "rate"  # its sample rate changed
    SURVEY = "survey"  # a station surveyed
    WARNING = "warning"  # something a person should know (a serial mismatch, a rejected survey)
    DRIFT = "drift"  # drift tracking did not learn from a station (frozen)
    BHA = "bha"  # the drift tracker took a new BHA the run was told of (--bha-change)
    PAIR = "pair"  # a second shot's pair with its first was rejected (--second-shots)
    SHOCK = "shock"  # a shock episode in the samples, or a mud-pulse SHOCK frame
    ALERT = "alert"  # the doctor's impact and judgement alerts
    TOOLFACE = "toolface"  # a mud-pulse TOOLFACE frame


@dataclass(frozen=True)
class ToolIdentity:
    """What the tool says it is (CAN TOOL_ID, once a second)."""

    serial: int
    fw_version: int
    rate_hz: int


@dataclass(frozen=True)
class FrameProblem:
    """A frame that could not be used: where it was (time, index) and what was wrong.

    ``t_s``: seconds since the run's first message (the frame's source-clock time less ``t0_s``).
    """

    t_s: float
    what: str  # short class: "unknown_id", "dlc", "range", "crc", "timing", "lost" ...
    detail: str = ""
    index: int = -1  # position in the source (frame number, line), -1 if not known


@dataclass(frozen=True)
class Event:
    """Something worth a line in the log and a message on the events channel.

    ``t_s``: seconds since the run's first message. ``data`` is JSON-able: the message's body.
    """

    t_s: float
    kind: EventKind
    text: str
    stream: str = ""
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DepthReading:
    """One reading of the rig's depth feed (WITS record 01), as the feed gave it.

    ``t_s``: seconds since the run's first message; ``bit_depth``, ``hole_depth``: measured
    depths in the feed's units (metres unless the run says feet; NaN where not sent);
    ``index``: its line in the feed; ``clock``: ``record`` (timed by the record's own date and
    time, read as UTC) or ``arrival`` (it had neither: timed by its arrival).
    """

    t_s: float
    bit_depth: float
    hole_depth: float
    index: int = -1
    clock: str = "record"


@dataclass
class Decoded:
    """What one block of frames decoded into, every time in seconds since the run's first message.

    ``counters`` are the counts of this block only (the runtime adds them up); ``problems``
    may be capped by the decoder (the counters never are); ``events`` report what changed
    (tool identity, sample rate); ``tool`` is the tool's identity as of the end of the block
    where the block changed it (else None). ``depths`` is None from a tool's decoder and a
    list from the rig's depth feed's (WITS): those readings are the run's, not a tool's.
    """

    samples: Samples = field(default_factory=Samples.empty)
    stations: list[StationReading] = field(default_factory=list)
    problems: list[FrameProblem] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    tool: ToolIdentity | None = None
    depths: list[DepthReading] | None = None


class Decoder(Protocol):
    """Stateful across blocks (a sample may straddle two blocks); one instance per stream."""

    def decode(self, frames: Sequence[RawFrame]) -> Decoded: ...

    def flush(self) -> Decoded:
        """Whatever is held back at the end of input."""
        ...


class DecoderFactory(Protocol):
    """A fresh decoder for one stream of a run whose first message was at ``t0_s`` (source
    clock): the decoder's output is in seconds since then."""

    def __call__(self, stream: str, *, t0_s: float) -> Decoder: ...


def register_decoder(channel_prefix: str) -> Callable[[DecoderFactory], DecoderFactory]:
    """Register a decoder factory for channels starting with ``channel_prefix``.

    For decoders of other layers (tests); the layer's own are named in
    :mod:`transports.registry` and imported when first used.
    """

    def deco(factory: DecoderFactory) -> DecoderFactory:
        registry.add("decoder", channel_prefix, factory)
        return factory

    return deco


def decoder_key(channel: str) -> str | None:
    """The registered prefix that decodes ``channel`` (longest wins), or None.

    The runtime keeps one decoder per (key, stream): all channels of one prefix and one tool
    (``mudpulse/survey``, ``mudpulse/shock`` ...) share a decoder. Nothing is imported.
    """
    return max(
        (p for p in registry.names("decoder") if channel.startswith(p)), key=len, default=None
    )


def decoder_for(channel: str, stream: str, *, t0_s: float) -> Decoder | None:
    """A new decoder for a channel (longest registered prefix wins), or None if none fits.

    ``t0_s``: the run's first message on the source's clock (see the module docstring).
    """
    best = decoder_key(channel)
    factory = cast(DecoderFactory, registry.load("decoder", best)) if best is not None else None
    return None if factory is None else factory(stream, t0_s=t0_s)
