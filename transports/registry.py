"""The table of the layer's plugins: a public name -> (module, attribute), imported on first use.

python-can's idiom (``can.interfaces.BACKENDS``): ``open_transport("zenoh:...")`` looks ``zenoh``
up here and imports :mod:`transports.zenoh.transport` only then, so importing the layer costs
nothing for the media a command does not use. One table holds three kinds of name: source
schemes (``can`` of ``can:socketcan:can0``), file suffixes (``.mcap``, the last suffix of a
path) and decoders by channel prefix (``mudpulse/``). The attribute is a class or a function
called with the rest of the spec (a scheme's), the path (a suffix's) or the stream and the
run's ``t0_s`` (a decoder's); a dotted attribute names a class's method.

Plugins of other layers (the simulated tool's ``sim:``, a test's decoder) join the table at run
time through ``add``, already imported, as python-can's entry points join ``BACKENDS``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Literal

Kind = Literal["scheme", "suffix", "decoder"]

_CAN_LOG = ("transports.can.logs", "CanLogTransport")

PLUGINS: dict[tuple[Kind, str], tuple[str, str]] = {
    ("scheme", "can"): ("transports.can.bus", "CanBusTransport"),
    ("scheme", "memory"): ("transports.testing.memory", "MemoryTransport.named"),
    ("scheme", "zenoh"): ("transports.zenoh.transport", "open_spec"),
    ("scheme", "wits"): ("transports.wits.transport", "open_spec"),
    ("suffix", ".mcap"): ("transports.mcap.source", "McapTransport"),
    ("suffix", ".log"): _CAN_LOG,
    ("suffix", ".asc"): _CAN_LOG,
    ("suffix", ".blf"): _CAN_LOG,
    ("suffix", ".trc"): _CAN_LOG,
    ("suffix", ".csv"): _CAN_LOG,
    ("suffix", ".db"): _CAN_LOG,
    ("suffix", ".mf4"): _CAN_LOG,
    ("suffix", ".gz"): ("transports.can.logs", "open_gzipped"),
    ("suffix", ".wits"): ("transports.wits.transport", "WitsFileTransport"),
    ("decoder", "can"): ("transports.can.decoder", "CanDecoder"),
    ("decoder", "mudpulse/"): ("transports.mudpulse.frame_decoder", "MudpulseStage"),
    ("decoder", "unparsed"): ("transports.unparsed", "UnparsedDecoder"),
    ("decoder", "wits"): ("transports.wits.depth_decoder", "WitsDepthDecoder"),
}
_LOADED: dict[tuple[Kind, str], object] = {}


def names(kind: Kind) -> list[str]:
    """The names of one kind in the table, sorted."""
    return sorted(name for k, name in PLUGINS if k == kind)


def load(kind: Kind, name: str) -> object | None:
    """The class or function registered as ``name`` (its module imported now if it was not
    yet), or None if the table has no such name."""
    key = (kind, name)
    if key not in _LOADED:
        if key not in PLUGINS:
            return None
        module, attr = PLUGINS[key]
        obj: object = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
        _LOADED[key] = obj
    return _LOADED[key]


def add(kind: Kind, name: str, obj: Callable[..., Any]) -> None:
    """Put an imported plugin in the table under ``name`` (replacing what was there)."""
    PLUGINS[(kind, name)] = (obj.__module__, obj.__qualname__)
    _LOADED[(kind, name)] = obj


__all__ = ["PLUGINS", "Kind", "add", "load", "names"]
