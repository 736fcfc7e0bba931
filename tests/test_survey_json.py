"""A survey's MCAP document (``Survey.to_json``) as the element-by-element conversion made it,
byte for byte once encoded; and its true azimuth worked out once (issue 15)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from estimators.core.survey import true_azimuth_deg
from pipeline.runtime import Survey
from pipeline.runtime.records import _json
from tests.test_survey_record import _replay


def _json_before(x: Any) -> Any:
    """The conversion as it was: every element through numpy's ``isfinite``."""
    if isinstance(x, np.ndarray):
        return [_json_before(float(v)) for v in x.ravel()]
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _to_json_before(s: Survey) -> dict[str, Any]:
    out = {k: _json_before(v) for k, v in s.row().items()}
    out.update(
        G_bench=_json_before(s.bench.G[0]),
        H_bench=_json_before(s.bench.H[0]),
        G=_json_before(s.G),
        H=_json_before(s.H),
        v=_json_before(s.reading.v),
        v_std=_json_before(s.reading.v_std),
        status=s.reading.status,
        qc_flags=dict(s.qc_flags),
        revision=s.revision,
    )
    return out


def _types(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _types(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_types(v) for v in doc]
    return type(doc)


@pytest.mark.parametrize("smooth", [True, False])
def test_every_survey_document_is_the_one_made_element_by_element(smooth: bool) -> None:
    surveys = _replay(smooth=smooth).survey_list()
    assert surveys
    assert all(s.drift is not None for s in surveys)
    for s in surveys:
        got, want = s.to_json(), _to_json_before(s)
        assert json.dumps(got) == json.dumps(want)
        assert _types(got) == _types(want)  # Python floats, ints and None, no numpy scalars


@pytest.mark.parametrize(
    "value",
    [
        1.5,
        -0.0,
        math.nan,
        math.inf,
        -math.inf,
        np.float64(2.25),
        np.float64(np.nan),
        np.float32(0.1),
        np.float32(np.inf),
        np.int64(7),
        np.uint16(65535),
        7,
        True,
        "pass",
        None,
        np.array([1.0, np.nan, -np.inf, -0.0, 3e-310]),
        np.array([[1.0, 2.0], [np.inf, 4.0]]),
        np.array([1, 2, 3], dtype=np.int64),
        np.array([0.1, np.nan], dtype=np.float32),
        np.zeros(0),
    ],
)
def test_each_kind_of_value_converts_as_before(value: Any) -> None:
    got, want = _json(value), _json_before(value)
    assert json.dumps(got) == json.dumps(want)
    assert _types(got) == _types(want)


def test_true_azimuth_is_worked_out_once_and_equals_the_vectorised_one() -> None:
    surveys = _replay(smooth=False).survey_list()
    for s in surveys:
        want = float(true_azimuth_deg(s.best.azi_deg, s.declination_deg)[0])
        assert s.azi_true_deg == want or (math.isnan(want) and math.isnan(s.azi_true_deg))
        assert "azi_true_deg" in vars(s)  # kept on the record, not worked out again
