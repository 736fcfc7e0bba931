"""MCAP recordings: the channels' schemas, the crash-safe recorder, and reading back.

Owns the channel layout and JSON schemas (``format``), the recorder (``recorder``: raw frames
first, chunked by time; ``writer``: its MCAP writer and ``recover``'s, ``mcap``'s file byte
for byte, chunks compressed on a worker thread) and the reader (``source``: whole, cut or
damaged files, replay of the raw channels, ``recover``; ``chunk_index``: where a whole file's
chunks are, so that damage costs at most a chunk). Imports the transports core.
"""

from transports.mcap.recorder import McapRecorder
from transports.mcap.source import McapTransport, recover, status_text

__all__ = [
    "McapRecorder",
    "McapTransport",
    "recover",
    "status_text",
]
