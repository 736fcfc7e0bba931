"""A live source as the live commands open it: quiet moments, and the monitor's gather.

A live source hands the runtime a quiet moment (nothing waiting) at most every ``QUIET_S``,
CAN and Zenoh: the sinks' periodic work (rerun's queue, the MCAP flush, the status line) and
the garbage collector's full passes are done there, between frames, not on one
(:mod:`pipeline.runtime.sinks.quiet`, :mod:`pipeline.runtime.quiet_gc`).
"""

from __future__ import annotations

from transports.base import Transport, open_transport

CAN_BATCH_S = 0.002  # gather CAN frames this long at most (a sample's frames come within 0.5 ms)
CAN_GAP_S = 0.0005  # and no longer than this after the last: the sample is whole
# a quiet moment at most this often: under rerun's 0.5 s, so that its flush falls there
QUIET_S = 0.4


def open_live(spec: str, gather: bool = True) -> Transport:
    """The source ``spec`` with a quiet moment every ``QUIET_S`` at most; with ``gather`` (the
    monitor), CAN frames gathered for ``CAN_BATCH_S`` at most, ``CAN_GAP_S`` after the last
    (``pipeline record`` keeps the bus's own gather). What the spec sets itself stays."""
    if spec.startswith("can:"):
        keys: list[tuple[str, float]] = [("quiet_s", QUIET_S)]
        if gather:
            keys = [("batch_s", CAN_BATCH_S), ("gap_s", CAN_GAP_S), *keys]
        for key, value in keys:
            if f"{key}=" not in spec:
                spec += ("&" if "?" in spec else "?") + f"{key}={value}"
    source = open_transport(spec)
    if spec.startswith("zenoh:") and hasattr(source, "quiet_s"):
        # the Zenoh transport's knob is an attribute, not a spec key; set by name, so that the
        # runtime does not import the medium (the registry did, for this spec)
        setattr(source, "quiet_s", QUIET_S)  # noqa: B010
    return source
