"""What a fresh interpreter has imported after running some code (its ``sys.modules``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.conftest import ROOT

# what `--help` and the layer's import must not pay for (python-can's interfaces: the bus
# backends; ``can.interfaces`` itself is python-can's table of them, imported with ``can``)
HEAVY = ("scipy.stats", "filterpy", "rerun", "zenoh", "matplotlib", "ppigrf", "can.interfaces.")


def modules_after(code: str) -> set[str]:
    """The names in ``sys.modules`` once ``code`` has run in a new interpreter."""
    script = f"{code}\nimport json as _json, sys as _sys\nprint(_json.dumps(sorted(_sys.modules)))"
    r = subprocess.run(
        [sys.executable, "-c", script],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    return set(json.loads(r.stdout.splitlines()[-1]))


def _inside(module: str, package: str) -> bool:
    if package.endswith("."):  # only what is inside it
        return module.startswith(package)
    return module == package or module.startswith(package + ".")


def within(modules: set[str], *packages: str) -> set[str]:
    """The modules that are one of ``packages`` or inside one."""
    return {m for m in modules if any(_inside(m, p) for p in packages)}
