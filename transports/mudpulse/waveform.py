"""The standpipe pressure a surface transducer sees: pump pressure, ripple, noise and pulses.

A pulse is a rise of 50-150 psi lasting 0.5 s on a baseline of 1,500-4,000 psi that drifts,
with pump-stroke ripple of 1-3 Hz up to +-20 psi and noise (mudpulse.md). Leading edges are
where the rise passes half its height; rise and fall are raised-cosine ramps. Between pumping
periods the pumps ramp down to zero and back up; pulses need flow, so they scale with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray


@dataclass(frozen=True)
class PressureSpec:
    """How the simulated pressure looks. Ranges are drawn per pumping period, uniformly.

    ``noise_psi`` is the 1-sigma white noise of one sample; ``drift_psi`` the 1-sigma wander
    of the baseline over ``drift_period_s``; the ripple has a second harmonic of
    ``ripple_harmonic`` of its amplitude and a frequency that wanders by ``ripple_wander``.
    """

    rate_hz: float = 20.0
    pulse_psi: tuple[float, float] = (50.0, 150.0)
    pulse_width_s: float = 0.5
    rise_s: float = 0.1
    baseline_psi: tuple[float, float] = (1500.0, 4000.0)
    drift_psi: float = 40.0
    drift_period_s: float = 600.0
    ripple_psi: tuple[float, float] = (5.0, 20.0)
    ripple_hz: tuple[float, float] = (1.0, 3.0)
    ripple_harmonic: float = 0.15
    ripple_wander: float = 0.003
    noise_psi: float = 5.0
    ramp_up_s: float = 15.0
    ramp_down_s: float = 8.0
    pumps_off_psi: float = 15.0  # what the transducer reads with the pumps off

    def worst_case(self, ripple_hz: float) -> PressureSpec:
        """Smallest pulses, largest ripple at one pump rate."""
        return replace(
            self,
            pulse_psi=(self.pulse_psi[0],) * 2,
            ripple_psi=(self.ripple_psi[1],) * 2,
            ripple_hz=(ripple_hz, ripple_hz),
        )


@dataclass(frozen=True)
class PumpingPeriod:
    """Pumps start ramping up at ``t_on_s`` and start ramping down at ``t_off_s``."""

    t_on_s: float
    t_off_s: float


def _ramp(u: FloatArray) -> FloatArray:
    """0 -> 1 raised cosine over u in [0, 1]."""
    return np.asarray(0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0)), dtype=np.float64)


def pulse_shape(t_s: FloatArray, edges_s: ArrayLike, spec: PressureSpec) -> FloatArray:
    """Unit pulses at the leading edges, sampled at ``t_s`` (edges at least a width apart)."""
    edges = np.sort(np.asarray(edges_s, dtype=np.float64))
    out = np.zeros_like(t_s)
    if edges.size == 0:
        return out
    half = 0.5 * spec.rise_s
    k = np.searchsorted(edges, t_s + half, side="right") - 1
    have = k >= 0
    u = t_s[have] - edges[k[have]]
    rise = _ramp((u + half) / spec.rise_s)
    fall = 1.0 - _ramp((u - spec.pulse_width_s + half) / spec.rise_s)
    out[have] = np.minimum(rise, fall)
    return out


def synthesize_pressure(
    edges_s: ArrayLike,
    pumping: Sequence[PumpingPeriod],
    t_end_s: float,
    spec: PressureSpec,
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray]:
    """Sample times from 0 and the pressure, psi.

    .. math::  p(t) = g(t) [B(t) + r(t) + A \\, s(t)] + (1 - g(t)) p_{off} + n(t)

    with ``g`` the pump envelope (raised-cosine ramps), ``B`` the drifting baseline, ``r`` the
    ripple ``a [cos(phi) + h cos(2 phi + psi)] / (1 + h)``, ``phi = 2 pi int f dt``, ``s`` the
    unit pulse train and ``n`` white noise.
    """
    # scipy.interpolate (and the scipy.optimize it imports) takes a few tenths of a second, paid
    # here by the simulator only, not by everything that imports PressureSpec
    from scipy.interpolate import CubicSpline  # noqa: PLC0415

    t = np.arange(0.0, t_end_s, 1.0 / spec.rate_hz)
    g = np.zeros_like(t)
    p = np.zeros_like(t)
    edges = np.asarray(edges_s, dtype=np.float64)
    for per in pumping:
        sel = (t >= per.t_on_s) & (t < per.t_off_s + spec.ramp_down_s)
        ts = t[sel]
        if ts.size == 0:
            continue
        env = _ramp((ts - per.t_on_s) / spec.ramp_up_s) * (
            1.0 - _ramp((ts - per.t_off_s) / spec.ramp_down_s)
        )
        level = rng.uniform(*spec.baseline_psi)
        knots = np.arange(ts[0], ts[-1] + spec.drift_period_s / 4, spec.drift_period_s / 4)
        walk = np.cumsum(rng.normal(0.0, spec.drift_psi / 2, knots.size))
        walk -= walk[0]
        drift = CubicSpline(knots, walk)(ts) if knots.size > 3 else np.interp(ts, knots, walk)
        f0 = rng.uniform(*spec.ripple_hz)
        wander = spec.ripple_wander * np.sin(2 * np.pi * ts / 300.0 + rng.uniform(0, 2 * np.pi))
        phi = 2 * np.pi * np.cumsum(f0 * (1 + wander)) / spec.rate_hz + rng.uniform(0, 2 * np.pi)
        amp = rng.uniform(*spec.ripple_psi) * (1 + 0.1 * np.sin(2 * np.pi * ts / 97.0))
        h = spec.ripple_harmonic
        ripple = amp * (np.cos(phi) + h * np.cos(2 * phi + rng.uniform(0, 2 * np.pi))) / (1 + h)
        pulse_psi = rng.uniform(*spec.pulse_psi)
        mine = edges[(edges >= per.t_on_s) & (edges < per.t_off_s + spec.ramp_down_s)]
        pulses = pulse_psi * pulse_shape(ts, mine, spec)
        g[sel] = env
        p[sel] = env * (level + drift + ripple + pulses)
    p += (1.0 - g) * spec.pumps_off_psi + rng.normal(0.0, spec.noise_psi, t.size)
    return t, p
