"""The exceptions of the transports layer: what moving and reading bytes can go wrong with.

Both are :class:`estimators.errors.MwdError` s (one line naming where, what), so the CLI
reports them as it reports every input error.
"""

from __future__ import annotations

from estimators.errors import InputError, MwdError


class RecordingError(InputError):
    """A recording (MCAP, CAN log, pressure file) that cannot be read."""


class TransportError(MwdError):
    """A transport could not be opened or failed while running."""


__all__ = ["RecordingError", "TransportError"]
