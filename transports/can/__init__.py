"""The tool's CAN bus: its database, the codec both ways, log files and live buses.

Owns the DBC as numpy bit operations (``dbc``; the database ships in ``data/``), frames to samples
(``decoder``) and back (``encoder``), log files of every format python-can reads (``logs``, with
the fast candump reader ``candump``) and live python-can buses (``bus``). Imports the transports
core (``transports.base``, ``decode``, ``unparsed``, ``errors``) and :mod:`estimators.core`.
"""

from transports.can.encoder import encode_samples
from transports.can.logs import LOG_SUFFIXES, TEXT_FORMATS, CanLogTransport, write_log

__all__ = [
    "LOG_SUFFIXES",
    "TEXT_FORMATS",
    "CanLogTransport",
    "encode_samples",
    "write_log",
]
