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
