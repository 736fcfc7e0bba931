"""Zenoh: the mud-pulse keys of mudpulse.md, sessions on explicit endpoints, and a transport.

Imports the transports core.
"""

from transports.zenoh.transport import PRESSURE_CHANNEL, ZenohTransport, pressure_block

__all__ = [
    "PRESSURE_CHANNEL",
    "ZenohTransport",
    "pressure_block",
]
