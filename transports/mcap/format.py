"""How raw frames are written in MCAP: JSON-schema channels, CAN frames in packed blocks.

Every channel has a JSON schema and JSON messages, so Foxglove (or any MCAP tool) opens every
channel. Raw CAN frames travel as blocks (``mwd.RawCanBlock``): one message holds a column of
receive times, ids, lengths, flags and payloads, so that a replay reads a few large messages
rather than one per frame (a Python JSON parse per frame could not reach a million samples a
second). The columns are hexadecimal (JSON-schema ``contentEncoding: base16``) of
little-endian arrays: four times faster to decode than base64, smaller once compressed
(byte-aligned), and the payload column reads as candump prints payloads. Other raw frames
(mud-pulse JSON, the ``unparsed`` channel) are one message each (``mwd.RawFrame``), their bytes
kept exactly: as text when they are UTF-8, else base64.

Raw channels are named ``/raw/<channel>[/<stream>]`` and carry their channel and stream in the
channel metadata (``mwd.channel``, ``mwd.stream``, ``mwd.kind = raw``), so a reader never
parses topics. Times: ``log_time`` is the first frame's receive time in ns; the exact float
seconds are inside the message, so a replay of a recording is bit for bit the original run.
"""

from __future__ import annotations

from typing import Any

from transports.frame_json import CAN_BLOCK_FORMAT, RAW_FRAME_FORMAT

RAW_KIND = "raw"

_HEX = {"type": "string", "contentEncoding": "base16"}
_B64 = {"type": "string", "contentEncoding": "base64"}

RAW_CAN_BLOCK_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.RawCanBlock",
    "description": "A block of raw CAN frames of one stream exactly as received, column-wise. "
    "Columns are hexadecimal (base16) of little-endian arrays of `count` values: `data` reads "
    "as candump prints payloads, `width` bytes a frame.",
    "type": "object",
    "properties": {
        "format": {"type": "string", "const": CAN_BLOCK_FORMAT},
        "stream": {"type": "string", "description": "tool / bus channel"},
        "channel": {"type": "string", "description": "frame channel, 'can'"},
        "count": {"type": "integer", "description": "frames in the block"},
        "t_first_s": {"type": "number", "description": "receive time of the first frame, s"},
        "t_last_s": {"type": "number", "description": "receive time of the last frame, s"},
        "width": {"type": "integer", "description": "payload bytes per frame in `data` (>= 8)"},
        "t_s": {**_HEX, "description": "float64 receive times, s (source clock)"},
        "can_id": {
            **_HEX,
            "description": "uint32 ids; bit 31 extended, bit 30 remote, bit 29 error (SocketCAN)",
        },
        "dlc": {**_HEX, "description": "uint8 payload lengths, bytes"},
        "flags": {**_HEX, "description": "uint8: 1 CAN FD, 2 bit-rate switch, 4 ESI, 8 sent"},
        "data": {**_HEX, "description": "uint8 payloads, `width` bytes each, zero-padded"},
    },
    "required": ["format", "stream", "count", "t_s", "can_id", "dlc", "flags", "width", "data"],
}

RAW_FRAME_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.RawFrame",
    "description": "One raw frame exactly as received: its bytes as `text` (UTF-8) or `base64`.",
    "type": "object",
    "properties": {
        "format": {"type": "string", "const": RAW_FRAME_FORMAT},
        "t_s": {"type": "number", "description": "receive time, s (source clock)"},
        "channel": {"type": "string"},
        "stream": {"type": "string"},
        "can_id": {"type": "integer", "description": "-1 for frames that are not CAN"},
        "text": {"type": "string", "description": "the bytes, when they are UTF-8"},
        "base64": {**_B64, "description": "the bytes, when they are not UTF-8"},
    },
    "required": ["format", "t_s", "channel", "stream"],
}


def raw_topic(channel: str, stream: str) -> str:
    """``/raw/<channel>[/<stream>]``; the rig's WITS lines on ``/wits/<stream>`` (rig.md)."""
    if channel == "wits":
        return f"/wits/{stream or 'rig'}"
    return f"/raw/{channel}" + (f"/{stream}" if stream else "")
