"""Everything that moves bytes: CAN, mud-pulse over Zenoh, MCAP recordings.

Importing the package registers every transport (by scheme and file suffix) and every decoder
(by channel prefix) listed in ``_PLUGINS``.
"""

import importlib

_PLUGINS = (
    "transports.testing.memory",
    "transports.unparsed",
    "transports.can.decoder",
    "transports.can.logs",
    "transports.can.bus",
    "transports.mcap.source",
    "transports.mudpulse",
    "transports.zenoh.transport",
)

for _name in _PLUGINS:
    importlib.import_module(_name)
