"""Garbage pressure never makes the decoder raise: NaN, inf, spikes, steps, any length, rate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from estimators.errors import InputError
from transports.mudpulse import MudpulseDecoder
from transports.mudpulse.frames import frame_json

ERRORS = (None, "crc", "timing", "truncated", "type")


def _run(p: np.ndarray, rate_hz: float, cuts: list[int]) -> None:
    dec = MudpulseDecoder(rate_hz, 0.0)
    frames = []
    for block in np.split(p, sorted(c % (p.size + 1) for c in cuts)):
        frames += dec.push(block)
    frames += dec.flush()
    for f in frames:
        assert f["error"] in ERRORS
        frame_json(f)  # publishable: plain JSON, no NaN


@settings(max_examples=40)
@given(
    p=arrays(np.float64, st.integers(0, 3000), elements=st.floats(allow_subnormal=False)),
    rate_hz=st.sampled_from([8.0, 10.0, 20.0, 50.0]),
    cuts=st.lists(st.integers(0, 3000), max_size=5),
)
def test_any_pressure_array_decodes_without_raising(
    p: np.ndarray, rate_hz: float, cuts: list[int]
) -> None:
    _run(p, rate_hz, cuts)


@settings(max_examples=20)
@given(
    seed=st.integers(0, 2**32 - 1),
    damage=st.lists(
        st.tuples(
            st.integers(0, 4999),
            st.integers(1, 400),
            st.sampled_from(["nan", "inf", "zero", "spike", "step", "noise"]),
        ),
        max_size=6,
    ),
)
def test_plausible_pressure_with_garbage_in_it_decodes_without_raising(
    seed: int, damage: list[tuple[int, int, str]]
) -> None:
    rng = np.random.default_rng(seed)
    n = 5000  # 250 s at 20 Hz: several chunks of the streaming detector
    t = np.arange(n) / 20.0
    p = 2500 + 15 * np.sin(2 * np.pi * 1.7 * t) + rng.normal(0, 5, n)
    edges = np.cumsum(rng.uniform(1.0, 7.0, 80))
    for e in edges[edges < t[-1]]:
        p[(t >= e) & (t < e + 0.5)] += 80.0
    for i, length, kind in damage:
        sl = slice(i, i + length)
        if kind == "nan":
            p[sl] = np.nan
        elif kind == "inf":
            p[sl] = np.inf
        elif kind == "zero":
            p[sl] = 0.0
        elif kind == "spike":
            p[i] = 1e12
        elif kind == "step":
            p[i:] += 1500.0
        else:
            p[sl] += rng.normal(0, 400, p[sl].size)
    _run(p, 20.0, [1234, 2345])


@pytest.mark.parametrize("rate_hz", [0.0, -20.0, float("nan"), 5.0])
def test_a_sample_rate_too_low_to_decode_is_a_clear_error(rate_hz: float) -> None:
    with pytest.raises(InputError, match="needs at least 8 Hz"):
        MudpulseDecoder(rate_hz)
