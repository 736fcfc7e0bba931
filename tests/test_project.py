"""The project's own promises: static checks clean, README and CI agree on the test command."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.conftest import ROOT


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = text.split("```sh\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def test_readme_opens_with_the_two_commands_and_ci_runs_the_second() -> None:
    text = (ROOT / "README.md").read_text()
    assert text.index("```sh") < 40, "the two commands come first"
    main_job, tests = _readme_commands()[:2]
    assert "pipeline" in main_job
    assert "pytest" in tests
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert tests in ci


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *cmd],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )


def test_ruff_clean() -> None:
    r = _run("ruff", "check", ".")
    assert r.returncode == 0, r.stdout + r.stderr
    r = _run("ruff", "format", "--check", ".")
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy_clean() -> None:
    r = _run("mypy")
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_closed_stdout_pipe_is_not_a_traceback() -> None:
    """`pipeline ... | head` closes the pipe early: the command stops quietly."""
    cmd = (
        f"{sys.executable} -m pipeline doctor {ROOT}/recordings/jar-damaged/run.mcap "
        f"--cal {ROOT}/recordings/jar-damaged/cal_true.json --site 31.32,48.68 "
        "--date 2026-12-01 --json | head -c 20"
    )
    r = subprocess.run(
        ["bash", "-o", "pipefail", "-c", cmd],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.stdout.startswith("{")
    assert "Traceback" not in r.stderr
    assert "BrokenPipe" not in r.stderr
