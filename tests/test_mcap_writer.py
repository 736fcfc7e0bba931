"""The recorder's MCAP writer writes ``mcap``'s file byte for byte (issue 15: the ``mcap``
package's writer cost a replay with ``--record`` more than decoding): the same calls to both
give the same bytes, whatever their order (chunks closed by size and by hand, metadata and
attachments between them, channels registered after messages, messages out of time order),
with the compression on the worker thread and without it."""

from __future__ import annotations

import io
import shutil
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from transports.mcap.source import ScanStatus, _Copy, recover, scan
from transports.mcap.writer import ChunkedWriter

RECORDING = Path(__file__).parent.parent / "recordings" / "jar-damaged" / "run.mcap"

_name = st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)
_ns = st.integers(0, 2**63 - 1)
_call = st.one_of(
    st.tuples(st.just("schema"), _name, st.binary(max_size=40)),
    st.tuples(st.just("channel"), _name, st.dictionaries(_name, _name, max_size=3)),
    st.tuples(st.just("message"), st.integers(0, 99), _ns, st.binary(max_size=3000)),
    st.tuples(st.just("metadata"), _name, st.dictionaries(_name, _name, max_size=3)),
    st.tuples(st.just("attachment"), _ns, _name, st.binary(max_size=200)),
    st.tuples(st.just("flush")),
)


def _play(writer: Any, calls: list[tuple[Any, ...]], close_chunk: Any) -> None:
    """``calls`` on ``writer`` (``mcap``'s or ours: the same methods but closing a chunk by
    hand, ``close_chunk``). A message goes to a channel registered before it, if any."""
    writer.start(profile="mwd-pipeline", library="test")
    schemas = channels = 0
    for seq, call in enumerate(calls):
        what = call[0]
        if what == "schema":
            schemas = writer.register_schema(call[1], "jsonschema", call[2])
        elif what == "channel":
            channels = writer.register_channel(call[1], "json", schemas, call[2])
        elif what == "message" and channels:
            writer.add_message(1 + call[1] % channels, call[2], call[3], call[2], seq)
        elif what == "metadata":
            writer.add_metadata(call[1], call[2])
        elif what == "attachment":
            writer.add_attachment(call[1], call[1] // 2, call[2], "text/plain", call[3])
        elif what == "flush":
            close_chunk(writer)
    writer.finish()


def _theirs(calls: list[tuple[Any, ...]], chunk_size: int) -> bytes:
    out = io.BytesIO()
    _play(Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD), calls, Writer.flush)
    return out.getvalue()


def _ours(calls: list[tuple[Any, ...]], chunk_size: int, background: bool) -> bytes:
    out = io.BytesIO()
    _play(ChunkedWriter(out, chunk_size, background=background), calls, ChunkedWriter.close_chunk)
    return out.getvalue()


@settings(max_examples=150, deadline=None)
@given(
    calls=st.lists(_call, max_size=60),
    chunk_size=st.sampled_from([1, 500, 4096, 512 * 1024]),
    background=st.booleans(),
)
def test_the_same_calls_give_mcaps_bytes(
    calls: list[tuple[Any, ...]], chunk_size: int, background: bool
) -> None:
    assert _ours(calls, chunk_size, background) == _theirs(calls, chunk_size)


def test_a_long_file_reads_back_with_every_message() -> None:
    calls: list[tuple[Any, ...]] = [("schema", "s", b"{}"), ("channel", "/raw", {"k": "v"})]
    calls += [("message", 0, 10**9 * k, bytes([k % 256]) * 3000) for k in range(2000)]
    calls += [("metadata", "mwd.summary", {"frames": "1"})]
    data = _ours(calls, 512 * 1024, background=True)
    assert data == _theirs(calls, 512 * 1024)
    reader = make_reader(io.BytesIO(data))
    got = [m.log_time for _, _, m in reader.iter_messages()]
    assert got == [10**9 * k for k in range(2000)]
    summary = reader.get_summary()
    assert summary is not None
    assert summary.statistics is not None
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 5


def test_a_failed_compression_is_raised_not_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(zstd: object, data: bytes) -> tuple[bytes, int]:
        raise MemoryError("no room")

    monkeypatch.setattr("transports.mcap.writer._pack", broken)
    writer = ChunkedWriter(io.BytesIO(), 1000)
    writer.start("p", "l")
    cid = writer.register_channel("/t", "json", 0, {})
    writer.add_message(cid, 1, b"x" * 20, 1, 1)
    with pytest.raises(MemoryError, match="no room"):  # the chunk closed, compressed, written
        writer.flush()


def test_recover_writes_the_file_mcaps_writer_gives(tmp_path: Path) -> None:
    """``recover`` writes through this writer: what it saves of a cut recording (its schemas,
    channels, metadata and messages) is, byte for byte, the file ``mcap``'s own writer made of
    the same records, as recover wrote it before (a cut chunk's records: ``test_mcap``)."""
    whole = tmp_path / "whole.mcap"
    shutil.copy(RECORDING, whole)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    ours = tmp_path / "ours.mcap"
    status = recover(cut, ours)
    assert not status.complete
    assert status.messages > 1000
    theirs = io.BytesIO()
    copy = _Copy(Writer(theirs, compression=CompressionType.ZSTD))  # type: ignore[arg-type]
    with cut.open("rb") as f:
        for rec in scan(f, ScanStatus(size=cut.stat().st_size)):
            copy.record(rec)
    copy.writer.finish()
    assert ours.read_bytes() == theirs.getvalue()
