"""One severe-shock level for the whole project: mudpulse.md's "shock over 100 g".

The tool counts a shock over it in its SURVEY status bit 0 and its SHOCK frames; the doctor
calls an impact over it a jar, the drift tracker freezes learning after one, the live view
raises an event, the simulated tool sets its status bit: every one of them reads
``estimators.core.sheets.SEVERE_SHOCK_G``.
"""

from __future__ import annotations

import ast
import re

from estimators.core.sheets import SEVERE_SHOCK_G
from estimators.doctor.impacts import ImpactConfig
from estimators.drift.tracker import TrackerConfig
from pipeline.runtime.context import SHOCK_EVENT_G
from tests.conftest import DOCS, ROOT

USERS = (
    "estimators/doctor/impacts.py",
    "estimators/drift/tracker.py",
    "pipeline/runtime/context.py",
    "pipeline/sim/mudpulse.py",
)


def test_the_level_is_the_telemetry_specs() -> None:
    spec = (DOCS / "mudpulse.md").read_text()
    levels = {float(g) for g in re.findall(r"shock over (\d+) g", spec)}
    assert levels == {SEVERE_SHOCK_G}


def test_every_user_takes_the_one_constant() -> None:
    assert ImpactConfig().jar_g == SEVERE_SHOCK_G
    assert TrackerConfig().shock_limit_g == SEVERE_SHOCK_G
    assert SHOCK_EVENT_G == SEVERE_SHOCK_G
    for path in USERS:
        tree = ast.parse((ROOT / path).read_text())
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        literals = [
            n.lineno
            for n in ast.walk(tree)
            if isinstance(n, ast.Constant)
            and isinstance(n.value, float)
            and n.value == SEVERE_SHOCK_G
        ]
        assert "SEVERE_SHOCK_G" in names, path
        assert not literals, f"{path}: a literal {SEVERE_SHOCK_G} g at lines {literals}"
