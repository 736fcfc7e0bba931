"""Shared fixtures: the public test data the repository carries, a CLI runner in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"  # public data from outside the project, and golden outputs
DOCS = ROOT / "docs"  # the specs the project follows, copies of ../shared/spec
SHARED = ROOT.parent / "shared"  # the project's shared folder, beside a checkout that has one

settings.register_profile(
    "project", deadline=None, max_examples=200, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("project")


@pytest.fixture(scope="session")
def public_data() -> Path:
    """``tests/data``: the public data the tests compare against (its README gives the sources)."""
    return DATA


def run_cli(
    *args: str | os.PathLike[str], cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """``pipeline ARGS`` in a fresh interpreter, as a user's script would run it."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


# Numbers a test wants seen in the ordinary test output (acceptance figures), printed at the end.
_NUMBERS: list[str] = []


@pytest.fixture(scope="session")
def report() -> Callable[[str], None]:
    """``report(line)``: print the line now (``-s``) and again in the end-of-run summary."""

    def add(line: str) -> None:
        print(line)
        _NUMBERS.append(line)

    return add


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if _NUMBERS:
        terminalreporter.section("reported numbers")
        for line in _NUMBERS:
            terminalreporter.write_line(line)
