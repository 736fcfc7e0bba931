"""A served run (``pipeline monitor --serve``) is kept in the run's folder as well and
compacted at the end, as a recorded one (issue 15): the server's own copy cannot be compacted."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
from collections import Counter
from pathlib import Path

from rerun.chunk import RrdReader

from pipeline.runtime.sinks import rerun_blueprint as bp
from tests.conftest import ROOT

DEADLINE_S = 240.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_served_run_is_kept_compacted(tmp_path: Path) -> None:
    grpc, web = _free_port(), _free_port()
    monitor = subprocess.Popen(
        [
            *(sys.executable, "-m", "pipeline", "monitor", "--serve", "--speed", "0"),
            *("--stations", "3", "--station-s", "30", "--drill-s", "60", "--quiet"),
            *("--grpc-port", str(grpc), "--web-port", str(web), "--out", str(tmp_path)),
        ],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    lines: list[str] = []
    served = threading.Event()

    def follow() -> None:
        assert monitor.stderr is not None
        for line in monitor.stderr:
            lines.append(line)
            if "still serving" in line:
                served.set()

    reader = threading.Thread(target=follow, daemon=True)
    reader.start()
    try:
        assert served.wait(DEADLINE_S), "".join(lines)
    finally:
        monitor.send_signal(signal.SIGINT)
        monitor.wait(timeout=60)
        reader.join(timeout=10)
        if monitor.stderr is not None:
            monitor.stderr.close()
    assert monitor.returncode == 0, "".join(lines)
    rrd = tmp_path / "run.rrd"
    assert any(str(rrd) in line for line in lines if "wrote" in line), "".join(lines)
    chunks = Counter(c.entity_path for c in RrdReader(rrd).stream().to_chunks())
    assert chunks[f"{bp.INC}/survey"] >= 1  # the surveys are in it
    assert max(chunks.values()) <= 2, chunks.most_common(3)  # a chunk or two per entity
