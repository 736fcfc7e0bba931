"""Everything that moves bytes: CAN, mud-pulse over Zenoh, MCAP recordings.

Importing the package registers every transport (by scheme and file suffix) and every decoder
(by channel prefix) listed in ``_PLUGINS``.
"""

import importlib

_PLUGINS = (
    "transports.memory",
    "transports.unparsed",
    "transports.can_decoder",
    "transports.can_logs",
    "transports.can_bus",
    "transports.mcap_source",
    "transports.mudpulse",
    "transports.zenohbus",
)

for _name in _PLUGINS:
    importlib.import_module(_name)
