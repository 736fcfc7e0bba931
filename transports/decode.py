"""The decoding stage: raw frames in, samples and station readings out, problems counted.

Each kind of raw frame has a decoder registered by channel prefix (``"can"``, ``"mudpulse/"``,
in :mod:`transports.registry`: a decoder's module is imported when its channel first comes by);
the runtime hands every block of frames to the decoder of its channel. A decoder never raises
on bad frames: it counts them in ``Decoded.problems`` (the raw frames are already recorded).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

from estimators.core.samples import Samples
from estimators.core.stations import StationReading
from transports import registry
from transports.base import RawFrame


@dataclass(frozen=True)
class FrameProblem:
    """A frame that could not be used: where it was (time, index) and what was wrong."""

    t_s: float
    what: str  # short class: "unknown_id", "dlc", "range", "crc", "timing", "lost" ...
    detail: str = ""
    index: int = -1  # position in the source (frame number, line), -1 if not known


@dataclass(frozen=True)
class Event:
    """Something worth a line in the log and a message on the events channel.

    ``kind``: ``"tool"`` (identity seen or changed), ``"rate"`` (sample rate changed),
    ``"station"``, ``"survey"``, ``"warning"``, ``"problems"`` ... ``data`` is JSON-able.
    """

    t_s: float
    kind: str
    text: str
    stream: str = ""
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class Decoded:
    """What one block of frames decoded into.

    ``counters`` are the counts of this block only (the runtime adds them up); ``problems``
    may be capped by the decoder (the counters never are); ``events`` report what changed
    (tool identity, sample rate). Times are on the source's clock, as the frames' ``t_s``.
    """

    samples: Samples = field(default_factory=Samples.empty)
    stations: list[StationReading] = field(default_factory=list)
    problems: list[FrameProblem] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)


class Decoder(Protocol):
    """Stateful across blocks (a sample may straddle two blocks); one instance per stream."""

    def decode(self, frames: Sequence[RawFrame]) -> Decoded: ...

    def flush(self) -> Decoded:
        """Whatever is held back at the end of input."""
        ...


DecoderFactory = Callable[[str], Decoder]  # stream -> a fresh decoder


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


def decoder_for(channel: str, stream: str) -> Decoder | None:
    """A new decoder for a channel (longest registered prefix wins), or None if none fits."""
    best = decoder_key(channel)
    return None if best is None else cast(DecoderFactory, registry.load("decoder", best))(stream)
