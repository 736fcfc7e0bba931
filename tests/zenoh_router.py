"""A Zenoh router for tests, standing in for zenohd: ``python -m tests.zenoh_router ENDPOINT``.

Listens on the endpoint (multicast scouting off), prints ``ready``, and routes until its stdin
closes.
"""

from __future__ import annotations

import sys

from transports.zenoh.transport import open_session


def main(endpoint: str) -> int:
    session = open_session(listen=[endpoint], mode="router")
    print("ready", flush=True)
    sys.stdin.read()
    session.close()  # type: ignore[no-untyped-call]
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
