"""What a subscriber missed: a publisher's cache of what it sent, and a subscriber catching up.

A monitor that starts after the tools (or is stopped and started again) would begin each tool
in the middle: the stations sent while it was away lost, the tool's drift tracker started
afresh, its surveys no longer those of the tool processed whole. So every publishing session
keeps what it published (``PublicationCache``: per key, the newest ``HISTORY_FRAMES`` samples of
the mud-pulse frames, a run's worth, and ``HISTORY_BULK`` of the bulky raw channels, pressure
blocks and CAN blocks, ten minutes at a block a second) and answers queries for it, as
Zenoh's publication cache does, with every sample's original timestamp.

A subscriber (``CatchUp``) asks, once it has subscribed, for the history of every stream
(``<rig>/<tool>``) within its subscription, so a tool that has gone quiet (pumps off, or its run
over while its publisher still serves it) is taken in at once, not at a next sample that may
never come. A stream that is not yet held anywhere is taken in at the first live sample seen of
it: one query across the mesh, ``mwd/<rig>/<tool>/**`` within the subscription. Either way the
history comes first, in timestamp order, then the live samples, dropping those the history
already held (the same key and timestamp: Zenoh timestamps are unique per session; the
subscriber is declared before the first query, so a sample published between the two is in one
or both, never in neither). The samples of a stream are then in the order they were published,
nothing is given twice and nothing is lost that the publisher still holds, however long the
subscriber was away. Why not the router's storage: it needs zenohd's storage plugin, and the
publisher is where a tool's history naturally lives and ends with the tool.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

HISTORY_FRAMES = 100_000  # per key: mud-pulse frames are a few thousand a day
HISTORY_BULK = 600  # per key: pressure and CAN blocks, one a second
HISTORY_TIMEOUT_S = 5.0  # for every publisher of a stream to answer


def stream_prefix(key: str) -> str | None:
    """``mwd/<rig>/<tool>`` of a tool's key, None for any other key."""
    parts = key.split("/")
    return "/".join(parts[:3]) if len(parts) >= 4 and parts[0] == "mwd" else None


def order_key(stamp: Any) -> tuple[int, str]:
    """A Zenoh timestamp as a sortable pair: the NTP64 time (lossless) and the session id."""
    time_part, _, zid = str(stamp).partition("/")
    return int(time_part), zid


class PublicationCache:
    """What one session published, per key, served to queries on its streams' prefixes."""

    def __init__(self, session: zenoh.Session, bulk: Callable[[str], bool]) -> None:
        self._session = session
        self._bulk = bulk
        self._lock = threading.Lock()
        self._samples: dict[str, deque[tuple[bytes, Any]]] = {}
        self._queryables: dict[str, Any] = {}

    def add(self, key: str, data: bytes, stamp: Any) -> None:
        with self._lock:
            held = self._samples.get(key)
            if held is None:
                held = deque(maxlen=HISTORY_BULK if self._bulk(key) else HISTORY_FRAMES)
                self._samples[key] = held
            held.append((data, stamp))
        prefix = stream_prefix(key) or key
        if prefix not in self._queryables:
            selector = f"{prefix}/**" if prefix != key else key
            own = zenoh.KeyExpr(selector)
            self._queryables[prefix] = self._session.declare_queryable(
                selector, lambda query: self._reply(query, own)
            )

    def _reply(self, query: Any, own: zenoh.KeyExpr) -> None:
        """The samples of this queryable's own stream that the query asks for: a query across
        streams reaches every stream's queryable, and each must answer only for its own."""
        asked = query.key_expr
        with self._lock:
            held = [
                (k, list(d))
                for k, d in self._samples.items()
                if asked.intersects(k) and own.intersects(k)
            ]
        for key, samples in held:
            for data, stamp in samples:
                query.reply(key, data, timestamp=stamp)

    def close(self) -> None:
        for q in self._queryables.values():
            q.undeclare()
        self._queryables.clear()


@dataclass
class Arrival:
    """One sample as the subscriber's callback took it: its stream and timestamp beside it."""

    stream: str | None  # ``mwd/<rig>/<tool>``, None for a key of no tool
    order: tuple[int, str] | None  # None: no timestamp
    item: Any


@dataclass
class CatchUp:
    """The history of each stream before its live samples, nothing twice (module docstring).

    ``fetch(selector)`` queries the publishers and returns their replies as arrivals.
    """

    fetch: Callable[[str], list[Arrival]]
    duplicates: int = 0
    _from_history: dict[str, set[tuple[int, str]]] = field(default_factory=dict)

    def start(self, selector: str) -> list[Any]:
        """Every stream's history within ``selector`` (the subscription), each in timestamp
        order; those streams are then caught up, their live samples only deduplicated."""
        per_stream: dict[str, list[Arrival]] = {}
        for p in self.fetch(selector):
            if p.stream is not None and p.order is not None:
                per_stream.setdefault(p.stream, []).append(p)
        out: list[Any] = []
        for stream, past in sorted(per_stream.items()):
            past.sort(key=lambda p: p.order or (0, ""))
            self._from_history[stream] = {p.order for p in past if p.order is not None}
            out += [p.item for p in past]
        return out

    def admit(self, a: Arrival) -> list[Any]:
        """What to give on after ``a`` arrived: its stream's history first if it is new."""
        if a.stream is None or a.order is None:
            return [a.item]
        seen = self._from_history.get(a.stream)
        if seen is None:
            past = sorted(
                (p for p in self.fetch(f"{a.stream}/**") if p.order is not None),
                key=lambda p: p.order or (0, ""),
            )
            seen = {p.order for p in past if p.order is not None}
            self._from_history[a.stream] = seen
            out = [p.item for p in past]
            if a.order not in seen:
                out.append(a.item)
            else:
                self.duplicates += 1
            return out
        if a.order in seen:
            self.duplicates += 1
            return []
        return [a.item]
