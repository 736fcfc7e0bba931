"""Two pseudo-terminals back to back, a null modem (what ``socat pty pty`` makes).

What a USB-CAN adapter looks like to python-can's ``slcan`` interface, without one: the tool
side writes SLCAN lines to one end, the pipeline opens the other as its serial port. For tests,
benchmarks and trying a live slcan source on a machine without CAN hardware.
"""

from __future__ import annotations

import os
import pty
import select
import threading
import tty
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def null_modem(poll_s: float = 0.05) -> Iterator[tuple[str, str]]:
    """Yields the two ends' device paths; bytes written to one are read from the other."""
    m1, s1 = pty.openpty()
    m2, s2 = pty.openpty()
    for fd in (s1, s2):
        tty.setraw(fd)
    stop = threading.Event()

    def relay() -> None:
        while not stop.is_set():
            ready, _, _ = select.select([m1, m2], [], [], poll_s)
            for fd in ready:
                try:
                    data = os.read(fd, 65536)
                except OSError:  # the other end closed
                    return
                os.write(m2 if fd == m1 else m1, data)

    worker = threading.Thread(target=relay, daemon=True)
    worker.start()
    try:
        yield os.ttyname(s1), os.ttyname(s2)
    finally:
        stop.set()
        worker.join(timeout=2)
        for fd in (m1, s1, m2, s2):
            os.close(fd)
