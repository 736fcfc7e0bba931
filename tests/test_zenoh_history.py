"""A subscriber that comes late takes what the publishers still hold, at once.

Real Zenoh sessions on loopback: a router session stands in for zenohd, one client publishes
two tools' mud-pulse frames, another subscribes afterwards. The late subscriber must have every
frame of every tool within its key expression, in the order published, before any new sample
arrives (a tool whose run is over sends none), then the live ones, nothing twice.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from tests.zenoh_mesh import free_endpoint
from transports.base import RawFrame
from transports.zenoh.transport import ZenohTransport, open_session

CHANNEL = "mudpulse/survey"
WAIT_S = 10.0  # for a sample to cross the loopback router on a loaded machine


@pytest.fixture
def endpoint() -> Iterator[str]:
    ep = free_endpoint()
    session = open_session([], listen=[ep], mode="router")
    try:
        yield ep
    finally:
        session.close()  # type: ignore[no-untyped-call]


def _take(sub: ZenohTransport, n: int) -> list[RawFrame]:
    got: list[RawFrame] = []
    deadline = time.monotonic() + WAIT_S
    while len(got) < n and time.monotonic() < deadline:
        frame = sub.receive(timeout_s=0.1)
        if frame is not None:
            got.append(frame)
    return got


def _payloads(frames: list[RawFrame]) -> list[tuple[str, bytes]]:
    return [(f.stream, f.data) for f in frames]


def test_a_late_subscriber_has_every_tool_at_once_then_the_live_samples(endpoint: str) -> None:
    pub = ZenohTransport([endpoint], subscribe=False)
    pub.open()
    sent = [
        (stream, f"{stream} frame {i}".encode())
        for i in range(5)
        for stream in ("rig-0/tool-a", "rig-0/tool-b", "rig-1/tool-c")
    ]
    for stream, data in sent:
        pub.send(RawFrame(0.0, CHANNEL, data, stream=stream))
    sub = ZenohTransport([endpoint], key_expr="mwd/rig-0*/**")
    try:
        sub.open()
        mine = [s for s in sent if s[0].startswith("rig-0/")]
        history = _take(sub, len(mine))
        got = _payloads(history)
        # per tool in the order published; the tools one after the other
        assert sorted(got) == sorted(mine)
        for stream in ("rig-0/tool-a", "rig-0/tool-b"):
            assert [d for s, d in got if s == stream] == [d for s, d in mine if s == stream]
        assert sub.receive(timeout_s=0.5) is None, "rig-1 is not within the key expression"

        live = [("rig-0/tool-a", b"after"), ("rig-0/tool-d", b"a new tool")]
        for stream, data in live:
            pub.send(RawFrame(0.0, CHANNEL, data, stream=stream))
        assert _payloads(_take(sub, len(live))) == live
        assert sub.receive(timeout_s=0.5) is None, "nothing twice"
    finally:
        sub.close()
        pub.close()


def test_a_subscriber_with_history_off_takes_only_live_samples(endpoint: str) -> None:
    pub = ZenohTransport([endpoint], subscribe=False)
    pub.open()
    pub.send(RawFrame(0.0, CHANNEL, b"before", stream="rig-0/tool-a"))
    sub = ZenohTransport([endpoint], history=False)
    try:
        sub.open()
        assert sub.receive(timeout_s=1.0) is None
    finally:
        sub.close()
        pub.close()
