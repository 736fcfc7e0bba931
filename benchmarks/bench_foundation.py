"""Survey maths and minimum curvature against welleng and scipy."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.harness import Row, best_of
from estimators.core.attitude import tool_vectors
from estimators.core.wellpath import minimum_curvature

ISCWSA = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "iscwsa" / "iscwsa1_mwd_rev5.json"
)


def rows() -> Iterable[Row]:
    from welleng.utils import MinCurve

    s = json.loads(ISCWSA.read_text())["survey"]
    md, inc, azi = (np.array(s[k], dtype=float) for k in ("md", "inc", "azi"))
    md, inc, azi = (np.tile(x, 40) for x in (md, inc, azi))  # 10,720 stations
    md = np.cumsum(np.concatenate([[0.0], np.full(md.size - 1, 30.0)]))
    inc_r, azi_r = np.radians(inc), np.radians(azi)
    yield Row(
        f"minimum curvature, {md.size} stations",
        best_of(lambda: minimum_curvature(md, inc, azi)),
        "welleng MinCurve",
        best_of(lambda: MinCurve(md, inc_r, azi_r)),
        goal="<= 1",
    )

    n = 200_000
    rng = np.random.default_rng(0)
    i, a, t = rng.uniform(0, np.pi, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)
    h = np.array([30000.0, 0.0, 35000.0])

    def scipy_vectors() -> object:
        r = Rotation.from_euler("ZYZ", np.column_stack([a, i, t]))
        return r.inv().apply([0.0, 0.0, 1.0]), r.inv().apply(h)

    yield Row(
        f"attitude -> tool G and H, {n} attitudes",
        best_of(lambda: tool_vectors(i, a, t, 1.0, h)),
        "scipy Rotation",
        best_of(scipy_vectors),
        goal="<= 1",
    )
