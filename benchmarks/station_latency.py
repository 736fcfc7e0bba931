"""Each station's latency in the live rows' run (issue 15), not only their p99.

    python -m benchmarks.station_latency [can|zenoh ...]

The run of ``bench_monitor``'s latency rows (a 100 Hz simulated tool sending in real time from
another process, over slcan on a pseudo-terminal pair or as CAN blocks over a Zenoh router; the
monitor's whole pipeline, rerun included), without its bare-medium and medium's-share parts:
prints, per medium, the frame completing each station to its survey logged (the last station
waits for the end of input and is left out), and every frame's p50 and p99. Asserts nothing;
the table's rows are ``bench_monitor``'s.

Round 20, main (a19d11b) and the branch in turns, max of each run's stations (slcan / Zenoh):
at load 0.2 to 0.5, main 6.25 / 7.51 and 8.40 / 8.00 ms, the branch 7.91 / 8.26 and 7.74 /
5.03 ms; every frame p50 1.88 to 2.53 ms on main, 1.30 to 1.49 on the branch. At load 0.7 to
6, main 29.78 / 8.79 and 8.06 / 6.94, the branch 10.40 / 6.34 and 6.78 / 6.44. A station frame
takes some 0.7 ms less CPU on the branch (``benchmarks.station_frame``), yet single stations
still take 6 to 8 ms either way: what decides the row is not that frame's own work.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.bench_monitor import _null_modem_process, _router, monitored_run


def station_latencies(kind: str, folder: Path) -> tuple[list[float], float, float]:
    """Per station, frame sent to survey logged (ms), and every frame's p50 and p99 (ms)."""
    sent_file = folder / f"{kind}-sent.npy"
    with _null_modem_process() if kind == "can" else _router() as (tool_side, pipeline_side):
        _, probe = monitored_run(kind, folder, pipeline_side, tool_side, sent_file)
    sent = np.load(sent_file)
    last = max((st for st, _, _ in probe.surveys), default=-1)
    surveys = [1e3 * (done - sent[i]) for st, i, done in probe.surveys if st != last]
    frames = 1e3 * probe.latencies(sent)
    return surveys, float(np.percentile(frames, 50)), float(np.percentile(frames, 99))


def main(kinds: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for kind in kinds or ["can", "zenoh"]:
            surveys, p50, p99 = station_latencies(kind, Path(tmp))
            each = " ".join(f"{v:.2f}" for v in surveys)
            print(
                f"{kind}: station -> survey logged ms: {each} (max {max(surveys):.2f}); "
                f"every frame p50 {p50:.2f} p99 {p99:.2f} ms"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
