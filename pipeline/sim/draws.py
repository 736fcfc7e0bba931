"""The simulated run's random draws per sample, drawn a stretch of time at a time.

The whole run draws from one generator, in an order fixed since the first simulator: the
vibration while drilling (three per moving sample), the impacts' directions, the shock sensor's
noise (one per sample), the drift's random-walk steps, the accelerometers' and the
magnetometers' noise (three per sample each) and the temperature sensor's (one per sample).
:func:`draw_starts` runs the generator through that order once, drawing and dropping the long
sequences in small pieces, and keeps a copy of its state where each long sequence begins
(:class:`DrawStarts`); :class:`Draws` holds one generator per sequence, started from those
states, so a run made a chunk at a time draws, chunk after chunk, exactly the numbers the
whole-run generator gives those samples. Splitting a draw changes nothing: numpy's
``Generator`` makes each variate from the bit stream alone, with nothing carried between calls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from estimators.core.sensor_model import FloatArray

_PIECE = 1 << 16  # variates drawn at once while skipping a sequence (512 kB)

SEQUENCES = ("vibration", "shock", "accel", "mag", "temp")


@dataclass(frozen=True)
class DrawStarts:
    """The generator's state where each per-sample sequence begins, and what the short draws
    between them gave (the impacts' directions, the drift's random-walk steps)."""

    states: dict[str, Any]  # numpy's bit generator state, as ``PCG64.state`` gives it
    directions: list[FloatArray]
    walk_steps: FloatArray


class Draws:
    """One generator per sequence, each where the next sample's draws begin."""

    def __init__(self, starts: DrawStarts) -> None:
        self._rng: dict[str, np.random.Generator] = {}
        for name in SEQUENCES:
            bits = np.random.PCG64()
            bits.state = starts.states[name]
            self._rng[name] = np.random.Generator(bits)

    def __getitem__(self, name: str) -> np.random.Generator:
        return self._rng[name]


def _skip(rng: np.random.Generator, n: int) -> None:
    """Draw ``n`` standard normals and drop them (``normal`` draws the same bits)."""
    for i in range(0, n, _PIECE):
        rng.standard_normal(min(_PIECE, n - i))


def draw_starts(
    rng: np.random.Generator,
    n_samples: int,
    n_moving: int,
    n_impacts: int,
    walk_shape: tuple[int, ...],
    walk_scale: Callable[[FloatArray], FloatArray],
) -> DrawStarts:
    """Run ``rng`` (already past the run's segments) through the whole run's draws, in the
    whole-run order, keeping each long sequence's starting state (see the module docstring).

    ``walk_scale`` turns the standard normal steps into the random walk's steps, as the drift
    model draws them (``rng.standard_normal(walk_shape) * scale``).
    """
    states: dict[str, Any] = {}

    def begin(name: str, n: int) -> None:
        states[name] = rng.bit_generator.state
        _skip(rng, n)

    begin("vibration", 3 * n_moving)
    directions: list[FloatArray] = [
        np.array([0.3, -0.2, 1.0]) + rng.normal(0, 0.1, 3) for _ in range(n_impacts)
    ]
    begin("shock", n_samples)
    walk_steps = walk_scale(rng.standard_normal(walk_shape))
    begin("accel", 3 * n_samples)
    begin("mag", 3 * n_samples)
    begin("temp", n_samples)
    return DrawStarts(states, directions, walk_steps)
