"""The chain one station at a time (issue 15): what a replay gives never depends on how the
source batched its frames.

The same recording (``recordings/jar-damaged``: a jar impact, then B's bias jump, so the
doctor's judgements hold and restart the drift tracker) is handed to ``pipeline replay`` and
``pipeline doctor`` in batches of 1 frame (a live bus), 15 s, 65,536 frames (a CAN log's) and
the whole file at once: the survey CSV and every line of the terminal (the alerts, each survey
as first made and as revised, the tracker's warnings) are byte-identical to the 1-frame
replay's, which is what a live run does (each frame through the whole chain before the next),
and the doctor's JSON to its golden (the doctor's chain has no alerts; one frame at a time it
takes a minute more and is left out). The same run written as a candump log replays to the
MCAP's surveys and lines.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

import transports.base
from estimators.core.stations import StationReading
from pipeline.cli import main
from pipeline.runtime import recording
from pipeline.runtime.records import StreamBatch
from pipeline.runtime.stages.base import cut_at_stations
from tests.conftest import ROOT, run_cli
from transports.base import FrameBlock, Item, RawFrame, Transport
from transports.decode import Event, EventKind

REF = ("--site", "31.32,48.68", "--date", "2026-12-01")
JAR = ROOT / "recordings" / "jar-damaged"
GOLDEN = ROOT / "tests" / "data" / "golden"
BATCHINGS = ("1 frame", "15 s", "65536 frames", "whole file")


class Rebatched(Transport):
    """A recording's items, re-cut into batches: ``frames`` per batch, or ``seconds`` of
    receive time, or all in one (neither given)."""

    def __init__(self, items: Sequence[Item], frames: int = 0, seconds: float = 0.0) -> None:
        self.batches = list(_batches(list(_frames(items)), frames, seconds))

    def receive(self, timeout_s: float | None = None) -> RawFrame | None:
        raise NotImplementedError  # the runtime takes batches

    def receive_batch(self, max_frames: int = 4096, timeout_s: float | None = None) -> list[Item]:
        return list(self.batches.pop(0)) if self.batches else []

    @property
    def at_end(self) -> bool:
        return not self.batches


def _frames(items: Sequence[Item]) -> Iterator[RawFrame]:
    for item in items:
        if isinstance(item, FrameBlock):
            yield from item.frames()
        else:
            yield item


def _batches(frames: list[RawFrame], n: int, seconds: float) -> Iterator[list[RawFrame]]:
    if not n and not seconds:
        yield frames
        return
    batch: list[RawFrame] = []
    for f in frames:
        if batch and (len(batch) == n or (seconds and f.t_s - batch[0].t_s >= seconds)):
            yield batch
            batch = []
        batch.append(f)
    if batch:
        yield batch


CUTS = {
    "1 frame": (1, 0.0),
    "15 s": (0, 15.0),
    "65536 frames": (65536, 0.0),
    "whole file": (0, 0.0),
}


@pytest.fixture(scope="module")
def items() -> list[Item]:
    """Every item of the recording, read once."""
    source = transports.base.open_transport(str(JAR / "run.mcap"))
    out: list[Item] = []
    with source:
        while not source.at_end:
            out += source.receive_batch(1 << 30)
    return out


def _cli(
    monkeypatch: pytest.MonkeyPatch, items: list[Item], batching: str, *args: str
) -> tuple[int, str, str]:
    """``pipeline ARGS`` in-process, its recording's frames in ``batching``'s batches."""

    def opener(spec: str) -> Transport:
        return Rebatched(items, *CUTS[batching])

    with monkeypatch.context() as m:
        m.setattr(transports.base, "open_transport", opener)
        m.setattr(recording, "open_transport", opener)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def _lines(stderr: str) -> list[str]:
    """The terminal's lines, less the closing count (it gives the time taken)."""
    return [line for line in stderr.splitlines() if " frames, " not in line]


@pytest.fixture(scope="module")
def replays(
    items: list[Item], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, tuple[bytes, list[str], str]]:
    """Each batching's survey CSV, terminal lines and doctor JSON."""
    out: dict[str, tuple[bytes, list[str], str]] = {}
    folder = tmp_path_factory.mktemp("batchings")
    with pytest.MonkeyPatch.context() as monkeypatch:
        for batching in BATCHINGS:
            csv = folder / f"{batching}.csv"
            code, _, err = _cli(
                monkeypatch, items, batching, "replay", str(JAR / "run.mcap"), "--cal",
                str(JAR / "cal_true.json"), *REF, "--surveys", str(csv),
            )  # fmt: skip
            assert code == 0, err
            doctor = ""
            if batching != "1 frame":  # its chain has no alerts: the golden is its oracle
                d_code, doctor, d_err = _cli(
                    monkeypatch, items, batching, "doctor", "recordings/jar-damaged/run.mcap",
                    "--cal", "recordings/jar-damaged/cal_true.json", *REF, "--json",
                )  # fmt: skip
                assert d_code == 1, d_err
            out[batching] = (csv.read_bytes(), _lines(err), doctor)
    return out


@pytest.mark.parametrize("batching", BATCHINGS[1:])
def test_every_batching_gives_what_one_frame_at_a_time_gives(
    replays: dict[str, tuple[bytes, list[str], str]], batching: str
) -> None:
    csv, lines, doctor = replays[batching]
    one_csv, one_lines, _ = replays["1 frame"]
    assert csv == one_csv
    assert lines == one_lines
    assert doctor == (GOLDEN / "doctor-jar-damaged.json").read_text()


def test_the_frame_by_frame_replay_is_the_golden_one(
    replays: dict[str, tuple[bytes, list[str], str]],
) -> None:
    """The golden was made in 15 s blocks; frame by frame gives it too, with its alerts."""
    csv, lines, _ = replays["1 frame"]
    assert csv == (GOLDEN / "replay-jar-damaged.csv").read_bytes()
    assert sum("ALERT" in line for line in lines) == 7  # the jar, then 6 judgements


def test_each_judgement_comes_with_its_station(
    replays: dict[str, tuple[bytes, list[str], str]],
) -> None:
    """The k-th judgement after the jar (after station 5) comes before station 5 + k's survey
    line and after station 4 + k's: the lines come out in station order."""
    lines = replays["whole file"][1]
    order = []
    for line in lines:
        if "stations after the jar)" in line:
            k = int(line.split("(")[1].split(" of ")[0])
            order.append(("alert", 5 + k))
        elif " at " in line and "] station " in line and " rev " not in line:
            order.append(("survey", int(line.split("] station ")[1].split()[0])))
    judged = [n for kind, n in order if kind == "alert"]
    assert judged == [6, 7, 8, 9, 10, 11]
    for n in judged:
        at = order.index(("alert", n))
        assert order[at - 1] == ("survey", n - 1)
        assert ("survey", n) in order[at + 1 : at + 2]


def test_the_candump_log_of_the_run_replays_as_its_mcap(tmp_path: Path) -> None:
    """The jar-damaged run written as a candump log (the recording's README command, with
    ``can-log``), replayed from the file in the runtime's 65,536-frame blocks: the MCAP
    golden's surveys, and the same lines as the MCAP replay."""
    r = run_cli(
        "simulate", "-o", tmp_path, "--stations", "12", "--impact-after", "5",
        "--fault", "B:bias_jump:0.005", "--outputs", "can-log,cal", "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    got = {}
    for recording_path, out in ((tmp_path / "run.log", "log"), (JAR / "run.mcap", "mcap")):
        csv = tmp_path / f"{out}.csv"
        r = run_cli(
            "replay", recording_path, "--cal", JAR / "cal_true.json", *REF, "--surveys", csv
        )
        assert r.returncode == 0, r.stderr
        got[out] = (csv.read_bytes(), _lines(r.stderr))
    assert got["log"][0] == (GOLDEN / "replay-jar-damaged.csv").read_bytes()
    assert got["log"] == got["mcap"]


def test_ready_made_stations_and_events_are_cut_in_time_order() -> None:
    """A stream of stations that came ready-made (mud-pulse SURVEY frames, no samples) and
    events between them (TOOLFACE frames): each station ends a piece, each event goes where
    its time puts it, the last ones in a piece of their own."""
    stations = [
        StationReading("t", t0, t0 + 10.0, np.zeros(6), 25.0, source="mudpulse")
        for t0 in (10.0, 50.0)
    ]
    events = [Event(t, EventKind.WARNING, f"at {t}", "t") for t in (5.0, 30.0, 40.0, 70.0)]
    batch = StreamBatch("t", stations=list(stations), events=list(events))
    pieces = cut_at_stations(batch, [0, 0])
    got = [([s.t_start_s for s in p.stations], [e.t_s for e in p.events]) for p in pieces]
    assert got == [([10.0], [5.0]), ([50.0], [30.0, 40.0]), ([], [70.0])]
