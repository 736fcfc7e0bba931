"""Pulse detection on standpipe pressure: leading-edge times, robust to drift and pump ripple.

Pulses (>= 50 psi, 0.5 s) sit on a drifting baseline with up to +-20 psi of pump ripple at
1-3 Hz, so a fixed threshold on the raw pressure cannot work: the ripple alone spans 40 psi. The
detector removes baseline and ripple by a fit, then times the edges on what is left.

1. Pumps: ``lo`` = running minimum over 1.2 s (every such window holds a gap between pulses).
   Pumps are on where ``lo`` (mean over 1.2 s) ``> pumps_on_psi``; *steady* where also the
   slope of ``lo`` (mean over 5 s) is under ``max_slope_psi_s``, shrunk by ``settle_s`` at
   both ends (no decoding on pump ramps).
2. Coarse pulses: the 0.5 s running mean (the matched filter of a pulse; it divides 1 Hz
   ripple by 1.6 and nulls 2 Hz) minus its grey opening over 1.5 s; above 0.75 of the smallest
   pulse is a pulse, centred on the apex of its triangle; the pulse's width around the apex,
   plus 0.15 s either side, is masked out of the fit.
3. Baseline and ripple, per 30 s window (hop 10 s), by weighted least squares on the unmasked
   steady samples of

   .. math::  m(\\tau) = \\sum_{k \\le 3} c_k \\tau^k + a \\cos \\omega\\tau + b \\sin \\omega\\tau
              + a_2 \\cos 2\\omega\\tau + b_2 \\sin 2\\omega\\tau

   with ``omega`` first from the spectrum of the gap-filled window, then refined by
   Gauss-Newton on a model with drifting amplitude ``(a + c tau) cos + (b + d tau) sin``: a
   frequency error ``delta`` shows as ``c = delta b``, ``d = -delta a``, so
   ``delta = (b c - a d) / (a^2 + b^2)``. The final fit holds the amplitude over the window
   (30 s of pump ripple outweigh a few seconds of pulses that happen to be in phase with it).
   Windows are blended with periodic Hann weights.
   Where the residual still shows a pulse the coarse pass missed (1 Hz ripple phase-locked to
   1 s intervals can hide one), that pulse is masked too and the fit repeated (``refits``).
4. Edges: on ``y = p - m`` (3-sample mean), runs above a quarter of the smallest pulse that
   reach a half; the run's plateau median ``A`` sets the level ``A / 2`` whose interpolated
   crossing is the leading edge. Runs narrower or wider than a pulse are rejected.

Everything is vectorised over samples and windows. :class:`PulseDetector` streams: it works on
chunks of ``chunk_s`` fixed by absolute sample index, with ``context_s`` of history before and
``lookahead_s`` after, so its output does not depend on how the input was split into blocks;
a pulse is reported between ``lookahead_s`` and ``chunk_s + lookahead_s`` after it arrived.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from estimators.core.sensor_model import FloatArray
from estimators.errors import InputError

BoolArray = NDArray[np.bool_]
MAX_PSI = 1e5
MIN_RATE_HZ = 8.0  # above twice the top of the ripple band, a few samples per pulse


@dataclass(frozen=True)
class DetectorConfig:
    """What the detector assumes about the signal (defaults: mudpulse.md's physical layer)."""

    min_pulse_psi: float = 50.0
    pulse_width_s: float = 0.5
    pumps_on_psi: float = 500.0
    max_slope_psi_s: float = 20.0
    settle_s: float = 2.0
    fit_window_s: float = 30.0
    ripple_band_hz: tuple[float, float] = (0.8, 3.2)
    chunk_s: float = 20.0
    lookahead_s: float = 12.0
    refits: int = 2

    @property
    def context_s(self) -> float:
        """History kept before a chunk: every window that reaches into it, and the settling."""
        return self.fit_window_s + 2 * self.settle_s


@dataclass(frozen=True)
class BlockPulses:
    """Pulses found in one block: leading edges (s), plateau heights (psi), pump state."""

    edges_s: FloatArray
    height_psi: FloatArray
    pumps_on: BoolArray
    steady: BoolArray


def _n(seconds: float, fs: float) -> int:
    return max(1, round(seconds * fs))


def pump_state(p: FloatArray, fs: float, cfg: DetectorConfig) -> tuple[BoolArray, BoolArray]:
    """Pumps on, and steady pumping (flat baseline, away from ramps), per sample."""
    lo = ndimage.minimum_filter1d(p, _n(1.2, fs))
    on = ndimage.uniform_filter1d(lo, _n(1.2, fs)) > cfg.pumps_on_psi
    if p.size < 3:
        return on, np.zeros_like(on)
    # the minimum jumps by up to the ripple's span when the gaps between pulses change phase
    # against it: judge the slope over 5 s, where pump ramps still show hundreds of psi/s
    slope = np.gradient(ndimage.uniform_filter1d(lo, _n(5.0, fs))) * fs
    steady = on & (np.abs(slope) < cfg.max_slope_psi_s)
    k = _n(cfg.settle_s, fs)
    steady = ndimage.binary_erosion(steady, np.ones(2 * k + 1, bool), border_value=1)
    return on, np.asarray(steady, dtype=np.bool_)


def _coarse_mask(p: FloatArray, fs: float, steady: BoolArray, cfg: DetectorConfig) -> BoolArray:
    s = ndimage.uniform_filter1d(p, _n(cfg.pulse_width_s, fs))
    r0 = s - ndimage.grey_opening(s, size=(_n(3 * cfg.pulse_width_s, fs),))
    labels, count = ndimage.label((r0 > 0.75 * cfg.min_pulse_psi) & steady)
    mask = np.zeros(p.size, dtype=np.bool_)
    if count == 0:
        return mask
    # the running mean turns a pulse into a triangle whose apex is the pulse's centre; mask
    # the pulse around it (half width, half a rise and a margin), however tall it is
    apex = np.array(ndimage.maximum_position(r0, labels, np.arange(1, count + 1)))[:, 0]
    mask[apex] = True
    k = _n(0.5 * cfg.pulse_width_s + 0.15, fs)
    return np.asarray(ndimage.binary_dilation(mask, np.ones(2 * k + 1, bool)), dtype=np.bool_)


def _spans(x: FloatArray, length: int, starts: NDArray[np.intp]) -> FloatArray:
    """Rows ``x[s : s + length]`` for every start ``s`` (edge values past either end)."""
    pad = np.pad(x, (length, length), mode="edge")
    view = sliding_window_view(pad, length)
    return np.asarray(view[starts + length], dtype=np.float64)


def _frequencies(X: FloatArray, W: FloatArray, fs: float, cfg: DetectorConfig) -> FloatArray:
    """Ripple frequency of each window from the spectrum of its gap-filled pressure, Hz."""
    nw, L = X.shape
    idx = np.arange(L)
    filled = np.empty_like(X)
    for j in range(nw):  # per window, not per sample: interp needs each row's own gaps
        good = np.flatnonzero(W[j] > 0)
        filled[j] = np.interp(idx, good, X[j, good]) if good.size >= 2 else 0.0
    tau = np.linspace(-1.0, 1.0, L)
    V = np.stack([np.ones(L), tau, tau**2, tau**3], axis=1)
    filled -= (filled @ np.linalg.pinv(V).T) @ V.T  # remove the baseline's trend per window
    nfft = 4 * int(2 ** np.ceil(np.log2(L)))
    spec = np.abs(np.fft.rfft(filled * np.hanning(L), n=nfft, axis=1))
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs)
    band = np.flatnonzero((freqs >= cfg.ripple_band_hz[0]) & (freqs <= cfg.ripple_band_hz[1]))
    k = np.clip(band[np.argmax(spec[:, band], axis=1)], 1, freqs.size - 2)
    y0, y1, y2 = (spec[np.arange(nw), k + j] for j in (-1, 0, 1))
    den = y0 - 2 * y1 + y2
    delta = np.where(den != 0, 0.5 * (y0 - y2) / np.where(den == 0, 1.0, den), 0.0)
    return np.asarray(freqs[k] + np.clip(delta, -0.5, 0.5) * (freqs[1] - freqs[0]), np.float64)


def _solve(D: FloatArray, W: FloatArray, X: FloatArray) -> FloatArray:
    """Weighted least squares per window: ``argmin_beta sum_l W (X - beta . D)^2``.

    ``D`` is ``(windows, columns, samples)``: each column contiguous, as the products want it.
    """
    DW = D * W[:, None, :]
    A = DW @ np.swapaxes(D, 1, 2)
    rhs = (DW @ X[:, :, None])[:, :, 0]
    ridge = 1e-9 * np.trace(A, axis1=1, axis2=2) + 1e-6  # empty windows stay solvable
    A += ridge[:, None, None] * np.eye(D.shape[1])
    return np.asarray(np.linalg.solve(A, rhs[..., None])[..., 0], dtype=np.float64)


def _design(omega: FloatArray, tau_s: FloatArray, poly: FloatArray, drift: bool) -> FloatArray:
    """Columns: cubic baseline (``poly``, 4 rows), ripple and its 2nd harmonic, [drifting
    ripple amplitude]; ``(windows, columns, samples)``."""
    ph = omega[:, None] * tau_s[None, :]
    cos, sin = np.cos(ph), np.sin(ph)
    D = np.empty((ph.shape[0], 10 if drift else 8, ph.shape[1]))
    D[:, :4, :] = poly[None, :, :]
    D[:, 4], D[:, 5] = cos, sin
    D[:, 6], D[:, 7] = 2 * cos * cos - 1, 2 * sin * cos  # cos 2ph, sin 2ph
    if drift:
        D[:, 8], D[:, 9] = poly[1] * cos, poly[1] * sin
    return D


def _fit_windows(
    p: FloatArray, w: FloatArray, fs: float, cfg: DetectorConfig
) -> tuple[FloatArray, FloatArray]:
    """Baseline plus ripple model per sample, and the share of windows that back it (0..1)."""
    hop = max(1, _n(cfg.fit_window_s, fs) // 3)
    L = 3 * hop
    n = p.size
    starts = np.arange(-2 * hop, n, hop)
    inside = (starts[:, None] + np.arange(L)[None, :] >= 0) & (
        starts[:, None] + np.arange(L)[None, :] < n
    )
    X = _spans(p, L, starts)
    W = _spans(w, L, starts) * inside
    tau = (np.arange(L) - L / 2) / fs  # s from the window centre
    half_s = L / (2 * fs)
    ts = tau / half_s  # [-1, 1) for conditioning
    poly = np.stack([ts**j for j in range(4)])
    omega = 2 * np.pi * _frequencies(X, W, fs, cfg)
    lo_w, hi_w = (2 * np.pi * f for f in cfg.ripple_band_hz)
    for _ in range(3):
        # Gauss-Newton on the frequency: an error delta shows as ts-proportional terms
        beta = _solve(_design(omega, tau, poly, True), W, X)
        a, b, c, d = beta[:, 4], beta[:, 5], beta[:, 8], beta[:, 9]
        r2 = a**2 + b**2
        step = np.where(r2 > 1.0, (b * c - a * d) / np.maximum(r2, 1e-12), 0.0) / half_s
        omega = np.clip(omega + np.clip(step, -0.3, 0.3), lo_w, hi_w)
    # the final fit holds the ripple's amplitude over the window: a drifting amplitude would
    # also fit a run of pulses phase-locked to the ripple
    D = _design(omega, tau, poly, False)
    model = (_solve(D, W, X)[:, None, :] @ D)[:, 0, :]
    enough = W.sum(axis=1) >= 0.1 * L
    hann = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(L) / L)
    wt = (hann[None, :] * enough[:, None] * inside).ravel()
    pos = (starts[:, None] + np.arange(L)[None, :] + L).ravel()
    num = np.bincount(pos, wt * model.ravel(), minlength=n + 2 * L)[L : L + n]
    den = np.bincount(pos, wt, minlength=n + 2 * L)[L : L + n]
    full = hann.sum() / hop  # what the windows add up to where all of them are good
    return np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0), den / full


def detect_block(p_psi: ArrayLike, fs: float, t0_s: float, cfg: DetectorConfig) -> BlockPulses:
    """Leading edges of the pulses in one block of pressure samples."""
    p = np.nan_to_num(np.asarray(p_psi, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    # no standpipe reads beyond this; clipping keeps garbage from overflowing the fit
    p = np.clip(p, -MAX_PSI, MAX_PSI)
    empty = np.zeros(0)
    if p.size < max(16, _n(2 * cfg.pulse_width_s, fs)):  # no room for a pulse and a gap
        z = np.zeros(p.size, dtype=np.bool_)
        return BlockPulses(empty, empty, z, z)
    on, steady = pump_state(p, fs, cfg)
    coarse = _coarse_mask(p, fs, steady, cfg)
    mask = coarse
    k = np.ones(2 * _n(0.1, fs) + 1, bool)
    for it in range(cfg.refits + 1):
        model, support = _fit_windows(p, (steady & ~mask).astype(np.float64), fs, cfg)
        y = ndimage.uniform_filter1d(p - model, 3)
        if it == cfg.refits:
            break
        # what the fit leaves above 0.4 of a pulse is a pulse the coarse pass missed: mask it
        # too and fit again (masking more never biases the fit, missing a pulse does)
        hit = (y > 0.4 * cfg.min_pulse_psi) & steady & (support > 0.3)
        grown = mask | np.asarray(ndimage.binary_dilation(hit, k), dtype=np.bool_)
        if np.array_equal(grown, mask):
            break
        mask = grown
    usable = steady & (support > 0.3)
    y[~usable] = 0.0
    edges, height = _edges(y, usable, fs, cfg)
    return BlockPulses(t0_s + edges, height, on, steady)


def _edges(
    y: FloatArray, usable: BoolArray, fs: float, cfg: DetectorConfig
) -> tuple[FloatArray, FloatArray]:
    """Half-height crossings of the runs of ``y`` that look like pulses (times from sample 0)."""
    lo = y > 0.25 * cfg.min_pulse_psi
    d = np.diff(np.concatenate([[False], lo, [False]]).astype(np.int8))
    start, end = np.flatnonzero(d == 1), np.flatnonzero(d == -1)  # run is [start, end)
    if start.size == 0:
        return np.zeros(0), np.zeros(0)
    # reduceat over [start_i, start_{i+1}) includes the gap after each run: fine, it is below lo
    peak = np.maximum.reduceat(y, start)
    keep = (peak > 0.5 * cfg.min_pulse_psi) & (start > 0) & (end < y.size)
    start, end = start[keep], end[keep]
    # a run that touches samples without a model is cut, its edge unknown
    whole = usable[start - 1] & usable[np.minimum(end, y.size - 1)]
    start, end = start[whole], end[whole]
    if start.size == 0:
        return np.zeros(0), np.zeros(0)
    width_n = end - start
    maxlen = int(width_n.max())
    idx = start[:, None] + np.arange(maxlen)[None, :]
    inrun = idx < end[:, None]
    seg = np.where(inrun, y[np.minimum(idx, y.size - 1)], np.nan)
    trim = _n(0.1, fs)
    interior = inrun & (np.arange(maxlen)[None, :] >= trim) & (idx < (end - trim)[:, None])
    plateau = np.where(interior, seg, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: runs shorter than trims
        height = np.nanmedian(plateau, axis=1)
    height = np.where(np.isfinite(height), height, np.nanmax(seg, axis=1))
    half = 0.5 * height
    above = np.where(inrun, seg >= half[:, None], False)
    first = np.argmax(above, axis=1)
    last = maxlen - 1 - np.argmax(above[:, ::-1], axis=1)
    k1 = start + first
    k2 = start + last
    y0, y1 = y[k1 - 1], y[k1]
    t_rise = (k1 - 1) + np.clip((half - y0) / np.where(y1 > y0, y1 - y0, 1.0), 0.0, 1.0)
    z0, z1 = y[k2], y[np.minimum(k2 + 1, y.size - 1)]
    t_fall = k2 + np.clip((z0 - half) / np.where(z0 > z1, z0 - z1, 1.0), 0.0, 1.0)
    width_s = (t_fall - t_rise) / fs
    ok = (
        (height >= 0.6 * cfg.min_pulse_psi)
        & (width_s >= 0.5 * cfg.pulse_width_s)
        & (width_s <= 1.6 * cfg.pulse_width_s)
    )
    return np.asarray(t_rise[ok] / fs, np.float64), np.asarray(height[ok], np.float64)


@dataclass
class PumpWindow:
    """A stretch with the pumps off (``t_end_s`` None while they still are)."""

    t_start_s: float
    t_end_s: float | None = None


@dataclass
class _Chunking:
    core: int
    context: int  # before the core
    ahead: int  # after it: how long a pulse waits for its frame to be decoded


@dataclass
class PulseDetector:
    """Streaming detector: push pressure blocks, get leading edges of complete pulses.

    ``push`` returns the edges of every pulse settled so far (in order, each once) and
    ``done_s``, the time before which no further pulse will be reported.
    """

    rate_hz: float
    t_start_s: float = 0.0
    config: DetectorConfig = field(default_factory=DetectorConfig)

    def __post_init__(self) -> None:
        fs = self.rate_hz
        if not (np.isfinite(fs) and fs >= MIN_RATE_HZ):
            raise InputError(
                f"pressure sampled at {fs!r} Hz: decoding 0.5 s pulses against 3 Hz ripple "
                f"needs at least {MIN_RATE_HZ:g} Hz"
            )
        cfg = self.config
        self._ch = _Chunking(_n(cfg.chunk_s, fs), _n(cfg.context_s, fs), _n(cfg.lookahead_s, fs))
        self._buf = np.zeros(0)
        self._buf0 = 0  # absolute index of _buf[0]
        self._next_core = 0  # absolute index where the next core starts
        self._last_edge = -np.inf
        self._pumps_on: bool | None = None
        self.pump_windows: list[PumpWindow] = []
        self.done_s = self.t_start_s
        self.n_samples = 0

    def push(self, p_psi: ArrayLike) -> FloatArray:
        block = np.asarray(p_psi, dtype=np.float64).ravel()
        self._buf = np.concatenate([self._buf, block])
        self.n_samples += block.size
        out = []
        while self._buf0 + self._buf.size >= self._next_core + self._ch.core + self._ch.ahead:
            out.append(self._process(self._next_core + self._ch.core))
        return np.concatenate(out) if out else np.zeros(0)

    def flush(self) -> FloatArray:
        out = []
        end = self._buf0 + self._buf.size
        while self._next_core < end:
            out.append(self._process(min(self._next_core + self._ch.core, end)))
        return np.concatenate(out) if out else np.zeros(0)

    def _process(self, core_end: int) -> FloatArray:
        fs = self.rate_hz
        core0 = self._next_core
        lo = max(self._buf0, core0 - self._ch.context)
        hi = min(self._buf0 + self._buf.size, core_end + self._ch.ahead)
        seg = self._buf[lo - self._buf0 : hi - self._buf0]
        t_lo = self.t_start_s + lo / fs
        res = detect_block(seg, fs, t_lo, self.config)
        t_core0, t_core1 = self.t_start_s + core0 / fs, self.t_start_s + core_end / fs
        at_end = hi == self._buf0 + self._buf.size and core_end == hi
        limit = np.inf if at_end else t_core1
        e = res.edges_s
        min_gap = 0.5 * self.config.pulse_width_s
        e = e[(e < limit) & (e > self._last_edge + min_gap) & (e >= t_core0 - min_gap)]
        if e.size:
            self._last_edge = float(e[-1])
        self._pump_transitions(res.pumps_on[core0 - lo : core_end - lo], t_core0)
        self._next_core = core_end
        self.done_s = t_core1
        drop = max(0, (core_end - self._ch.context) - self._buf0)
        self._buf = self._buf[drop:]
        self._buf0 += drop
        return np.asarray(e, dtype=np.float64)

    def _pump_transitions(self, on: BoolArray, t0: float) -> None:
        if on.size == 0:
            return
        fs = self.rate_hz
        if self._pumps_on is None and not on[0]:
            self.pump_windows.append(PumpWindow(t0))
        prev = on[0] if self._pumps_on is None else self._pumps_on
        seq = np.concatenate([[prev], on]).astype(np.int8)
        for i in np.flatnonzero(np.diff(seq)):
            t = float(t0 + i / fs)
            if on[i]:
                if self.pump_windows and self.pump_windows[-1].t_end_s is None:
                    self.pump_windows[-1].t_end_s = t
            else:
                self.pump_windows.append(PumpWindow(t))
        self._pumps_on = bool(on[-1])


def detect_pulses(
    p_psi: ArrayLike, rate_hz: float, t_start_s: float = 0.0, config: DetectorConfig | None = None
) -> FloatArray:
    """Leading edges of every pulse in a whole pressure record, s."""
    det = PulseDetector(rate_hz, t_start_s, config or DetectorConfig())
    return np.concatenate([det.push(p_psi), det.flush()])
