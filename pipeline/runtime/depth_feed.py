"""The rig's link as the commands open it: the depth feed beside a tool's source (``--depth``)
and the surveys out (``--wits-out``)."""

from __future__ import annotations

from pathlib import Path

from estimators.errors import InputError
from pipeline.runtime.context import WellDepth
from pipeline.runtime.sinks.base import Sink
from transports.base import Transport
from transports.errors import TransportError
from transports.wits import Clock, WithDepth, open_depth


def open_rig(
    source: Transport,
    depth: WellDepth,
    wits_out: str | None,
    command: str,
    clock: Clock | None = None,
) -> tuple[Transport, list[Sink]]:
    """``source`` with the depth feed ``depth.feed`` beside it (``source`` itself if none), and
    the ``--wits-out`` sink (none if not asked for). A feed or a destination that cannot be
    opened is bad input, naming the flag.

    ``clock``: what a live feed's lines are stamped with on arrival (the wall clock unless
    given: the simulated rig's logger clock for the built-in run).
    """
    from pipeline.runtime.sinks.wits_out import WitsOutSink  # noqa: PLC0415 - a cycle otherwise

    sinks: list[Sink] = []
    try:
        if depth.feed is not None:
            feed = open_depth(depth.feed, utc_offset_h=depth.utc_offset_h, clock=clock)
            source = WithDepth(source, feed)
        if wits_out is not None:
            sinks.append(WitsOutSink(wits_out, command))
    except TransportError as exc:
        raise InputError(str(exc)) from None
    return source, sinks


def recorded_depth(path: Path) -> tuple[str, dict[str, str]] | None:
    """An MCAP recording's own depth feed: its ``/wits/`` channel and the ``mwd.depth``
    metadata it was recorded with (empty if none), or None (no feed, or not an MCAP file)."""
    if path.suffix.lower() != ".mcap":
        return None
    from mcap.exceptions import McapError  # noqa: PLC0415
    from mcap.reader import make_reader  # noqa: PLC0415

    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                return None
            topics = sorted(
                c.topic for c in summary.channels.values() if c.topic.startswith("/wits/")
            )
            if not topics:
                return None
            meta = next((m.metadata for m in reader.iter_metadata() if m.name == "mwd.depth"), {})
            return f"{path}:{topics[0]}", dict(meta)
    except (McapError, OSError, ValueError):  # a cut file: the replay says what is wrong with it
        return None
