"""What each raw channel does at the static stations and while rotating.

Per station and channel:

- ``noise_v``: white-noise level from first differences, ``std(diff v) / sqrt(2)``: slow trends
  within a station (temperature settling, drift) cancel, sensor noise does not;
- ``ptp_v``: peak-to-peak (a stuck or dead channel reads exactly one value);
- ``mean_v``: the station average;
- ``lf_ratio``: low- to high-frequency noise power from the averaged periodogram of detrended
  segments: ~1 for white noise, large for wander or popping;
- ``psd``: the averaged periodogram itself (for plots).

While drilling rotates, the two cross-axis channels of a triad (A, B; X, Y) trace a circle of
radius ``R`` (``sqrt(F^2 - H_Z^2)`` for the magnetometers): each swings with a standard deviation
of ``R / sqrt(2)`` about a centre near zero. ``rotation_swings`` gives those per channel for each
rotating stretch, which tells whether a channel still follows toolface.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.samples import Samples
from estimators.core.sensor_model import FloatArray
from estimators.core.stations import StationReading

PSD_SEGMENT = 64


@dataclass(frozen=True)
class StationChannels:
    """Per station ``k`` and channel ``j`` (A, B, C, X, Y, Z) statistics of the raw volts."""

    t_mid_s: FloatArray  # (K,)
    n: NDArray[np.int_]  # (K,) samples in each station
    mean_v: FloatArray  # (K, 6)
    noise_v: FloatArray  # (K, 6)
    ptp_v: FloatArray  # (K, 6)
    lf_ratio: FloatArray  # (K, 6)
    psd_freq_hz: FloatArray  # (F,)
    psd: FloatArray  # (K, F, 6) V^2/Hz, NaN for stations too short

    def select(self, idx: NDArray[np.intp]) -> StationChannels:
        """The statistics of the stations ``idx``, in that order."""
        return StationChannels(
            self.t_mid_s[idx], self.n[idx], self.mean_v[idx], self.noise_v[idx], self.ptp_v[idx],
            self.lf_ratio[idx], self.psd_freq_hz, self.psd[idx],
        )  # fmt: skip

    @classmethod
    def stack(cls, rows: Sequence[StationChannels]) -> StationChannels:
        """The statistics of each of ``rows`` after one another (the frequencies of the first:
        a run's stations share its sample rate)."""
        return cls(
            np.concatenate([r.t_mid_s for r in rows]),
            np.concatenate([r.n for r in rows]),
            np.concatenate([r.mean_v for r in rows]),
            np.concatenate([r.noise_v for r in rows]),
            np.concatenate([r.ptp_v for r in rows]),
            np.concatenate([r.lf_ratio for r in rows]),
            rows[0].psd_freq_hz,
            np.concatenate([r.psd for r in rows]),
        )

    @classmethod
    def from_readings(cls, stations: Sequence[StationReading]) -> StationChannels:
        """Only what the readings hold (mud-pulse surveys): means and, where given, spreads."""
        k = len(stations)
        std = np.array([s.v_std for s in stations]).reshape(k, 6)
        return cls(
            t_mid_s=np.array([s.t_mid_s for s in stations]),
            n=np.array([s.n_samples for s in stations], dtype=int),
            mean_v=np.array([s.v for s in stations]).reshape(k, 6),
            noise_v=std,
            ptp_v=np.full((k, 6), np.nan),
            lf_ratio=np.full((k, 6), np.nan),
            psd_freq_hz=np.zeros(0),
            psd=np.zeros((k, 0, 6)),
        )


def station_slices(samples: Samples, stations: Sequence[StationReading]) -> list[slice]:
    """The samples of each station window ``t_start_s <= t <= t_end_s`` (time-ordered samples)."""
    t = samples.t_s
    lo = np.searchsorted(t, [s.t_start_s for s in stations], side="left")
    hi = np.searchsorted(t, [s.t_end_s for s in stations], side="right")
    return [slice(int(a), int(b)) for a, b in zip(lo, hi, strict=True)]


def station_channels(samples: Samples, stations: Sequence[StationReading]) -> StationChannels:
    """Noise, range, level and spectrum of every channel at every station."""
    k = len(stations)
    slices = station_slices(samples, stations)
    mean = np.full((k, 6), np.nan)
    noise = np.full((k, 6), np.nan)
    ptp = np.full((k, 6), np.nan)
    lf = np.full((k, 6), np.nan)
    n = np.zeros(k, dtype=int)
    rate = _station_rate_hz(samples, slices)
    freq = np.fft.rfftfreq(PSD_SEGMENT, 1.0 / rate)[1:]
    psd = np.full((k, freq.size, 6), np.nan)
    for i, sl in enumerate(slices):
        v = samples.v[sl]
        n[i] = len(v)
        if len(v) < 3:
            continue
        mean[i] = v.mean(axis=0)
        noise[i] = np.diff(v, axis=0).std(axis=0) / np.sqrt(2.0)
        ptp[i] = np.ptp(v, axis=0)
        if len(v) >= 2 * PSD_SEGMENT:
            psd[i] = _periodogram(v, rate)
            lo_band = psd[i, : max(1, freq.size // 4)].mean(axis=0)
            hi_band = psd[i, freq.size // 2 :].mean(axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                lf[i] = np.where(hi_band > 0, lo_band / hi_band, np.nan)
    return StationChannels(
        np.array([s.t_mid_s for s in stations]), n, mean, noise, ptp, lf, freq, psd
    )


def _station_rate_hz(samples: Samples, slices: Sequence[slice]) -> float:
    steps = [np.diff(samples.t_s[sl]) for sl in slices if sl.stop - sl.start > 2]
    if not steps:
        return 1.0
    step = float(np.median(np.concatenate(steps)))
    return 1.0 / step if step > 0 else 1.0


def _periodogram(v: FloatArray, rate_hz: float) -> FloatArray:
    """Averaged periodogram of linearly detrended, Hann-windowed segments, ``(F, 6)``."""
    m = len(v) // PSD_SEGMENT
    seg = v[: m * PSD_SEGMENT].reshape(m, PSD_SEGMENT, v.shape[1])
    x = np.arange(PSD_SEGMENT) - (PSD_SEGMENT - 1) / 2
    slope = np.einsum("i,mij->mj", x, seg - seg.mean(axis=1, keepdims=True)) / (x @ x)
    seg = seg - seg.mean(axis=1, keepdims=True) - slope[:, None, :] * x[None, :, None]
    win = np.hanning(PSD_SEGMENT)
    spec = np.abs(np.fft.rfft(seg * win[None, :, None], axis=1)) ** 2
    scale = 2.0 / (rate_hz * (win**2).sum())
    return np.asarray(spec[:, 1:, :].mean(axis=0) * scale)


@dataclass(frozen=True)
class RotationSwing:
    """One rotating stretch: how far each cross-axis channel swings, in physical units.

    ``swing`` and ``centre`` are ``(4,)`` for A, B (g) and X, Y (nT): the standard deviation
    and mean of the calibrated component over the stretch.
    """

    t_start_s: float
    t_end_s: float
    turns: float
    swing: FloatArray
    centre: FloatArray


def _turns(hx: FloatArray, hy: FloatArray) -> float:
    angle = np.unwrap(np.arctan2(-hy, hx))
    return float(abs(angle[-1] - angle[0]) / (2 * np.pi))


def rotating_stretches(
    samples: Samples,
    H: FloatArray,
    exclude: Sequence[tuple[float, float]] = (),
    min_s: float = 20.0,
    min_turns: float = 5.0,
    min_swing: float = 0.25,
) -> list[slice]:
    """Pumps-on stretches where the tool turns ``min_turns`` or more, from H_X and H_Y.

    ``exclude`` are time windows (impact bursts) left out. The turning shows either as the
    magnetic toolface going round, or, when one of X, Y no longer follows, as the other one
    swinging through its middle twice a turn by more than ``min_swing`` of the field (sliding
    wanders by a few degrees only).
    """
    t = samples.t_s
    on = samples.flow.copy()
    for a, b in exclude:
        on &= (t < a) | (t > b)
    edges = np.diff(on.astype(np.int8), prepend=0, append=0)
    out = []
    for lo, hi in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if hi - lo < 10 or t[hi - 1] - t[lo] < min_s:
            continue
        hx, hy = H[lo:hi, 0], H[lo:hi, 1]
        field = float(np.median(np.linalg.norm(H[lo:hi], axis=1)))
        swings = [np.std(c) > min_swing * field for c in (hx, hy)]
        crossings = max(
            np.count_nonzero(np.diff(np.sign(c - np.median(c))) != 0) / 2.0 if big else 0.0
            for c, big in zip((hx, hy), swings, strict=True)
        )
        if any(swings) and max(_turns(hx, hy), crossings) >= min_turns:
            out.append(slice(int(lo), int(hi)))
    return out


def rotation_swings(
    samples: Samples, G: FloatArray, H: FloatArray, stretches: Sequence[slice]
) -> list[RotationSwing]:
    out = []
    for sl in stretches:
        cross = np.column_stack([G[sl, 0], G[sl, 1], H[sl, 0], H[sl, 1]])
        out.append(
            RotationSwing(
                float(samples.t_s[sl.start]),
                float(samples.t_s[sl.stop - 1]),
                _turns(H[sl, 0], H[sl, 1]),
                cross.std(axis=0),
                cross.mean(axis=0),
            )
        )
    return out
