"""A live python-can bus as a source: spec forms, python-can's own configuration, blocks."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.runtime import CollectSink, RunContext, Runtime
from pipeline.sim import Scenario, simulate_run
from pipeline.sim.can_outputs import run_frames, send_run
from transports.base import FrameBlock, RawFrame, open_transport
from transports.can import bus as bus_module
from transports.can.bus import CanBusTransport, parse_can_spec
from transports.errors import TransportError
from transports.testing.memory import MemoryTransport
from transports.testing.null_modem import null_modem


def test_spec_forms() -> None:
    assert parse_can_spec("socketcan:can0") == ("socketcan", "can0", {})
    assert parse_can_spec("slcan:/dev/ttyACM0?bitrate=500000&sleep_after_open=0.5") == (
        "slcan",
        "/dev/ttyACM0",
        {"bitrate": 500000, "sleep_after_open": 0.5},
    )
    assert parse_can_spec("slcan:socket://host:2000") == ("slcan", "socket://host:2000", {})
    assert parse_can_spec("") == (None, None, {})
    assert parse_can_spec("default?context=rig") == (None, None, {"context": "rig"})
    with pytest.raises(TransportError, match="KEY=VALUE"):
        parse_can_spec("virtual:x?oops")


def test_bad_interface_is_a_clear_error() -> None:
    with pytest.raises(TransportError, match="can:nosuchthing:x: cannot open the bus"):
        open_transport("can:nosuchthing:x")
    # the bus is named as the user gave it, not with the options the monitor adds
    with pytest.raises(TransportError, match=r"^can:nosuchthing:x: cannot open the bus"):
        open_transport("can:nosuchthing:x?batch_s=0.002")


def _drain(t: CanBusTransport, n: int) -> list[FrameBlock]:
    got: list[FrameBlock] = []
    while sum(len(b) for b in got) < n:
        items = t.receive_batch(timeout_s=1.0)
        assert items, "the bus went quiet"
        got += [i for i in items if isinstance(i, FrameBlock)]
    return got


def test_virtual_bus_delivers_blocks_in_order() -> None:
    with (
        open_transport("can:virtual:t-order?batch_s=0.05") as rx,
        open_transport("can:virtual:t-order") as tx,
    ):
        assert isinstance(rx, CanBusTransport)
        frames = [
            RawFrame(float(i), "can", bytes([i % 256] * 8), 0x110 + i % 3) for i in range(500)
        ]
        for f in frames:
            tx.send(f)
        got = FrameBlock.concatenate(_drain(rx, 500))
    assert got.stream == "t-order"  # python-can's virtual bus names its channel
    assert [int(i) for i in got.can_id] == [f.can_id for f in frames]
    np.testing.assert_array_equal(got.data[:, 0], [i % 256 for i in range(500)])


def test_python_can_environment_and_config_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    with open_transport("can:") as rx, open_transport("can:virtual:from-env") as tx:
        tx.send(RawFrame(0.0, "can", b"\x01" * 8, 0x120))
        assert rx.receive(timeout_s=1.0) is not None
    monkeypatch.delenv("CAN_INTERFACE")
    monkeypatch.delenv("CAN_CHANNEL")
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "can.conf").write_text("[default]\ninterface = virtual\nchannel = from-file\n")
    with open_transport("can:?stream=tool7") as rx, open_transport("can:virtual:from-file") as tx:
        tx.send(RawFrame(0.0, "can", b"\x02" * 8, 0x120))
        frame = rx.receive(timeout_s=1.0)
    assert frame is not None
    assert frame.stream == "tool7"


def _surveys(c: CollectSink) -> list[tuple[float, ...]]:
    return [(s.inc_deg, s.azi_deg, s.gtf_deg, s.gl_g, s.hl_nt, s.temp_c) for s in c.survey_list()]


def test_live_virtual_bus_gives_the_surveys_of_the_in_memory_path() -> None:
    run = simulate_run(Scenario(n_stations=3, station_s=30.0, drill_s=30.0))
    frames = run_frames(run, stream="").frames()
    ctx = RunContext(calibration=run.tool.calibration(), reference=run.reference)
    memory = CollectSink()
    Runtime(ctx, sinks=[memory]).run(MemoryTransport(frames))

    live = CollectSink()
    rx = open_transport("can:virtual:live-test?stream=")
    stop = threading.Event()
    runtime = Runtime(
        RunContext(calibration=run.tool.calibration(), reference=run.reference), sinks=[live]
    )
    worker = threading.Thread(target=runtime.run, args=(rx, stop))
    worker.start()
    assert send_run(run, "can:virtual:live-test") == len(frames)  # the simulated tool, live
    deadline = time.monotonic() + 60
    while runtime.summary.frames < len(frames) and time.monotonic() < deadline:
        time.sleep(0.05)
    stop.set()  # as Ctrl-C would: the run finishes cleanly
    worker.join(timeout=60)
    rx.close()
    assert not worker.is_alive()
    assert len(memory.survey_list()) == 3
    assert _surveys(live) == _surveys(memory)


def test_a_gather_ends_when_the_bus_goes_quiet() -> None:
    """``gap_s``: frames sent together come as one block, and the gather does not wait out
    ``batch_s`` after them; a pause longer than the gap starts the next block."""
    with (
        open_transport("can:virtual:t-gap?batch_s=5&gap_s=0.05") as rx,
        open_transport("can:virtual:t-gap") as tx,
    ):
        for i in range(3):
            tx.send(RawFrame(float(i), "can", bytes(8), 0x110 + i))
        t0 = time.monotonic()
        first = rx.receive_batch(timeout_s=1.0)
        waited_s = time.monotonic() - t0
        tx.send(RawFrame(3.0, "can", bytes(8), 0x113))
        second = rx.receive_batch(timeout_s=1.0)
    assert [len(b) for b in first if isinstance(b, FrameBlock)] == [3]
    assert waited_s < 1.0  # not the 5 s of batch_s
    assert [len(b) for b in second if isinstance(b, FrameBlock)] == [1]


class _Port:
    """A serial port that has received ``data`` in pieces (``arrivals``), a piece a read."""

    def __init__(self, arrivals: list[bytes]) -> None:
        self.arrivals = arrivals
        self.waiting = bytearray()
        self.reads = 0
        self.timeout = 0.001

    def _arrive(self) -> None:
        if self.arrivals:
            self.waiting += self.arrivals.pop(0)

    @property
    def in_waiting(self) -> int:
        self._arrive()
        return len(self.waiting)

    def read(self, size: int = 1) -> bytes:
        self.reads += 1
        self._arrive()
        out = bytes(self.waiting[:size])
        del self.waiting[:size]
        return out


def test_an_slcan_port_is_read_ahead_with_the_same_bytes() -> None:
    """python-can's slcan reads a byte at a time: through the read-ahead the same bytes come
    out in the same order, an empty read stays empty (the port's timeout), in a few reads."""
    data = [b"t1108001122334455667", b"7\rt2108", b"", b"0011223344556677\r"]
    direct, port = _Port(list(data)), _Port(list(data))
    ahead = bus_module._ReadAhead(port)
    n = len(b"".join(data))
    got_direct = b"".join(direct.read(1) for _ in range(n))
    got = b"".join(ahead.read(1) for _ in range(n))
    assert got == got_direct == b"".join(data)
    assert port.reads <= len(data)  # a read a piece that arrived, not a read a byte
    assert direct.reads == n
    assert ahead.read(1) == b""
    ahead.timeout = 0.5  # everything else is the port's
    assert port.timeout == 0.5


def _sample(seq: int) -> list[RawFrame]:
    """One sample's frames as can.md sends them: ACC_RAW, MAG_RAW, then AUX, which closes it."""
    return [
        RawFrame(float(seq), "can", bytes([seq] * 8), can_id) for can_id in (0x110, 0x111, 0x112)
    ]


def test_a_gather_ends_at_the_frame_that_closes_a_sample() -> None:
    """The AUX frame closes a sample: the gather takes what is already waiting behind it and
    returns, without waiting out ``gap_s`` (here far longer than the test allows)."""
    with (
        open_transport("can:virtual:t-aux?batch_s=5&gap_s=2") as rx,
        open_transport("can:virtual:t-aux") as tx,
    ):
        for f in _sample(1):
            tx.send(f)
        t0 = time.monotonic()
        first = rx.receive_batch(timeout_s=1.0)
        waited_s = time.monotonic() - t0
        for f in _sample(2) + _sample(3):  # two samples waiting: one gather takes both
            tx.send(f)
        time.sleep(0.05)
        second = rx.receive_batch(timeout_s=1.0)
    assert [len(b) for b in first if isinstance(b, FrameBlock)] == [3]
    assert waited_s < 1.0  # not the 2 s gap after the AUX frame
    assert [len(b) for b in second if isinstance(b, FrameBlock)] == [6]


def test_an_slcan_gather_does_not_wait_for_the_port_after_a_whole_sample() -> None:
    """On an slcan adapter a read of an empty port blocks for its timeout: after the AUX frame
    the gather looks at what the port holds instead, and returns at once when it is empty."""
    with null_modem(poll_s=0.001) as (tool_side, pipeline_side):
        rx = CanBusTransport(f"slcan:{pipeline_side}?sleep_after_open=0&batch_s=5&gap_s=2")
        tx = CanBusTransport(f"slcan:{tool_side}?sleep_after_open=0")
        try:
            for f in _sample(1):
                tx.send(f)
            t0 = time.monotonic()
            got = rx.receive_batch(timeout_s=1.0)
            waited_s = time.monotonic() - t0
        finally:
            rx.close()
            tx.close()
    blocks = [b for b in got if isinstance(b, FrameBlock)]
    assert sum(len(b) for b in blocks) == 3
    assert [int(i) for i in blocks[0].can_id] == [0x110, 0x111, 0x112]
    assert waited_s < 1.0


def test_a_quiet_moment_comes_at_most_every_quiet_s_and_only_when_nothing_waits() -> None:
    """``quiet_s``: a gather hands over nothing at once when due and no frame is waiting (the
    runtime's quiet moment), a waiting frame is never held back for one, and between two of
    them the gather waits for frames as ever."""
    with (
        open_transport("can:virtual:t-quiet?quiet_s=0.2") as rx,
        open_transport("can:virtual:t-quiet") as tx,
    ):
        assert isinstance(rx, CanBusTransport)
        time.sleep(0.25)
        t0 = time.monotonic()
        assert rx.receive_batch(timeout_s=5.0) == []  # due, nothing waiting: at once
        quiet_s = time.monotonic() - t0
        t0 = time.monotonic()
        assert rx.receive_batch(timeout_s=0.1) == []  # not due: the timeout waited out
        waited_s = time.monotonic() - t0
        time.sleep(0.25)
        for f in _sample(4):
            tx.send(f)
        time.sleep(0.05)
        got = rx.receive_batch(timeout_s=1.0)  # due, but a frame waits: it comes
    assert quiet_s < 0.05
    assert waited_s >= 0.09
    assert [len(b) for b in got if isinstance(b, FrameBlock)] == [3]
