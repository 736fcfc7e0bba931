"""Commands import only what they run: what `pipeline CMD --help` imports (not how long it takes:
the times are a benchmark row, ``benchmarks/bench_startup.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.cli import COMMANDS
from tests.imported_modules import HEAVY, modules_after, within

# a parser that needs a heavy library for its defaults, and why


def help_modules(command: str) -> set[str]:
    """What `pipeline COMMAND --help` has imported when it exits."""
    return modules_after(
        "import contextlib, io\n"
        "from pipeline.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        main([{command!r}, '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
    )


@pytest.mark.parametrize(
    "command",
    [name.replace("_", "-") for name in COMMANDS],
)
def test_a_command_parser_imports_no_heavy_library(command: str) -> None:
    got = help_modules(command)
    assert f"pipeline.commands.{command.replace('-', '_')}" in got
    assert not within(got, *HEAVY)


def test_replay_help_imports_neither_the_runtime_nor_a_transport() -> None:
    got = help_modules("replay")
    assert not within(got, "pipeline.runtime", "transports.can", "transports.mcap", "can", "scipy")


def test_survey_help_imports_no_scipy_and_no_transport() -> None:
    got = help_modules("survey")
    assert not within(got, "scipy", "transports", "can", "pipeline.runtime")


def _replay_modules(*flags: str) -> set[str]:
    return modules_after(
        "import contextlib, io\n"
        "from pipeline.cli import main\n"
        "with contextlib.redirect_stderr(io.StringIO()):\n"
        "    main(['replay', 'recordings/short-dump/run.log',\n"
        f"          '--cal', 'recordings/short-dump/cal_true.json', '--quiet', *{flags!r}])\n"
    )


def test_the_replay_path_imports_rerun_only_with_rrd(tmp_path: Path) -> None:
    """The runtime is imported by ``run``; rerun only on the ``--rrd`` path."""
    got = _replay_modules()
    assert "pipeline.runtime.engine" in got
    assert not within(got, "rerun", "pipeline.runtime.sinks.rerun_log", "zenoh", "matplotlib")
    assert "rerun" in _replay_modules("--rrd", str(tmp_path / "out.rrd"))
