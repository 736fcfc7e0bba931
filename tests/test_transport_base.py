"""The transport interface: registry, context manager, iteration to the end of input."""

from __future__ import annotations

import pytest

from transports.base import RawFrame, open_transport
from transports.errors import TransportError
from transports.testing.memory import MemoryTransport


def test_memory_transport_yields_frames_in_order_then_ends() -> None:
    frames = [RawFrame(float(i), "can", bytes([i]), can_id=0x110) for i in range(5)]
    with MemoryTransport(frames) as t:
        got = list(t)
        assert t.at_end
    assert got == frames


def test_named_memory_transport_is_shared_by_spec() -> None:
    a = open_transport("memory:bench-test")
    b = open_transport("memory:bench-test")
    a.send(RawFrame(0.0, "can", b"\x01", can_id=0x111))
    frame = b.receive(timeout_s=0.1)
    assert frame is not None
    assert frame.data == b"\x01"
    assert b.receive(timeout_s=0.01) is None
    assert not b.at_end  # live: a quiet bus has not ended
    b.close()
    assert b.at_end


def test_unknown_spec_is_a_clear_error() -> None:
    with pytest.raises(TransportError, match="no transport for 'nosuch:thing'"):
        open_transport("nosuch:thing")


def test_a_source_cannot_send_unless_it_says_so() -> None:
    class ReadOnly(MemoryTransport):
        def send(self, frame: RawFrame) -> None:
            super(MemoryTransport, self).send(frame)

    with pytest.raises(TransportError, match="cannot send"):
        ReadOnly().send(RawFrame(0.0, "can", b""))
