"""Channel-level verdicts: is a channel pinned, dead, at its rail or noisy after an impact?

These need no attitude model: each channel is compared with itself before the impact (or, with
no station before, with the other two channels of its triad, which share its data sheet).

- pinned: its station noise falls below ``pinned_ratio`` of normal (a real sensor always
  shows some noise; a stuck output or a dead one shows none). Pinned at 0 V is ``dead``,
  pinned at the rail ``saturated``, elsewhere ``stuck``.
- reading 0 V at every station after the impact, noise or not, is ``dead``.
- an output at its rail (or flagged as overflowing) at the stations is ``saturated``.
- noise above ``noise_ratio`` times normal is ``noisy``; with its excess mostly at low
  frequency (wander rather than white noise) it is ``other``.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import log, sqrt

import numpy as np
from numpy.typing import NDArray

from estimators.core.sensor_model import ALL_SENSORS, SENSORS, FloatArray, triad_of
from estimators.doctor.channel_stats import RotationSwing, StationChannels
from estimators.doctor.faults import FaultClass
from estimators.doctor.gaussian import normal_cdf


@dataclass(frozen=True)
class ChannelLimits:
    noise_ratio: float = 2.5
    pinned_ratio: float = 0.05
    zero_v: float = 1e-3
    rail_fraction: float = 0.98
    wander_ratio: float = 5.0  # low/high-frequency power ratio, after vs before


@dataclass(frozen=True)
class ChannelVerdict:
    sensor: str
    fault: FaultClass | None
    confidence: float
    evidence: str
    noise_before_v: float
    noise_after_v: float
    ratio: float
    level_v: float
    follows: bool | None  # follows toolface while rotating (cross-axis channels), None if unknown
    summary: str = ""
    overflow: bool = False  # its ADC overflow flag was set at a station after the impact


def _fmt_noise(volts: float, unit_per_v: float, unit: str) -> str:
    value = volts * unit_per_v
    if unit == "g":
        return f"{value * 1e3:.2g} mg"
    return f"{value:.3g} nT"


def _median(x: FloatArray) -> float:
    """``nanmedian`` that is NaN, without a warning, where nothing is known (mud-pulse survey
    averages carry no scatter)."""
    x = np.asarray(x, dtype=np.float64)
    return float(np.nanmedian(x)) if np.any(np.isfinite(x)) else float("nan")


@dataclass(frozen=True)
class ChannelWindow:
    """What the channel checks compare across one impact.

    ``before``/``after`` mark the stations either side, ``(K,)``; ``overflow_after`` is
    ``(6,)``: the channel's overflow bit was set at a station after; the rotation swings are
    those of the rotating stretches either side.
    """

    before: NDArray[np.bool_]
    after: NDArray[np.bool_]
    overflow_after: NDArray[np.bool_]
    swings_before: list[RotationSwing]
    swings_after: list[RotationSwing]


@dataclass(frozen=True)
class _Channel:
    """One channel's statistics across the impact, and the words that describe them."""

    sensor: str
    j: int  # its column, A..Z
    unit: str  # "g" or "nT"
    rail_v: float  # full scale, volts
    normal: float  # its normal noise, volts (before, or its siblings')
    versus: str  # what "normal" is
    post_noise: float  # noise after, volts
    level: float  # median level after, volts
    follows: bool | None
    n_txt: str
    rot: str  # what it does while rotating, or ""
    noise_txt: str


def channel_verdicts(
    ch: StationChannels,
    window: ChannelWindow,
    rail_v: FloatArray,
    sf_v_per_unit: FloatArray,
    limits: ChannelLimits = ChannelLimits(),
) -> dict[str, ChannelVerdict]:
    """One verdict per channel (A..Z) from the stations before and after an impact.

    ``rail_v`` and ``sf_v_per_unit`` are ``(6,)`` (full-scale volts; V/g or V/nT).
    """
    out: dict[str, ChannelVerdict] = {}
    n_after = int(window.after.sum())
    for j, sensor in enumerate(ALL_SENSORS):
        c = _channel(ch, window, j, float(rail_v[j]), 1.0 / abs(float(sf_v_per_unit[j])))
        if n_after == 0 or not np.isfinite(c.post_noise):
            why, short = (
                ("no station after the impact to judge it by", "not judged: no station after")
                if n_after == 0
                else (
                    "station averages only (no sample scatter): noise and pinned outputs not "
                    "judged",
                    "averages only",
                )
            )
            out[sensor] = ChannelVerdict(
                sensor, None, 0.0, why, c.normal, c.post_noise, np.nan, c.level, c.follows, short
            )
            continue
        ratio = c.post_noise / c.normal if c.normal > 0 else np.inf
        fault, conf, summary, text = _classify(c, ratio, ch, window, limits)
        out[sensor] = ChannelVerdict(
            sensor, fault, conf, text, c.normal, c.post_noise, ratio, c.level, c.follows, summary,
            bool(window.overflow_after[j]),
        )  # fmt: skip
    return out


def _channel(
    ch: StationChannels, window: ChannelWindow, j: int, rail_v: float, per_v: float
) -> _Channel:
    sensor = ALL_SENSORS[j]
    kind = triad_of(sensor)
    unit = "g" if kind == "accel" else "nT"
    before, after = window.before, window.after
    n_after = int(after.sum())
    siblings = [ALL_SENSORS.index(s) for s in SENSORS[kind] if s != sensor]
    post_noise = _median(ch.noise_v[after, j]) if n_after else np.nan
    if before.any() and np.isfinite(_median(ch.noise_v[before, j])):
        normal = _median(ch.noise_v[before, j])
        versus = "before the impact"
    else:
        normal = _median(ch.noise_v[after][:, siblings]) if n_after else np.nan
        versus = "of the other two channels of its triad"
    noise_txt = (
        f"noise {_fmt_noise(normal, per_v, unit)} {versus}, "
        f"{_fmt_noise(post_noise, per_v, unit)} after"
    )
    return _Channel(
        sensor=sensor,
        j=j,
        unit=unit,
        rail_v=rail_v,
        normal=normal,
        versus=versus,
        post_noise=post_noise,
        level=_median(ch.mean_v[after, j]) if n_after else np.nan,
        follows=_follows(sensor, window.swings_after),
        n_txt=f"{n_after} station{'s' if n_after != 1 else ''} after the impact",
        rot=_rotation_text(sensor, window.swings_before, window.swings_after, unit),
        noise_txt=noise_txt,
    )


def _classify(
    c: _Channel,
    ratio: float,
    ch: StationChannels,
    window: ChannelWindow,
    limits: ChannelLimits,
) -> tuple[FaultClass | None, float, str, str]:
    """Fault (None: ok), confidence, summary and evidence of one judged channel."""
    after, j, level, rot, noise_txt = window.after, c.j, c.level, c.rot, c.noise_txt
    overflow = bool(window.overflow_after[j])
    flat = bool(np.all(ch.ptp_v[after, j] == 0.0))
    pinned = flat or ratio <= limits.pinned_ratio
    means = ch.mean_v[after, j]
    at_zero = bool(np.all(np.abs(means) < limits.zero_v))
    if np.all(np.abs(means) >= limits.rail_fraction * abs(c.rail_v)):
        text = (
            f"pinned at its rail ({level:+.3f} V, full scale {abs(c.rail_v):.2f} V) at "
            f"{c.n_txt}" + ("; ADC overflow flagged at the stations" if overflow else "")
        )
        return "saturated", 0.99, f"pinned at the rail ({level:+.2f} V)", text
    if pinned and at_zero:
        text = f"reads {level:+.4f} V with no noise at all at {c.n_txt} ({noise_txt}){rot}"
        return "dead", 0.99, "reads 0 V, no noise", text
    if at_zero:
        text = f"reads 0 V (|mean| < {limits.zero_v * 1e3:g} mV) at {c.n_txt}; {noise_txt}{rot}"
        return "dead", 0.95, "reads 0 V", text
    if pinned:
        what = "the same value with no noise at all" if flat else "an almost constant value"
        summary = f"stuck at {level:+.4f} V" + (", no noise" if flat else "")
        text = (
            f"holds {level:+.4f} V, {what}, at {c.n_txt} whatever the attitude ({noise_txt}){rot}"
        )
        return "stuck", 0.99 if flat else 0.95, summary, text
    if ratio >= limits.noise_ratio:
        return _noisy(c, ratio, ch, window, limits)
    if overflow:
        text = (
            f"its ADC overflow flag is set at the stations after the impact, though it reads "
            f"{level:+.3f} V (full scale {abs(c.rail_v):.2f} V) with {noise_txt}{rot}"
        )
        return "saturated", 0.9, "ADC overflows at the stations", text
    text = f"noise {ratio:.2g}x {c.versus.replace('of the other', 'the other')}{rot}"
    follows = (
        ", follows toolface"
        if c.follows
        else (", does NOT follow toolface" if c.follows is False else "")
    )
    return None, _ok_confidence(ratio, limits), f"noise {ratio:.2g}x" + follows, text


def _noisy(
    c: _Channel,
    ratio: float,
    ch: StationChannels,
    window: ChannelWindow,
    limits: ChannelLimits,
) -> tuple[FaultClass, float, str, str]:
    """Noise over ``noise_ratio`` times normal: ``noisy``, or ``other`` when its excess is at low
    frequency (the output wanders)."""
    before, after, j = window.before, window.after, c.j
    n_eff = float(np.sum(ch.n[after])) + float(np.sum(ch.n[before]))
    rel = 1.0 / sqrt(max(n_eff, 2.0))  # relative precision of a noise estimate
    conf = min(0.999, normal_cdf(log(ratio / limits.noise_ratio) / max(rel, 1e-3)))
    lf_after = float(np.nanmedian(ch.lf_ratio[after, j]))
    lf_before = float(np.nanmedian(ch.lf_ratio[before, j])) if before.any() else np.nan
    coloured = np.isfinite(lf_after) and lf_after > limits.wander_ratio * (
        lf_before if np.isfinite(lf_before) else 1.0
    )
    spectrum = "mostly at low frequency (the output wanders)" if coloured else "white spectrum"
    text = f"{c.noise_txt} ({ratio:.1f}x), {spectrum}{c.rot}"
    summary = f"noise {ratio:.1f}x" + (", wandering" if coloured else "")
    if window.overflow_after[j]:
        text += "; so noisy that its ADC overflows at the stations"
        summary += ", overflowing"
    return ("other" if coloured else "noisy"), conf, summary, text


def _ok_confidence(ratio: float, limits: ChannelLimits) -> float:
    if not np.isfinite(ratio):
        return 0.5
    margin = min(log(limits.noise_ratio / max(ratio, 1e-9)), log(ratio / limits.pinned_ratio))
    return float(min(0.999, normal_cdf(margin / 0.1)))


_CROSS = {"A": (0, 1), "B": (1, 0), "X": (2, 3), "Y": (3, 2)}


def _follows(sensor: str, swings: list[RotationSwing]) -> bool | None:
    if sensor not in _CROSS or not swings:
        return None
    me, sib = _CROSS[sensor]
    own = np.array([s.swing[me] for s in swings])
    other = np.array([s.swing[sib] for s in swings])
    return bool(np.median(own) >= 0.5 * np.median(other))


def _rotation_text(
    sensor: str, before: list[RotationSwing], after: list[RotationSwing], unit: str
) -> str:
    if sensor not in _CROSS or not after:
        return ""
    me, sib = _CROSS[sensor]
    own = float(np.median([s.swing[me] for s in after]))
    other = float(np.median([s.swing[sib] for s in after]))
    sib_name = {"A": "B", "B": "A", "X": "Y", "Y": "X"}[sensor]
    scale, u = (1e3, "mg") if unit == "g" else (1.0, "nT")
    if own >= 0.5 * other:
        return (
            f"; follows toolface while rotating (swing {own * scale:.0f} {u}, "
            f"{sib_name} {other * scale:.0f})"
        )
    return (
        f"; does not follow toolface while rotating (swing {own * scale:.0f} {u} "
        f"against {other * scale:.0f} on {sib_name})"
    )
