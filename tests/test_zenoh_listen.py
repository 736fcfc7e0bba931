"""A Zenoh peer or router not told where to listen listens on this host only (issue 12, item
11): Zenoh's own default, tcp/[::], bound every interface of a rig's computer."""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path

from tests.test_zenoh_mudpulse import _free_port
from transports.zenoh.transport import open_session, session_config

LISTEN = "0A"  # the TCP state in /proc/net/tcp*


def _listening() -> set[tuple[str, int]]:
    """(address, port) of every TCP socket this process listens on, from /proc (Linux)."""
    mine = set()
    for fd in Path("/proc/self/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            mine.add(target[len("socket:[") : -1])
    out = set()
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/self/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == LISTEN and cols[9] in mine:
                addr_hex, port_hex = cols[1].split(":")
                raw = bytes.fromhex(addr_hex)
                # /proc prints the address as 32-bit words in host (little-endian) order
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
                out.add((str(ipaddress.ip_address(words)), int(port_hex, 16)))
    return out


def test_a_peer_without_listen_listens_on_127_0_0_1_only() -> None:
    before = _listening()
    session = open_session(mode="peer")
    try:
        new = _listening() - before
    finally:
        session.close()  # type: ignore[no-untyped-call]
    assert new  # it does listen (a peer others can connect to)
    assert {ip for ip, _ in new} == {"127.0.0.1"}


def test_an_explicit_listen_endpoint_is_kept() -> None:
    port = _free_port()
    before = _listening()
    session = open_session(listen=[f"tcp/127.0.0.1:{port}"], mode="peer")
    try:
        new = _listening() - before
    finally:
        session.close()  # type: ignore[no-untyped-call]
    assert new == {("127.0.0.1", port)}


def test_a_router_defaults_to_the_zenoh_port_on_127_0_0_1() -> None:
    # not opened: port 7447 may be taken by another router on this machine
    cfg = session_config(mode="router")
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
