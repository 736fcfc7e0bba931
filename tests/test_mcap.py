"""MCAP recordings: exact round trip, openable by the mcap library with a schema on every
channel, replayable when cut anywhere, recoverable, and crash-safe to the last flush."""

from __future__ import annotations

import dataclasses
import functools
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from pipeline.sim import Scenario, simulate_run
from tests.conftest import ROOT
from transports.base import FrameBlock, Item, RawFrame
from transports.can.encoder import encode_samples
from transports.errors import RecordingError
from transports.frame_json import decode_can_block, decode_can_blocks, encode_can_block
from transports.mcap.recorder import MAX_MESSAGE_S, McapRecorder, by_time
from transports.mcap.source import McapTransport, recover


@functools.cache
def sim_block() -> FrameBlock:
    run = simulate_run(Scenario(n_stations=3, station_s=30.0, drill_s=40.0))
    return encode_samples(run.samples, serial=9, t0_s=1796083200.0, stream="can0")


def write(
    path: Path, block: FrameBlock, step: int = 1000, chunk_size: int = 64 * 1024
) -> list[Item]:
    items: list[Item] = []
    with McapRecorder(path, chunk_size=chunk_size, flush_interval_s=None) as rec:
        for i in range(0, len(block), step):
            part: list[Item] = [block.select(slice(i, i + step))]
            if i % (5 * step) == 0:
                part.append(
                    RawFrame(
                        float(block.t_s[i]), "mudpulse/survey", b'{"valid": true}', -1, "rig/t1"
                    )
                )
                part.append(RawFrame(float(block.t_s[i]), "other", bytes([0xFF, 0, 1]), 7, "x"))
            rec.record(part)
            items += part
    return items


def read(path: Path) -> tuple[list[Item], McapTransport]:
    t = McapTransport(path)
    out: list[Item] = []
    while not t.at_end:
        out += t.receive_batch()
    return out, t


def _frames(items: list[Item]) -> list[tuple[float, int, bytes, str, str]]:
    out = []
    for i in items:
        for f in i.frames() if isinstance(i, FrameBlock) else [i]:
            if f.channel != "unparsed":
                out.append((f.t_s, f.can_id, f.data, f.stream, f.channel))
    return out


def _problems(items: list[Item]) -> list[dict[str, object]]:
    return [
        json.loads(i.data) for i in items if isinstance(i, RawFrame) and i.channel == "unparsed"
    ]


def test_round_trip_is_exact_and_in_order(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    items = write(path, sim_block())
    got, t = read(path)
    assert t.status.complete
    assert _problems(got) == []
    assert _frames(got) == _frames(items)
    blocks = [i for i in got if isinstance(i, FrameBlock)]
    parts = [by_time(i, MAX_MESSAGE_S) for i in items if isinstance(i, FrameBlock)]
    messages = [count for b in blocks for count, _ in b.encoded]
    assert messages == [len(p) for ps in parts for p in ps]  # 2 s a message in the file
    assert len(blocks) < len(messages) / 5  # read back several messages a block
    capped = McapTransport(path, block_s=15.0)  # a cap on a block's span, where one is asked
    spans = []
    while not capped.at_end:
        got = capped.receive_batch()
        spans += [float(b.t_s.max() - b.t_s[0]) for b in got if isinstance(b, FrameBlock)]
    assert max(spans) <= 15.0 + MAX_MESSAGE_S < max(float(b.t_s[-1] - b.t_s[0]) for b in blocks)


def test_opens_with_the_indexed_reader_every_channel_with_a_schema(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    write(path, sim_block())
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.chunk_indexes
        assert len(summary.channels) == 3
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "jsonschema"
            assert ch.message_encoding == "json"
            doc = json.loads(schema.data)
            assert doc["type"] == "object"
        n = 0
        for msg_schema, _, msg in reader.iter_messages():
            assert msg_schema is not None
            body = json.loads(msg.data)
            assert set(json.loads(msg_schema.data)["required"]) <= set(body)
            n += 1
    assert summary.statistics is not None
    assert n == summary.statistics.message_count


def test_a_raw_block_decodes_with_nothing_but_json_and_hex(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    whole = sim_block()
    block = whole.select(whole.t_s <= whole.t_s[0] + MAX_MESSAGE_S)  # one message
    assert len(block) > 10
    with McapRecorder(path) as rec:
        rec.record([block])
    with path.open("rb") as f:
        (_, _, msg), *_ = make_reader(f).iter_messages()
    doc = json.loads(msg.data)
    t = np.frombuffer(bytes.fromhex(doc["t_s"]), "<f8")
    ids = np.frombuffer(bytes.fromhex(doc["can_id"]), "<u4")
    data = np.frombuffer(bytes.fromhex(doc["data"]), "u1").reshape(doc["count"], doc["width"])
    assert doc["data"][:16] == block.data[0].tobytes().hex()  # as candump prints it
    np.testing.assert_array_equal(t, block.t_s)
    np.testing.assert_array_equal(ids, block.can_id)
    np.testing.assert_array_equal(data, block.data)


@pytest.mark.parametrize("seed", range(8))
def test_cut_anywhere_replays_everything_before_the_cut(tmp_path: Path, seed: int) -> None:
    whole = tmp_path / "whole.mcap"
    items = write(whole, sim_block(), step=500, chunk_size=32 * 1024)
    data = whole.read_bytes()
    cut_at = int(np.random.default_rng(seed).integers(9, len(data)))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:cut_at])
    got, t = read(cut)
    want = _frames(items)
    frames = _frames(got)
    assert frames == want[: len(frames)]  # a prefix, in order, nothing invented
    # every raw message of the chunks that ended before the cut is there (mcap's stream reader)
    with whole.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    ends = [c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes]
    prefix = data[: max([e for e in ends if e <= cut_at], default=0)]
    n_before = 0
    try:
        for _, ch, _ in NonSeekingReader(io.BytesIO(prefix)).iter_messages(log_time_order=False):
            n_before += ch.topic.startswith("/raw")
    except Exception:  # mcap's reader ends a cut file with an error
        pass
    assert t.raw_messages >= n_before
    probs = _problems(got)
    assert [p["what"] for p in probs] == ["truncated"]
    assert "truncated at byte" in str(probs[0]["detail"])


def test_recover_writes_a_clean_file_of_what_the_cut_one_holds(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    # one big chunk (zstd blocks are 128 kB: a cut chunk decodes up to its last whole block)
    block = sim_block()
    longer = FrameBlock.concatenate([block, *(block.select(slice(None)) for _ in range(4))])
    write(whole, longer, step=500, chunk_size=16 << 20)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    got_cut, _ = read(cut)
    fixed = tmp_path / "fixed.mcap"
    status = recover(cut, fixed)
    assert not status.complete
    assert status.salvaged > 0  # messages of the cut chunk, decompressed as far as it goes
    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    got_fixed, t = read(fixed)
    assert t.status.complete
    assert _frames(got_fixed) == _frames(got_cut)
    status = recover(whole, tmp_path / "copy.mcap")
    assert status.complete


def test_not_an_mcap_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello, this is not a recording at all")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        McapTransport(bad)


CHILD = """
import sys, time
from transports.base import RawFrame
from transports.frame_json import decode_can_block, decode_can_blocks, encode_can_block
from transports.mcap.recorder import MAX_MESSAGE_S, McapRecorder, by_time
rec = McapRecorder(sys.argv[1], flush_interval_s=float(sys.argv[2]))
i = 0
while True:
    rec.record([RawFrame(float(i), "other", b"x" * 200, -1, "")])
    print(i, flush=True)
    i += 1
    time.sleep(0.02)
"""


def test_a_crash_loses_at_most_the_last_flush_interval(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    flush_s = 0.5
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), str(flush_s)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert child.stdout is not None
    last = -1
    for line in child.stdout:
        last = int(line)
        if last >= 100:
            break
    child.send_signal(signal.SIGKILL)  # no chance to close the file
    child.wait()
    child.stdout.close()
    got, t = read(path)
    assert not t.status.complete
    n = len(_frames(got))
    # messages written at most one flush interval (plus one write) before the kill survive
    per_interval = flush_s / 0.02
    assert n >= last - 2 * per_interval
    assert [f[0] for f in _frames(got)] == [float(i) for i in range(n)]


def test_block_messages_from_another_writer_decode_the_same() -> None:
    block = sim_block().select(slice(0, 300))
    ours = encode_can_block(block)
    theirs = json.dumps(dict(reversed(list(json.loads(ours).items()))), indent=1).encode()
    for data in (ours, theirs):
        got = decode_can_block(data)
        np.testing.assert_array_equal(got.t_s, block.t_s)
        np.testing.assert_array_equal(got.data, block.data)
        assert got.stream == "can0"
    with pytest.raises(RecordingError, match="column 'data'"):
        decode_can_block(ours.replace(b'"data":"', b'"data":"zz'))


def test_consecutive_block_messages_decode_together_as_one_by_one() -> None:
    block = sim_block()
    parts = [block.select(slice(k, k + 64)) for k in range(0, 640, 64)]
    messages = [encode_can_block(p) for p in parts]
    together = decode_can_blocks(messages)
    assert together is not None
    alone = FrameBlock.concatenate([decode_can_block(m) for m in messages])
    for column in ("t_s", "can_id", "dlc", "data", "flags"):
        np.testing.assert_array_equal(getattr(together, column), getattr(alone, column))
    assert together.stream == alone.stream == "can0"
    assert together.encoded == alone.encoded == tuple((64, m) for m in messages)
    # anything not exactly as the recorder writes it is left to the one-by-one reader
    theirs = json.dumps(dict(reversed(list(json.loads(messages[3]).items())))).encode()
    damaged = messages[3].replace(b'"data":"', b'"data":"zz')
    other_stream = messages[3].replace(b'"can0"', b'"can1"')
    cut = messages[3][:-40]
    renamed = messages[3].replace(b'"flags":"', b'"flagz":"')
    not_hex = messages[3].replace(b'"dlc":"0', b'"dlc":"g')
    for odd in (theirs, damaged, other_stream, cut, renamed, not_hex):
        assert decode_can_blocks([*messages[:3], odd, *messages[4:]]) is None


def test_a_damaged_message_among_good_ones_costs_only_its_own_frames(tmp_path: Path) -> None:
    block = sim_block().select(slice(0, 6000))
    parts = by_time(block, MAX_MESSAGE_S)
    bad = 5
    path = tmp_path / "r.mcap"
    with McapRecorder(path, flush_interval_s=None) as rec:
        for k, part in enumerate(parts):
            data = encode_can_block(part)
            if k == bad:
                data = data.replace(b'"data":"', b'"data":"zz')
            rec.record([dataclasses.replace(part, encoded=((len(part), data),))])
    got, _ = read(path)
    problems = _problems(got)
    assert [p["what"] for p in problems] == ["garbage"]
    assert f"(message {bad + 1})" in str(problems[0]["detail"])
    kept: list[Item] = [p for k, p in enumerate(parts) if k != bad]
    assert _frames(got) == _frames(kept)


def test_a_replay_re_records_the_raw_messages_it_read_byte_for_byte(tmp_path: Path) -> None:
    first, again = tmp_path / "first.mcap", tmp_path / "again.mcap"
    write(first, sim_block())
    got, _ = read(first)
    with McapRecorder(again, flush_interval_s=None) as rec:
        rec.record(got)

    def raw_messages(path: Path) -> list[bytes]:
        with path.open("rb") as f:
            return [
                m.data for _, ch, m in make_reader(f).iter_messages() if ch.topic == "/raw/can/can0"
            ]

    assert len(raw_messages(first)) > 10
    assert raw_messages(again) == raw_messages(first)
