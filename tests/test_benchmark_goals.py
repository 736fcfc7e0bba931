"""The benchmark table flags a row that misses its goal (``benchmarks.run``)."""

from __future__ import annotations

import pytest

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
        (2.0, 1.0, "s", "p99 < 10 ms", None),  # in other words: read by a person
        (2.0, 1.0, "", "<= 1 (to 1e-12)", None),
        (5.0, 5.0, "", "= 5", None),
        (5.0, 5.0, "s", "", None),
        (5.0, 5.0, "s", "< 1 furlong", None),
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
            Row("unchecked", 0.7, "python -c pass", 0.05, goal="p99 < 10 ms"),
        ]
    )
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[-1] == "met"
    assert lines[2].endswith("yes")
    assert lines[3].endswith("MISSED")
    assert lines[4].endswith("p99 < 10 ms")
