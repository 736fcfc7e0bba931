"""Transports for tests: an in-memory transport (httpx's ``MockTransport``) and a null modem.

``memory`` serves frames from a list or a queue (scheme ``memory:``); ``null_modem`` makes two
pseudo-terminals back to back, as ``socat pty pty`` does, for slcan across processes. Imports the
transports core.
"""

__all__: list[str] = []
