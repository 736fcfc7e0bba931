"""Roll-test QC (eqs 13-15) on exact vectors: what passes, what fails and why."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.bench.rolltest import circular_spread_deg, roll_test
from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.reference import Reference

REF = Reference(1.0, 46639.0, 49.0, 4.0)
ROLLS = np.radians(np.arange(12) * 30.0)


def _roll(azi_deg: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    return tool_vectors(
        np.radians(45.0), np.radians(azi_deg), ROLLS, 1.0, earth_field_ned(46639.0, 49.0)
    )


def test_circular_spread() -> None:
    assert circular_spread_deg([359.6, 0.3, 0.1]) == pytest.approx(0.7)
    assert circular_spread_deg([10.0, 20.0]) == pytest.approx(10.0)
    assert np.isnan(circular_spread_deg([1.0, np.nan]))


def test_a_perfect_tool_passes_every_criterion_even_heading_north() -> None:
    G, H = _roll(azi_deg=0.0)
    rt = roll_test(G, H, REF)
    assert rt.passed
    assert rt.failed == []
    assert [c.name for c in rt.criteria] == [
        "inc_spread", "azi_spread", "gl_spread", "gl_ref", "hl_ref", "dip_ref",
    ]  # fmt: skip
    assert all(c.passed for c in rt.criteria)
    assert rt.criteria[1].value < 1e-9  # no 360 deg artefact at north


def test_a_bias_on_A_fails_the_inclination_and_gl_spreads() -> None:
    G, H = _roll()
    rt = roll_test(G + np.array([5e-3, 0.0, 0.0]), H, REF)
    assert not rt.passed
    assert {"inc_spread", "gl_spread"} <= set(rt.failed)
    inc = rt.criteria[0]
    # a bias b across the tool swings inclination by +-b cos(inc) rad: 2 * 5e-3 * 0.707 rad
    assert inc.value == pytest.approx(np.degrees(2 * 5e-3 * np.cos(np.radians(45))), rel=0.02)


def test_without_magnetometers_the_field_checks_are_not_run() -> None:
    G, _ = _roll()
    rt = roll_test(G, None, REF)
    assert rt.passed
    not_run = {c.name for c in rt.criteria if c.passed is None}
    assert not_run == {"azi_spread", "hl_ref", "dip_ref"}


def test_a_field_off_the_reference_fails_hl_and_not_the_spreads() -> None:
    G, H = _roll()
    rt = roll_test(G, H * 1.01, REF)
    assert rt.failed == ["hl_ref"]
