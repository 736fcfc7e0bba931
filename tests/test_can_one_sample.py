"""The CAN decoder's one-sample path (issue 15): a block of one healthy sample, what a live bus
hands over at every sample, decodes to the same bits, counters and state as the block path,
on every message of the shipped recordings and on a bus with every kind of fault; and its
values are cantools' decode of the frames."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import cast

import cantools
import numpy as np
import pytest

from estimators.core.samples import Samples
from pipeline.sim import ImpactSpec, Scenario, simulate_run
from tests.conftest import ROOT
from transports.base import FrameBlock, open_transport
from transports.can.dbc import mwd_database, packaged_dbc_path
from transports.can.decoder import CanDecoder, _OneSample
from transports.can.encoder import encode_samples
from transports.decode import Decoded, Event

RECORDINGS = ("healthy/run.mcap", "jar-damaged/run.mcap", "short-dump/run.log")
EPOCH = 1796083200.0


def _streams(path: Path) -> dict[str, FrameBlock]:
    """Every CAN frame of a recording, one block per stream."""
    by: dict[str, list[FrameBlock]] = {}
    with open_transport(str(path)) as t:
        while not t.at_end:
            for item in t.receive_batch():
                if isinstance(item, FrameBlock):
                    by.setdefault(item.stream, []).append(item)
    return {k: FrameBlock.concatenate(v) for k, v in by.items()}


def _per_sample(block: FrameBlock) -> Iterator[FrameBlock]:
    """The block cut as a live bus hands it over: a new block at every ACC_RAW frame."""
    acc = mwd_database()["ACC_RAW"].frame_id
    starts = [0, *np.flatnonzero(block.can_id == acc).tolist(), len(block)]
    for a, b in itertools.pairwise(sorted(set(starts))):
        yield block.select(slice(a, b))


class _Counted(CanDecoder):
    """A decoder that counts the blocks its one-sample path took, says whether it took the
    last one, and keeps the events it gave."""

    taken = 0
    took_last = False

    def __init__(self, **kw: float) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.events: list[Event] = []

    def decode_block(self, block: FrameBlock) -> Decoded:
        self.took_last = False
        out = super().decode_block(block)
        self.events += out.events
        return out

    def _one_sample(self, block: FrameBlock, one: _OneSample) -> Decoded | None:
        got = super()._one_sample(block, one)
        self.took_last = got is not None
        self.taken += self.took_last
        return got


def _assert_same_decoded(a: Decoded, b: Decoded) -> None:
    _assert_same_samples(a.samples, b.samples)
    assert list(a.counters.items()) == list(b.counters.items())
    assert a.problems == b.problems
    assert a.events == b.events
    assert a.tool == b.tool


def _assert_same_state(a: CanDecoder, b: CanDecoder) -> None:
    for name in ("_frames_seen", "_prev_aux", "_cum_ms", "_anchor", "_last_raw", "tool"):
        assert getattr(a, name) == getattr(b, name), name
    assert a._problem_counts == b._problem_counts
    assert len(a._pending) == len(b._pending)


def _both_ways(blocks: list[FrameBlock], t0_s: float) -> int:
    """Each block through a decoder as it runs and through the block path alone; the blocks
    the one-sample path took."""
    fast = _Counted(t0_s=t0_s)
    slow = CanDecoder(t0_s=t0_s)
    for block in blocks:
        _assert_same_decoded(fast.decode_block(block), slow._decode_frames(block))
        _assert_same_state(fast, slow)
    _assert_same_decoded(fast.flush(), slow.flush())
    return fast.taken


@functools.cache
def _recording(name: str) -> dict[str, FrameBlock]:
    return _streams(ROOT / "recordings" / name)


def _whole(block: FrameBlock, t0_s: float) -> tuple[Samples, dict[str, int], list[object]]:
    """A stream decoded in one block by the block path: its samples, counters and problems."""
    dec = CanDecoder(t0_s=t0_s)
    outs = [dec._decode_frames(block), dec.flush()]
    return _joined(outs)


def _joined(outs: list[Decoded]) -> tuple[Samples, dict[str, int], list[object]]:
    counters: dict[str, int] = {}
    for o in outs:
        for k, v in o.counters.items():
            counters[k] = counters.get(k, 0) + v
    return (
        Samples.concatenate([o.samples for o in outs]),
        counters,
        [*itertools.chain(*(o.problems for o in outs))],
    )


def _assert_same_samples(a: Samples, b: Samples) -> None:
    for name in ("t_s", "v", "temp_c", "shock_g", "status"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name  # to the bit


@pytest.mark.parametrize("name", RECORDINGS)
def test_every_message_of_the_shipped_recordings_decodes_as_the_block_path(name: str) -> None:
    """Sample by sample as a live bus gives them, against the whole stream in one block
    (where the blocks are cut changes nothing, the decoder's contract)."""
    for stream, block in _recording(name).items():
        t0_s = float(block.t_s[0])
        blocks = list(_per_sample(block))
        dec = _Counted(t0_s=t0_s)
        got = _joined([*(dec.decode_block(b) for b in blocks), dec.flush()])
        want = _whole(block, t0_s)
        _assert_same_samples(got[0], want[0])
        assert got[1:] == want[1:]
        # the path really is the one taken: by every block but those with a new identity in
        # their TOOL_ID (the tool's first, a change of rate: events) or a fault
        faults = sum(v for k, v in got[1].items() if k not in ("frames", "samples", "tool_id"))
        events = len(dec.events)
        assert dec.taken >= len(blocks) - events - faults, (stream, dec.taken, len(blocks))
        assert events >= 1


def test_the_one_sample_values_are_cantools_decode() -> None:
    db = cantools.database.load_file(str(packaged_dbc_path()))
    block = next(iter(_recording("healthy/run.mcap").values()))
    dec = _Counted(t0_s=float(block.t_s[0]))
    checked = 0
    for one in itertools.islice(_per_sample(block), 3000):
        got = dec.decode_block(one)
        if not dec.took_last:
            continue
        acc, mag, aux, *tool = (
            cast(Mapping[str, float], db.decode_message(int(i), bytes(d[:n])))  # type: ignore[union-attr]
            for i, d, n in zip(one.can_id, one.data, one.dlc, strict=True)
        )
        if tool:  # the identity the tool said before
            said = dec.tool
            assert said is not None
            want = (said.serial, said.fw_version, said.rate_hz)
            assert (tool[0]["SERIAL"], tool[0]["FW_VERSION"], tool[0]["RATE_HZ"]) == want
        want_v = [acc["V_A"], acc["V_B"], acc["V_C"], mag["V_X"], mag["V_Y"], mag["V_Z"]]
        assert got.samples.v[0].tolist() == want_v
        assert got.samples.temp_c[0] == aux["TEMP"]
        assert got.samples.shock_g[0] == aux["SHOCK"]
        assert int(got.samples.status[0]) == aux["STATUS"]
        checked += 1
    assert checked == 2999  # all but the first, the tool's first TOOL_ID


def _faulty_bus(seed: int) -> FrameBlock:
    """A simulated tool's frames with every fault a bus or a log brings: frames lost,
    repeated, out of order, out of the DBC's range, a long silence (the tool clock wraps)."""
    run = simulate_run(
        Scenario(n_stations=2, station_s=30.0, drill_s=30.0, impacts=(ImpactSpec(0),), seed=seed)
    )
    block = encode_samples(run.samples, serial=4242, fw_version=3, t0_s=EPOCH)
    rng = np.random.default_rng(seed)
    n = len(block)
    order = np.arange(n)
    order = order[rng.random(n) > 0.01]  # lost
    repeat = rng.choice(order.size, 40, replace=False)
    order = np.sort(np.concatenate([order, order[repeat]]), kind="stable")  # repeated
    for k in rng.choice(order.size - 1, 40, replace=False):  # two neighbours swapped
        order[k], order[k + 1] = order[k + 1], order[k]
    faulty = block.select(order)
    t = faulty.t_s.copy()
    t[t > t[0] + 40.0] += 100.0  # a silence of 100 s: the 16-bit tick wraps
    data = faulty.data.copy()
    acc = mwd_database()["ACC_RAW"]
    top = acc.signal("V_A").scale * ((1 << 19) - 1)  # the code 0x7FFFF: outside the range
    bad = np.flatnonzero(faulty.can_id == acc.frame_id)[rng.choice(200, 5, replace=False)]
    data[bad] = acc.encode({"SEQ": 1, "V_A": top, "V_B": 0.0, "V_C": 0.0})
    return FrameBlock(t, faulty.can_id, faulty.dlc, data, faulty.flags)


def test_a_faulty_bus_decodes_as_the_block_path() -> None:
    block = _faulty_bus(1)
    blocks = list(_per_sample(block))
    _, counters, _ = _whole(block, EPOCH)
    assert {"duplicate", "range", "seq_gap", "gap", "incomplete", "orphan"} <= set(counters)
    taken = _both_ways(blocks, EPOCH)
    assert 0.5 * len(blocks) < taken < len(blocks)  # both paths had their share
    # cut in threes, wherever they fall: the one-sample path takes the aligned ones only
    threes = [block.select(slice(a, a + 3)) for a in range(0, len(block), 3)]
    _both_ways(threes, EPOCH)


def test_one_sample_blocks_give_the_samples_of_the_whole() -> None:
    """The decoder's contract, where the blocks are cut changes nothing, with the one-sample
    path taking most of them."""
    block = _faulty_bus(3)
    whole = CanDecoder(t0_s=EPOCH)
    want = Samples.concatenate([whole.decode_block(block).samples, whole.flush().samples])
    dec = CanDecoder(t0_s=EPOCH)
    parts = [dec.decode_block(b).samples for b in _per_sample(block)] + [dec.flush().samples]
    got = Samples.concatenate(parts)
    assert got.v.tobytes() == want.v.tobytes()
    assert got.status.tobytes() == want.status.tobytes()
    _assert_same_samples(got, want)


def test_a_sample_whose_only_acc_raw_is_out_of_range_is_counted_not_raised() -> None:
    """A one-sample block with its ACC_RAW outside the DBC range: the block path left no
    ACC_RAW to compare with the one before and raised (the decoder never raises)."""
    run = simulate_run(Scenario(n_stations=2, station_s=20.0, drill_s=5.0))
    first, second = itertools.islice(
        (
            b
            for b in _per_sample(encode_samples(run.samples, serial=4242, t0_s=EPOCH))
            if len(b) == 3
        ),
        2,
    )
    acc = mwd_database()["ACC_RAW"]
    top = acc.signal("V_A").scale * ((1 << 19) - 1)  # the code 0x7FFFF: outside the range
    data = second.data.copy()
    data[0] = acc.encode({"SEQ": 1, "V_A": top, "V_B": 0.0, "V_C": 0.0})
    dec = CanDecoder(t0_s=EPOCH)
    assert len(dec.decode_block(first).samples) == 1  # an ACC_RAW before
    got = dec.decode_block(FrameBlock(second.t_s, second.can_id, second.dlc, data, second.flags))
    assert len(got.samples) == 0
    assert got.counters["range"] == 1
    assert got.counters["incomplete"] == 1
