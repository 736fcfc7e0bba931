"""A fleet across processes on a Zenoh mesh (issue 15), scaled down: 8 simulated tools published
from 2 processes on one router, linked to a second router that 4 `pipeline monitor` processes
use, each with ``--key`` for a quarter of the key space. Every tool's survey CSV rows are byte
for byte those of the same tool processed alone; one monitor is stopped (SIGINT) in the middle
of the run and started again: the new one takes its tools' history from their publishers and
has every station of them once, the same rows again; what the stopped one wrote is a prefix.
The publishers stay up after the run, as surface decoders do, so the restarted monitor has its
tools whether it comes back before their run ends or, on a loaded machine, after.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from tests.conftest import ROOT, run_cli
from tests.zenoh_mesh import (
    QUARTERS,
    alone_rows,
    mesh_fleet,
    publisher_result,
    quarter_key,
    read_rows,
    reaped,
    start_monitor,
    start_publisher,
    two_routers,
    write_calibrations,
    write_publisher_files,
)
from transports.errors import TransportError
from transports.zenoh.transport import key_expression

CAL = ROOT / "recordings" / "healthy" / "cal_true.json"
N_TOOLS = 8
N_SIMULATED = 4
N_PUBLISHERS = 2
SPEED = 40.0
STATIONS = 4
IDLE_S = 15.0
DOWN_S = 4.0  # stations arrive while it is down (a station every 5 s at this speed)
START_TIMEOUT_S = 180.0  # four monitors starting at once on a loaded machine


def _wait_for_a_survey(path: Path) -> None:
    """Until the monitor has written its first survey row (its CSV is flushed every 2 s)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if path.exists() and len(path.read_text().splitlines()) > 1:
            return
        time.sleep(0.2)
    pytest.fail(f"{path}: no survey within {START_TIMEOUT_S:g} s")


@pytest.mark.slow
def test_fleet_over_two_routers_and_four_monitors(
    tmp_path: Path, report: Callable[[str], None]
) -> None:
    tools = mesh_fleet(N_TOOLS, N_SIMULATED)
    cals = write_calibrations(tools, tmp_path / "cals")
    files = write_publisher_files(tools, tmp_path, N_PUBLISHERS)
    alone = {t.stream: alone_rows(t, tmp_path / f"alone_{t.serial}.csv") for t in tools}
    assert all(len(rows) == STATIONS for rows in alone.values())

    with two_routers() as routers, reaped([]) as procs:
        pub_router, mon_router = routers.publishers, routers.monitors
        monitors = [
            start_monitor(mon_router, quarter_key(m), cals, tmp_path / f"m{m}", IDLE_S)
            for m in range(QUARTERS)
        ]
        publishers = [start_publisher(pub_router, f, SPEED, linger=True) for f in files]
        procs += [*monitors, *publishers]
        _wait_for_a_survey(tmp_path / "m0" / "surveys.csv")
        monitors[0].send_signal(signal.SIGINT)
        _, err0 = monitors[0].communicate(timeout=60)
        assert monitors[0].returncode == 0, err0
        time.sleep(DOWN_S)
        again = start_monitor(mon_router, quarter_key(0), cals, tmp_path / "m0-again", IDLE_S)
        procs.append(again)
        for m in [*monitors[1:], again]:
            _, err = m.communicate(timeout=300)
            assert m.returncode == 0, err
        sent = [publisher_result(p, 60) for p in publishers]

    assert sum(int(str(s["published"])) for s in sent) == sum(len(t.messages) for t in tools)
    outputs = {q: tmp_path / f"m{q}" / "surveys.csv" for q in range(1, QUARTERS)}
    outputs[0] = tmp_path / "m0-again" / "surveys.csv"
    for q, path in outputs.items():
        rows = read_rows(path)
        mine = [t for t in tools if t.stream.startswith(f"rig-{q}")]
        assert {r["stream"] for r in rows} == {t.stream for t in mine}, path
        for t in mine:
            got = [r for r in rows if r["stream"] == t.stream]
            assert got == alone[t.stream], (q, t.stream)  # every column, as printed
    stopped = read_rows(tmp_path / "m0" / "surveys.csv")
    for t in (t for t in tools if t.stream.startswith("rig-0")):
        before = [r for r in stopped if r["stream"] == t.stream]
        assert before == alone[t.stream][: len(before)]
        assert len(before) < STATIONS, "the monitor was stopped after the run: nothing shown"
    report(
        f"fleet mesh: {N_TOOLS} tools from {N_PUBLISHERS} processes, 2 routers, {QUARTERS} "
        f"monitors by --key; monitor 0 stopped at its first survey, {DOWN_S:g} s down: "
        f"{sum(len(r) for r in alone.values())} surveys, each once, as alone"
    )


def test_key_expressions_take_a_glob_within_a_name() -> None:
    assert key_expression("mwd/rig-0*/**") == "mwd/rig-0$*/**"  # Zenoh's spelling
    assert key_expression("mwd/**") == "mwd/**"
    assert key_expression("mwd/*/5101/frames/*") == "mwd/*/5101/frames/*"
    assert key_expression("mwd/rig-0$*/**") == "mwd/rig-0$*/**"
    wanted = zenoh.KeyExpr(key_expression(quarter_key(1)))
    assert wanted.intersects("mwd/rig-105/7005/frames/survey")
    assert not wanted.intersects("mwd/rig-204/7004/frames/survey")
    with pytest.raises(TransportError, match="not a Zenoh key expression"):
        key_expression("mwd/a/")


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (("--key", "mwd/**"), "is for a zenoh:ENDPOINT source, not sim"),
        (
            ("--source", "zenoh:tcp/127.0.0.1:9", "--cal", str(CAL), "--key", "mwd//x"),
            "is not a Zenoh key expression",
        ),
    ],
)
def test_a_bad_key_is_one_line_and_exit_2(args: tuple[str, ...], says: str, tmp_path: Path) -> None:
    r = run_cli("monitor", *args, "--out", tmp_path / "out", timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1
    assert says in r.stderr
    assert not (tmp_path / "out").exists()
