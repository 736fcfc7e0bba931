"""Survey maths and minimum curvature against welleng and scipy; the simulator's own forward
model against the estimators'."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.harness import Row, best_of
from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.wellpath import minimum_curvature
from pipeline.sim.forward_model import (
    earth_field_ned_nt,
    earth_vectors_in_tool,
    tool_to_ned,
    triad_volts,
)
from pipeline.sim.tool import draw_tool

ISCWSA = Path(__file__).resolve().parents[1] / "tests" / "data" / "iscwsa" / "iscwsa1_mwd_rev5.json"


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

    tool = draw_tool(1)
    temp = rng.uniform(20.0, 130.0, n)

    def sim_volts() -> object:
        G, H = earth_vectors_in_tool(tool_to_ned(i, a, t), 1.0, earth_field_ned_nt(46639.0, 49.0))
        return triad_volts(tool.accel, G, temp, 30.0), triad_volts(tool.mag, H, temp, 30.0)

    def estimators_volts() -> object:
        G, H = tool_vectors(i, a, t, 1.0, earth_field_ned(46639.0, 49.0))
        return tool.accel.to_volts(G, temp, 30.0), tool.mag.to_volts(H, temp, 30.0)

    yield Row(
        f"simulator forward model (scipy Rotation, eqs 1-8 written out), {n} attitudes to volts",
        best_of(sim_volts),
        "the estimators' forward model (tool_vectors, to_volts)",
        best_of(estimators_volts),
        goal="<= 4: the price of an independent oracle (scipy's from_euler), ~0.2 s a 5-h run",
    )
