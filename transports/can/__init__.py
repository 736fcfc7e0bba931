"""The tool's CAN bus: its database, the codec both ways, log files and live buses.

Owns the DBC as numpy bit operations (``dbc``; the database ships in ``data/``), frames to samples
(``decoder``) and back (``encoder``), log files of every format python-can reads (``logs``, with
the fast candump reader ``candump`` and its column-wise parser ``candump_columns``) and live
python-can buses (``bus``). Imports the transports core (``transports.base``, ``decode``,
``unparsed``, ``errors``) and :mod:`estimators.core`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # python-can and cantools take a few tenths of a second: imported on first use
    from transports.can.dbc import voltage_ranges
    from transports.can.encoder import encode_samples
    from transports.can.logs import LOG_SUFFIXES, TEXT_FORMATS, CanLogTransport, write_log

_LAZY = {
    "encode_samples": "transports.can.encoder",
    "LOG_SUFFIXES": "transports.can.logs",
    "TEXT_FORMATS": "transports.can.logs",
    "CanLogTransport": "transports.can.logs",
    "write_log": "transports.can.logs",
    "voltage_ranges": "transports.can.dbc",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "LOG_SUFFIXES",
    "TEXT_FORMATS",
    "CanLogTransport",
    "encode_samples",
    "voltage_ranges",
    "write_log",
]
