"""The MCAP recorder: raw frames first, derived channels beside them, safe against crashes.

Raw frames are written the moment they arrive, before anything decodes them (``record``);
derived data (samples, surveys, events: whatever the runtime's sinks produce) goes on JSON
channels of its own (``write_json``). Raw data is chunked by time, whoever wrote it (a live
bus, a log read 65536 frames at a time, the simulator's whole run): a block of CAN frames is a
message per ``max_message_s`` (2 s) of its frames at most, and a chunk (zstd-compressed) holds
at most ``max_chunk_s`` (60 s) of raw data or ``chunk_size`` bytes, so that a file cut anywhere
or a damaged chunk loses a minute at most, not the ten minutes one message held before. A live
file is also flushed (chunk closed, buffers written) at least every ``flush_interval_s`` of
wall time, so a crash or a pulled cable loses at most the last seconds; ``pipeline recover``
saves the rest of a file that was never closed.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from transports.base import FrameBlock, Item, RawFrame
from transports.errors import RecordingError
from transports.frame_json import (
    CAN_BLOCK_FORMAT,
    RAW_FRAME_FORMAT,
    encode_can_block,
    encode_raw_frame,
)
from transports.mcap.format import RAW_CAN_BLOCK_SCHEMA, RAW_FRAME_SCHEMA, RAW_KIND, raw_topic
from transports.mcap.writer import ChunkedWriter

PROFILE = "mwd-pipeline"
# the writer's name in every file's header: kept as it was when the module had this name, so that
# files the simulator remakes stay byte-identical to the shipped ones
LIBRARY = "mwd-pipeline transports.mcap_recorder"


MAX_MESSAGE_S = 2.0  # of frames in one raw message
# of raw data in one chunk: what a damaged chunk costs at most, and a cut (a chunk is one zstd
# block, ~90 kB of the simulated tool's frames, and a cut chunk's last whole block is kept)
MAX_CHUNK_S = 60.0


def to_ns(t_s: float) -> int:
    """MCAP log time: ns, never negative (a log whose clock starts at 0 may jitter below)."""
    return max(0, round(t_s * 1e9))


def by_time(block: FrameBlock, max_s: float) -> list[FrameBlock]:
    """``block`` in consecutive parts of at most ``max_s`` of receive time each (the block
    itself when it is that short already). Times that step back (a bus's jitter, logs merged)
    count by the latest time so far, so every part is contiguous."""
    latest = np.maximum.accumulate(block.t_s)
    if latest[-1] - block.t_s[0] <= max_s:
        return [block]
    parts = []
    start = 0
    while start < len(block):
        end = int(np.searchsorted(latest, latest[start] + max_s, side="right"))
        parts.append(block.select(slice(start, end)))
        start = end
    return parts


class McapRecorder:
    """Writes one MCAP file. Use as a context manager, or call ``close``."""

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = 512 * 1024,
        flush_interval_s: float | None = 2.0,
        max_message_s: float = MAX_MESSAGE_S,
        max_chunk_s: float = MAX_CHUNK_S,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        self.path = Path(path)
        self.max_message_s = max_message_s
        self.max_chunk_s = max_chunk_s
        self._chunk_t0: float | None = None  # the first raw frame in the open chunk
        try:
            self._file: IO[bytes] = self.path.open("wb")
        except OSError as exc:
            raise RecordingError(
                f"cannot write the recording: {exc.strerror}", where=str(path)
            ) from None
        self._writer = ChunkedWriter(self._file, chunk_size)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self.flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self.closed = False
        self.messages = 0
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, dict(data))

    # --- channels ----------------------------------------------------------------------------
    def _schema(self, schema: Mapping[str, Any]) -> int:
        name = str(schema["title"])
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema, sort_keys=True).encode()
            )
        return self._schemas[name]

    def channel(
        self, topic: str, schema: Mapping[str, Any], metadata: Mapping[str, str] | None = None
    ) -> int:
        """The channel id of ``topic`` (registered, with its schema, on first use)."""
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._writer.register_channel(
                topic=topic,
                message_encoding="json",
                schema_id=self._schema(schema),
                metadata=dict(metadata or {}),
            )
            self._channels[topic] = cid
            self._sequence[cid] = 0
        return cid

    def _raw_channel(self, channel: str, stream: str, block: bool) -> int:
        topic = raw_topic(channel, stream)
        return self.channel(
            topic,
            RAW_CAN_BLOCK_SCHEMA if block else RAW_FRAME_SCHEMA,
            {
                "mwd.kind": RAW_KIND,
                "mwd.channel": channel,
                "mwd.stream": stream,
                "mwd.format": CAN_BLOCK_FORMAT if block else RAW_FRAME_FORMAT,
            },
        )

    # --- writing -----------------------------------------------------------------------------
    def _add(self, cid: int, t_s: float, data: bytes) -> None:
        if self.closed:
            raise RecordingError("the recording is closed", where=str(self.path))
        ns = to_ns(t_s)
        seq = self._sequence[cid] = self._sequence[cid] + 1
        self._writer.add_message(
            channel_id=cid, log_time=ns, data=data, publish_time=ns, sequence=seq
        )
        self.messages += 1

    def record(self, items: Sequence[Item]) -> None:
        """Raw frames exactly as they arrived: a ``FrameBlock`` is a message per
        ``max_message_s`` of its frames (a block read from a recording: the messages it was
        read from, as they were, where each is that short)."""
        for item in items:
            if isinstance(item, FrameBlock):
                if len(item):
                    cid = self._raw_channel(item.channel, item.stream, block=True)
                    self._block(cid, item)
            else:
                cid = self._raw_channel(item.channel, item.stream, block=False)
                self._add(cid, item.t_s, encode_raw_frame(item))
        self.maybe_flush()

    def _block(self, cid: int, block: FrameBlock) -> None:
        """A block as messages of at most ``max_message_s``: those it was read from, written as
        they were where each is that short, the rest encoded here. The messages read are
        written in one pass over the block (a replay re-records some 8,000 of them): their
        times taken at once, each handed straight to the writer (what ``_add`` does), and
        ``_chunk_by_time`` called only where it opens or closes a chunk."""
        if not block.encoded:
            for part in by_time(block, self.max_message_s):
                self._message(cid, part, encode_can_block(part))
            return
        if self.closed:
            raise RecordingError("the recording is closed", where=str(self.path))
        counts = np.array([count for count, _ in block.encoded])
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        full = counts > 0
        t_first = np.zeros(len(counts))
        t_max = np.zeros(len(counts))
        t_first[full] = block.t_s[starts[full]]
        t_max[full] = np.maximum.reduceat(block.t_s, starts[full])
        # to_ns of each first time: rint rounds half to even as round() does, exactly
        t_ns = np.maximum(np.rint(t_first * 1e9), 0.0).astype(np.int64)
        fits = t_max - t_first <= self.max_message_s
        rows = zip(
            starts.tolist(),
            counts.tolist(),
            t_first.tolist(),
            t_max.tolist(),
            t_ns.tolist(),
            fits.tolist(),
            strict=True,
        )
        add = self._writer.add_message
        for (start, count, first, last, ns, short), (_, data) in zip(
            rows, block.encoded, strict=True
        ):
            if not count:
                continue
            if not short:
                for part in by_time(block.select(slice(start, start + count)), self.max_message_s):
                    self._message(cid, part, encode_can_block(part))
                continue
            chunk_t0 = self._chunk_t0
            if chunk_t0 is None or last - chunk_t0 > self.max_chunk_s:
                self._chunk_by_time(first, last)
            seq = self._sequence[cid] = self._sequence[cid] + 1
            add(cid, ns, data, ns, seq)
            self.messages += 1

    def _message(self, cid: int, part: FrameBlock, data: bytes) -> None:
        self._chunk_by_time(part.t_first_s, float(part.t_s.max()))
        self._add(cid, part.t_first_s, data)

    def _chunk_by_time(self, t_first_s: float, t_max_s: float) -> None:
        """The open chunk closed first if a message of frames from ``t_first_s`` (its first)
        to ``t_max_s`` (its latest) would take it past ``max_chunk_s``."""
        if self._chunk_t0 is not None and t_max_s - self._chunk_t0 > self.max_chunk_s:
            if self.flush_interval_s is None:  # a replay's: compressed while the replay goes on
                self._writer.close_chunk()
                self._chunk_t0 = None
            else:  # a live file's chunk goes to the file at once, as a flush
                self.flush()
        if self._chunk_t0 is None:
            self._chunk_t0 = t_first_s

    def record_frames(self, frames: Sequence[RawFrame]) -> None:
        self.record(list(frames))

    def write_json(
        self,
        topic: str,
        schema: Mapping[str, Any],
        t_s: float,
        message: Mapping[str, Any] | bytes,
        metadata: Mapping[str, str] | None = None,
    ) -> None:
        """A derived message (a JSON object, or its encoded bytes) at source time ``t_s``."""
        cid = self.channel(topic, schema, metadata)
        data = message if isinstance(message, bytes) else json.dumps(message).encode()
        self._add(cid, t_s, data)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._writer.add_metadata(name, dict(data))

    def add_attachment(self, name: str, media_type: str, data: bytes, t_s: float = 0.0) -> None:
        ns = to_ns(t_s)
        self._writer.add_attachment(
            create_time=ns, log_time=ns, name=name, media_type=media_type, data=data
        )

    @property
    def since_flush_s(self) -> float:
        """Wall time since the file was last flushed (or opened)."""
        return time.monotonic() - self._last_flush

    def maybe_flush(self) -> None:
        """The flush, if ``flush_interval_s`` has passed since the last (a live file)."""
        if self.flush_interval_s is not None:
            now = time.monotonic()
            if now - self._last_flush >= self.flush_interval_s:
                self.flush()

    def flush(self) -> None:
        """Close the open chunk and push everything to the file."""
        if not self.closed:
            self._writer.flush()
            self._last_flush = time.monotonic()
            self._chunk_t0 = None

    def close(self) -> None:
        if not self.closed:
            self._writer.finish()
            self._file.close()
            self.closed = True

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
