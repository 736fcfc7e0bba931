"""The benchmark table flags a row that misses its goal (``benchmarks.run``)."""

from __future__ import annotations

import sys
import types

import pytest

import benchmarks.run
from benchmarks.harness import Row
from benchmarks.run import goal_met, print_table


@pytest.mark.parametrize(
    ("ours", "peer", "unit", "goal", "met"),
    [
        (1.2, 1.0, "s", "<= 1.5", True),  # no unit: the ratio
        (1.6, 1.0, "s", "<= 1.5", False),
        (1.5, 1.0, "s", "< 1.5", False),
        (1.6, 1.0, "s", "<= 1.5x", False),
        (0.4, 0.05, "s", "< 0.5 s", True),  # a unit: our value (ratio 8)
        (0.6, 0.05, "s", "< 0.5 s", False),
        (0.009, 0.001, "s", "< 10 ms", True),
        (0.011, 0.001, "s", "< 10 ms", False),
        (2e6, 3e6, "samples/s", ">= 1e6 samples/s", True),
        (9e5, 3e6, "samples/s", ">= 1e6 samples/s", False),
        (0.009, 0.001, "s", "p99 < 10 ms", True),  # a label first: what our value is
        (0.011, 0.001, "s", "p99 < 10 ms", False),
        (1.0 + 1e-13, 1.0, "", "<= 1 (to 1e-12)", True),  # a tolerance
        (1.0 + 1e-11, 1.0, "", "<= 1 (to 1e-12)", False),
        (19.0, 1.0, "s", "<= 20 (a station every few minutes)", True),  # a remark
        (21.0, 1.0, "s", "<= 20 (a station every few minutes)", False),
        (5.0, 1.0, "s", "<= 4: the price of an independent oracle", False),
        (1.4, 1.0, "s", "<= 1.5x (the live view costs at most half again)", True),
        (12.0, 12.0, "edges", "= 12 edges", True),  # equality, on our value
        (11.0, 12.0, "edges", "= 12 edges", False),
        (0.0, 3.0, "pulses", "= 0 pulses", True),
        (5.0, 5.0, "s", "", None),  # no goal
        (5.0, 5.0, "s", "none: filterpy's is faster", None),
        (5.0, 5.0, "s", "< 1 furlong", None),  # a unit that is not the row's: not read
        (5.0, 5.0, "", "as fast as it can", None),
    ],
)
def test_a_goal_is_checked_where_it_says_how(
    ours: float, peer: float, unit: str, goal: str, met: bool | None
) -> None:
    assert goal_met(Row("x", ours, "peer", peer, unit=unit, goal=goal)) is met


def test_the_table_says_which_rows_miss(capsys: pytest.CaptureFixture[str]) -> None:
    print_table(
        [
            Row("fast enough", 0.4, "python -c pass", 0.05, goal="< 0.5 s"),
            Row("too slow", 0.7, "python -c pass", 0.05, goal="< 0.5 s"),
            Row("unreadable", 0.7, "python -c pass", 0.05, goal="about as fast"),
            Row("no goal", 0.7, "python -c pass", 0.05, goal="none: a reference row"),
        ]
    )
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[-1] == "met"
    assert lines[2].endswith("yes")
    assert lines[3].endswith("MISSED")
    assert lines[4].endswith("UNCHECKED")  # a goal nobody could check is said to be one
    assert lines[5].endswith("none: a reference row")


def test_the_table_is_printed_once_on_stdout(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = types.ModuleType("benchmarks.bench_fake")
    fake.rows = lambda: iter(  # type: ignore[attr-defined]
        [Row("a", 1.0, "p", 1.0, goal="<= 1.5"), Row("b", 2.0, "p", 1.0, goal="<= 1.5")]
    )
    monkeypatch.setitem(sys.modules, "benchmarks.bench_fake", fake)
    monkeypatch.setattr(
        benchmarks.run, "_modules", lambda only: iter(["benchmarks.bench_fake"] * 2)
    )
    assert benchmarks.run.main([]) == 0
    out = capsys.readouterr().out.splitlines()
    # one header, then the rows of both modules: a table per module would repeat the header
    assert [line.split()[0] for line in out] == ["benchmark", "-" * len("benchmark"), *"abab"]


def test_only_picks_the_module_of_that_name_before_every_one_containing_it() -> None:
    def picked(only: str) -> list[str]:
        return [m.removeprefix("benchmarks.") for m in benchmarks.run._modules(only)]

    assert picked("scaling") == ["bench_scaling"]  # not bench_calibration_scaling too
    assert picked("calibration") == ["bench_calibration"]
    assert picked("calib") == ["bench_calibration", "bench_calibration_scaling"]
    assert picked("no-such-benchmark") == []
