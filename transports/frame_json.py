"""Raw frames as JSON documents, what MCAP channels and Zenoh samples carry.

A CAN block is packed column-wise (``mwd.RawCanBlock``: hexadecimal columns, as candump prints
the payloads); any other frame is one document (``mwd.RawFrame``). The JSON schemas of both, for
the MCAP channels, are in :mod:`transports.mcap.format`.
"""

from __future__ import annotations

import base64
import binascii
import json
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from transports.base import FrameBlock, RawFrame
from transports.errors import RecordingError

CAN_BLOCK_FORMAT = "mwd-raw-can-block/1"
RAW_FRAME_FORMAT = "mwd-raw-frame/1"


def _hex(a: np.ndarray) -> str:
    return np.ascontiguousarray(a).tobytes().hex()


def encode_can_block(block: FrameBlock) -> bytes:
    n = len(block)
    head = json.dumps(
        {
            "format": CAN_BLOCK_FORMAT,
            "stream": block.stream,
            "channel": block.channel,
            "count": n,
            "t_first_s": float(block.t_s[0]) if n else 0.0,
            "t_last_s": float(block.t_s[-1]) if n else 0.0,
            "width": int(block.data.shape[1]),
        }
    )
    cols = (
        f'"t_s":"{_hex(block.t_s.astype("<f8", copy=False))}",'
        f'"can_id":"{_hex(block.can_id.astype("<u4", copy=False))}",'
        f'"dlc":"{_hex(block.dlc)}","flags":"{_hex(block.flags)}",'
        f'"data":"{_hex(block.data)}"'
    )
    return (head[:-1] + "," + cols + "}").encode("ascii")


def _column(doc: dict[str, Any], key: str, dtype: str, count: int) -> np.ndarray:
    try:
        raw = binascii.unhexlify(doc[key])
    except (KeyError, TypeError, binascii.Error) as exc:
        raise RecordingError(f"raw CAN block: column {key!r} unreadable ({exc})") from None
    a = np.frombuffer(raw, dtype=dtype)
    if a.size != count:
        raise RecordingError(f"raw CAN block: column {key!r} has {a.size} values, not {count}")
    return a


_COLUMNS = ("t_s", "can_id", "dlc", "flags", "data")


def _split_columns(data: bytes) -> dict[str, Any] | None:
    """The header parsed and the hex columns sliced out, without a JSON parse of the columns.

    The writer puts the small header first and the five columns last, in ``_COLUMNS`` order;
    hex holds no quote or escape, so each column ends at the next quote. Anything else (a
    message from another writer) returns None and is parsed as plain JSON.
    """
    start = data.find(b',"t_s":"')
    if start < 0 or not data.endswith(b'"}'):
        return None
    try:
        doc: dict[str, Any] = json.loads(data[:start] + b"}")
    except ValueError:
        return None
    pos = start + 1
    for key in _COLUMNS:
        tag = b'"' + key.encode() + b'":"'
        if data[pos : pos + len(tag)] != tag:
            return None
        end = data.find(b'"', pos + len(tag))
        if end < 0:
            return None
        doc[key] = data[pos + len(tag) : end]
        pos = end + 2  # past '",'
    return doc


def decode_can_block(data: bytes | memoryview) -> FrameBlock:
    """The block of an ``mwd.RawCanBlock`` message; RecordingError if it is damaged."""
    raw = bytes(data)
    try:
        doc = _split_columns(raw) or json.loads(raw)
        n = int(doc["count"])
        width = int(doc["width"])
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordingError(f"raw CAN block is not readable JSON ({exc})") from None
    if doc.get("format") != CAN_BLOCK_FORMAT:
        raise RecordingError(
            f"raw CAN block format {doc.get('format')!r} is not {CAN_BLOCK_FORMAT}"
        )
    if width < 8:
        raise RecordingError(f"raw CAN block width {width} < 8")
    return FrameBlock(
        _column(doc, "t_s", "<f8", n).astype(np.float64),
        _column(doc, "can_id", "<u4", n).astype(np.uint32),
        _column(doc, "dlc", "u1", n),
        _column(doc, "data", "u1", n * width).reshape(n, width),
        _column(doc, "flags", "u1", n),
        str(doc.get("stream", "")),
        str(doc.get("channel", "can")),
        encoded=((n, raw),),
    )


# the head after the count, its width to be put in (``%``): any width in ``_BLOCK_HEAD``, the
# first message's in ``decode_can_blocks``' match of a block's later messages
_HEAD_AFTER_COUNT = rb'(\d+), "t_first_s": [^,]+, "t_last_s": [^,]+, "width": %b,"t_s":"'
# what ``encode_can_block`` writes before the columns (json.dumps' separators, its key order)
_BLOCK_HEAD = re.compile(
    rb'\{"format": "' + re.escape(CAN_BLOCK_FORMAT.encode()) + rb'", "stream": ("[^"\\]*"), '
    rb'"channel": ("[^"\\]*"), "count": ' + _HEAD_AFTER_COUNT % rb"(\d+)"
)
_SEPARATORS = (b'","can_id":"', b'","dlc":"', b'","flags":"', b'","data":"', b'"}')


def decode_can_blocks(messages: Sequence[bytes]) -> FrameBlock | None:
    """Consecutive ``mwd.RawCanBlock`` messages of one stream as one block: what a replay
    reads, at a few microseconds a message.

    Each column of each message is unpacked where it lies (``binascii`` reads the hex through a
    view of the message, never a copy of it) and the binary columns joined: the hex of a
    replay is 25 MB, whose every extra copy costs more than its unpacking. After the first
    message, one match of a head with its stream, channel and width written in says that a
    message is of the same block, and the columns' places are worked out once per frame count
    (:func:`_layout`): a message's own cost is a match, its length and the five separators
    checked, and the five columns unpacked.

    Only messages exactly as :func:`encode_can_block` writes them, of one stream, channel and
    width, are taken; for anything else (another writer, a damaged message) the answer is
    None, and the caller reads them one by one with :func:`decode_can_block`, which says what is
    wrong with which. The block keeps the messages (``encoded``).
    """
    first = _BLOCK_HEAD.match(messages[0]) if messages else None
    if first is None or int(first[4]) < 8:
        return None
    width = int(first[4])
    same = re.compile(re.escape(messages[0][: first.start(3)]) + _HEAD_AFTER_COUNT % first[4])
    layouts: dict[int, _Layout] = {}
    t_s: list[bytes] = []
    can_id: list[bytes] = []
    dlc: list[bytes] = []
    flags: list[bytes] = []
    data: list[bytes] = []
    counts = []
    unhex = binascii.unhexlify
    sep0, sep1, sep2, sep3, sep4 = _SEPARATORS
    try:
        for raw in messages:
            head = same.match(raw)
            if head is None:
                return None
            n = int(head[1])
            layout = layouts.get(n)
            if layout is None:
                layout = layouts[n] = _layout(n, width)
            ((a0, b0), (a1, b1), (a2, b2), (a3, b3), (a4, b4)), size = layout
            e = head.end()
            if not (
                len(raw) == e + size
                and raw.startswith(sep0, e + b0)
                and raw.startswith(sep1, e + b1)
                and raw.startswith(sep2, e + b2)
                and raw.startswith(sep3, e + b3)
                and raw.startswith(sep4, e + b4)
            ):
                return None
            view = memoryview(raw)
            t_s.append(unhex(view[e + a0 : e + b0]))
            can_id.append(unhex(view[e + a1 : e + b1]))
            dlc.append(unhex(view[e + a2 : e + b2]))
            flags.append(unhex(view[e + a3 : e + b3]))
            data.append(unhex(view[e + a4 : e + b4]))
            counts.append(n)
        stream, channel = json.loads(first[1]), json.loads(first[2])
    except (binascii.Error, ValueError):
        return None
    join = b"".join
    return FrameBlock(
        np.frombuffer(join(t_s), dtype="<f8").astype(np.float64),
        np.frombuffer(join(can_id), dtype="<u4").astype(np.uint32),
        np.frombuffer(join(dlc), dtype=np.uint8),
        np.frombuffer(join(data), dtype=np.uint8).reshape(-1, width),
        np.frombuffer(join(flags), dtype=np.uint8),
        str(stream),
        str(channel),
        encoded=tuple(zip(counts, messages, strict=True)),
    )


# hex characters a frame takes in the columns before ``data`` (t_s, can_id, dlc, flags)
_HEX_PER_FRAME = (16, 8, 2, 2)
# where each column of a message of n frames lies after its head, (start, end), and the length
# of what follows the head
_Layout = tuple[tuple[tuple[int, int], ...], int]


def _layout(n: int, width: int) -> _Layout:
    spans = []
    pos = 0
    for size, sep in zip((*_HEX_PER_FRAME, 2 * width), _SEPARATORS, strict=True):
        spans.append((pos, pos + size * n))
        pos += size * n + len(sep)
    return tuple(spans), pos


def encode_raw_frame(frame: RawFrame) -> bytes:
    doc: dict[str, Any] = {
        "format": RAW_FRAME_FORMAT,
        "t_s": frame.t_s,
        "channel": frame.channel,
        "stream": frame.stream,
        "can_id": frame.can_id,
    }
    try:
        doc["text"] = frame.data.decode("utf-8")
    except UnicodeDecodeError:
        doc["base64"] = base64.b64encode(frame.data).decode("ascii")
    return json.dumps(doc, ensure_ascii=False).encode("utf-8")


def decode_raw_frame(data: bytes | memoryview) -> RawFrame:
    try:
        doc = json.loads(bytes(data))
        payload = (
            doc["text"].encode("utf-8")
            if "text" in doc
            else base64.b64decode(doc.get("base64", ""), validate=True)
        )
        return RawFrame(
            float(doc["t_s"]),
            str(doc["channel"]),
            payload,
            int(doc.get("can_id", -1)),
            str(doc.get("stream", "")),
        )
    except (ValueError, KeyError, TypeError, binascii.Error) as exc:
        raise RecordingError(f"raw frame message is not readable ({exc})") from None
