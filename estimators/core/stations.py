"""Static survey stations: one averaged reading of a still tool.

A station comes either from the raw sample stream (station detection over CAN samples) or
ready-made from the tool (a mud-pulse SURVEY frame holds the averages of its static readings).
Everything downstream (surveys, drift tracking, QC, doctor) works on ``StationReading``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estimators.core.samples import FLOW, OVERFLOW_BITS, POWER_GOOD, Samples
from estimators.core.sensor_model import FloatArray
from estimators.core.sheets import FLUXGATE, JA5M36


@dataclass(frozen=True)
class StationReading:
    """The averaged raw reading of one static station.

    Attributes
    ----------
    stream : which tool ("" for a single-tool source)
    t_start_s, t_end_s : the static window, seconds since the run's first message (``time_s``
        of conventions.md, as the samples'), never the source's clock
    v : (6,) mean volts A, B, C, X, Y, Z
    temp_c : mean temperature, degC
    n_samples : how many samples were averaged (0 when the tool averaged them itself)
    v_std : (6,) standard deviation of the samples, volts (NaN when unknown)
    status : OR of the status words over the window
    shock_max_g : largest shock peak since the previous station, g
    source : "can" (detected in samples) or "mudpulse" (a SURVEY frame)
    seq : the tool's sequence number for the station where it has one, else -1
    quantum_v : (6,) step to which ``v`` was rounded, volts, where it was (a telemetered
        reading: the frame's resolution, mudpulse.md); None for a mean of the samples
    run_offset_s : what puts ``t_start_s`` and ``t_end_s`` on the run's clock (seconds since the
        run's first message, the source's clock, where the rig's depth feed is): 0 but for a
        mud-pulse station, whose times are its decoder's from its stream's first frame
    """

    stream: str
    t_start_s: float
    t_end_s: float
    v: FloatArray
    temp_c: float
    n_samples: int = 0
    v_std: FloatArray | None = None
    status: int = 0
    shock_max_g: float = 0.0
    source: str = "can"
    seq: int = -1
    quantum_v: FloatArray | None = None
    run_offset_s: float = 0.0

    @property
    def t_mid_s(self) -> float:
        return 0.5 * (self.t_start_s + self.t_end_s)

    def __post_init__(self) -> None:
        v = np.asarray(self.v, dtype=np.float64)
        if v.shape != (6,):
            raise ValueError(f"a station holds 6 mean voltages, not shape {v.shape}")
        object.__setattr__(self, "v", v)
        std = np.full(6, np.nan) if self.v_std is None else np.asarray(self.v_std, np.float64)
        object.__setattr__(self, "v_std", std)


# --- station detection ----------------------------------------------------------------------


@dataclass(frozen=True)
class StationCriteria:
    """What makes a stretch of raw samples a static survey station.

    A *candidate* sample has the pumps off (FLOW bit clear), sensor power good, no ADC
    overflow and a shock peak below ``max_shock_g``. Within a run of candidates the tool is
    *still* at a sample when, over the ``window_s`` centred on it, every accelerometer's
    standard deviation is below ``accel_std_max_v`` and every magnetometer's below
    ``mag_std_max_v``, and the tool turns slower than ``max_rotation_deg_s`` about its axis
    (the angle of the X-Y magnetometer pair and of the A-B accelerometer pair, each where its
    amplitude exceeds ``min_rotation_amplitude_v`` so that the angle means something). Each
    still span, less ``trim_s`` at both ends (settling; symmetric so the mid-time stays put),
    of at least ``min_duration_s`` and ``min_samples`` is one station. A gap of more than
    ``max_gap_s`` without samples ends a run.

    ``one_noisy_channel``: a sensor a shock has left noisy must not hide every station after
    it (the doctor needs them most then), so the still test takes, per triad, the *second*
    largest standard deviation: any real motion (a turn moves two lateral channels at once,
    vibration all three) still fails it, one broken channel does not; a pair with a noisy
    channel then does not measure the turn rate (see ``_rotation_ok``), the other pair does.
    ``reject_overflow``: samples with an ADC-overflow bit are no candidates (the default: a
    clipped average is no survey); the doctor keeps them, as evidence of a saturated sensor.
    ``one_pinned_channel``: as with a noisy channel, one sensor overflowing does not hide the
    stations (a jar can leave a sensor pinned at its rail for the rest of the run, and the
    survey without it is still good): a sample whose overflow bits name one sensor stays a
    candidate, the station's ``status`` carrying the bit, and the field QC fails every survey
    that uses that sensor there; two or more sensors overflowing, and it is no candidate.

    Defaults: 5 mg and 150 nT at the sheets' nominal scale factors (3 V/g, 8e-5 V/nT): far above
    sensor noise, far below drilling vibration or any rotation.
    """

    require_pumps_off: bool = True
    require_power_good: bool = True
    max_shock_g: float = 5.0
    window_s: float = 2.0
    accel_std_max_v: float = 5e-3 * JA5M36.sf_nominal
    mag_std_max_v: float = 150.0 * FLUXGATE.sf_nominal
    max_rotation_deg_s: float = 0.5
    min_rotation_amplitude_v: float = 0.1
    trim_s: float = 2.0
    min_duration_s: float = 15.0
    min_samples: int = 10
    max_gap_s: float = 5.0
    one_noisy_channel: bool = True
    reject_overflow: bool = True
    one_pinned_channel: bool = True


_OVERFLOW_MASK = sum(OVERFLOW_BITS.values())
# how many sensors overflow, by a status word's overflow bits (one lookup, not one test a bit:
# a live run asks at every sample)
_N_OVERFLOWING = np.array([(w & _OVERFLOW_MASK).bit_count() for w in range(_OVERFLOW_MASK + 1)])


def candidates(samples: Samples, c: StationCriteria) -> NDArray[np.bool_]:
    """Samples that could belong to a station by their flags and shock alone."""
    ok = samples.shock_g <= c.max_shock_g
    if c.require_pumps_off:
        ok &= (samples.status & FLOW) == 0
    if c.require_power_good:
        ok &= (samples.status & POWER_GOOD) != 0
    if c.reject_overflow:
        n_over = _N_OVERFLOWING[samples.status & _OVERFLOW_MASK]
        ok &= n_over <= (1 if c.one_pinned_channel else 0)
    return np.asarray(ok)


class _Sums:
    """Prefix sums over a run's samples, rows ``base`` .. ``n`` (row ``k``: the sum over the
    samples before ``k``): of the volts centred on the run's first sample and of their
    squares, of the squared successive differences (row ``k``: those of samples ``1 .. k-1``),
    of the sensor pairs as complex numbers (``z``: columns ``X + iY``, ``A + iB``) and of the
    times.
    Extended by carrying the last row into the new samples' cumulative sum, which is the
    same sequential sum as one over the whole run, to the bit."""

    def __init__(self) -> None:
        self.base = 0
        self.n = 0
        self.s1 = np.zeros((1, 6))
        self.s2 = np.zeros((1, 6))
        self.d2 = np.zeros((1, 6))
        self.z = np.zeros((1, 2), dtype=np.complex128)
        self.t = np.zeros(1)

    def extend(self, run: Samples) -> None:
        """Rows up to ``len(run)`` (``run``: the whole run so far, from its first sample)."""
        a, n = self.n, len(run)
        if n <= a:
            return
        v = run.v
        x = v[a:n] - v[0]  # centred: keeps the cumulative sums well conditioned
        d2 = np.zeros((n - a, 6))
        lo = max(a, 1)  # the first sample has no difference: its rows stay 0
        d2[lo - a :] = np.diff(v[lo - 1 : n], axis=0) ** 2
        self.s1 = _carried(self.s1, x)
        self.s2 = _carried(self.s2, x * x)
        self.d2 = _carried(self.d2, d2)
        z = np.empty((n - a, 2), dtype=np.complex128)
        z[:, 0] = v[a:n, 3] + 1j * v[a:n, 4]
        z[:, 1] = v[a:n, 0] + 1j * v[a:n, 1]
        self.z = _carried(self.z, z)
        self.t = _carried(self.t, run.t_s[a:n])
        self.n = n

    def drop_before(self, row: int) -> None:
        """Keep rows ``row`` .. ``n`` only."""
        k = row - self.base
        if k > 0:
            for name in ("s1", "s2", "d2", "z", "t"):
                setattr(self, name, getattr(self, name)[k:])
            self.base = row


def _carried(rows: NDArray[Any], new: NDArray[Any]) -> NDArray[Any]:
    """``rows`` followed by the running sum of ``new`` carried on from its last row."""
    out = np.empty((len(rows) + len(new), *rows.shape[1:]), dtype=rows.dtype)
    out[: len(rows)] = rows
    part = out[len(rows) :]
    part[...] = new
    part[0] += rows[-1]
    np.cumsum(part, axis=0, out=part)
    return out


def _window_std(s: _Sums, lo: NDArray[np.intp], hi: NDArray[np.intp]) -> FloatArray:
    """Standard deviation of each channel over the windows ``[lo, hi)``."""
    b = s.base
    n = (hi - lo)[:, None].astype(np.float64)
    mean = (s.s1[hi - b] - s.s1[lo - b]) / n
    var = (s.s2[hi - b] - s.s2[lo - b]) / n - mean * mean
    return np.asarray(np.sqrt(np.maximum(var, 0.0)), dtype=np.float64)


def _window_noise(s: _Sums, lo: NDArray[np.intp], hi: NDArray[np.intp]) -> FloatArray:
    """Per-sample noise of each channel over the windows ``[lo, hi)``, from successive
    differences: ``sigma^2 = mean(d^2) / 2`` (a slow trend adds little to ``d``)."""
    b = s.base
    # d[k - 1] = x[k] - x[k - 1]: the window's differences are those of k in (lo, hi)
    n = np.maximum(hi - lo - 1, 1)[:, None].astype(np.float64)
    total = s.d2[np.maximum(hi, 1) - b] - s.d2[lo + 1 - b]
    return np.asarray(np.sqrt(np.maximum(total, 0.0) / (2.0 * n)), dtype=np.float64)


# the channels of the sensor pairs whose angle gives the turn rate (the columns of ``_Sums.z``)
_PAIR_CHANNELS = np.array([[3, 4], [0, 1]])


def _rotation_ok(
    s: _Sums,
    noise_v: FloatArray,
    lo: NDArray[np.intp],
    hi: NDArray[np.intp],
    c: StationCriteria,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Turn rate about the tool axis from the angle of each sensor pair (columns: the lateral
    magnetometers, the lateral accelerometers), where it is measurable.

    With ``z = x + i y`` (``s.z``: its prefix sums, rows from ``s.base``), the angle turned over
    a window is ``arg(z_2 conj(z_1))`` between the
    means ``z_1``, ``z_2`` of its two halves (no unwrapping), over the time between their mean
    times. Means, not the end samples: one sample's angle carries the sensor noise ``sigma``
    over the amplitude, 0.3 deg for a magnetometer pair across a 3600 nT lateral field, as
    much as a slow turn moves it. A turn of half a revolution or more within ``window_s``
    can alias here, but it never passes the standard-deviation test ``still_mask`` applies
    with it. The pair *measures* where both halves' amplitude is at least
    ``min_rotation_amplitude_v`` and the rate's own noise,
    ``sqrt(2) sigma / (|z| sqrt(n_half)) / dt``, is below a third of ``max_rotation_deg_s``
    (``sigma``: the pair's sample noise over the window, from ``noise_v``, every channel's
    from successive differences so that the turn itself does not count as noise; a pair too
    noisy to tell does not vote). Returns (rate within the limit, measurable), ``(m, 2)``.
    """
    b, ct = s.base, s.t
    mid = (lo + hi) // 2
    n1 = (mid - lo).astype(np.float64)
    n2 = (hi - mid).astype(np.float64)
    ok_n = (n1 >= 1) & (n2 >= 1)
    n1, n2 = np.maximum(n1, 1.0), np.maximum(n2, 1.0)
    cz = s.z
    z1 = (cz[mid - b] - cz[lo - b]) / n1[:, None]
    z2 = (cz[hi - b] - cz[mid - b]) / n2[:, None]
    dt = (ct[hi - b] - ct[mid - b]) / n2 - (ct[mid - b] - ct[lo - b]) / n1
    dt = np.where(ok_n & (dt > 0), dt, np.inf)[:, None]
    rate = np.degrees(np.abs(np.angle(z2 * np.conj(z1)))) / dt
    amp = np.minimum(np.abs(z1), np.abs(z2))
    pairs = noise_v[:, _PAIR_CHANNELS]  # (m, pair, its two channels)
    sigma = np.sqrt(0.5 * (pairs[:, :, 0] ** 2 + pairs[:, :, 1] ** 2))
    noise = np.degrees(
        np.sqrt(2.0) * sigma / (np.maximum(amp, 1e-12) * np.sqrt(np.minimum(n1, n2))[:, None])
    )
    measurable = (
        ok_n[:, None]
        & (amp >= c.min_rotation_amplitude_v)
        & (noise / dt <= c.max_rotation_deg_s / 3.0)
    )
    return np.asarray(rate <= c.max_rotation_deg_s), np.asarray(measurable)


STILL_CHUNK = 256  # samples a run grows by before their verdicts are worked out


class StillMask:
    """``still_mask`` of one run of candidate samples, worked out as the run grows.

    A sample's verdict needs the samples of its window, half a ``window_s`` either side, so it
    is known once a later sample lies beyond its window (or the run has ended). ``update`` works
    out every verdict so known whenever the run has grown by ``STILL_CHUNK`` samples since the
    last time (``final``: all of them), keeping of the prefix sums (:class:`_Sums`) only the
    rows the remaining windows reach; the verdicts are those of the whole run at once, to the
    bit, however it was cut, and a station's close costs at most a chunk and a window.
    """

    def __init__(self, criteria: StationCriteria) -> None:
        self.c = criteria
        self._sums = _Sums()
        self._verdicts: list[NDArray[np.bool_]] = []
        self._done = 0

    def update(self, run: Samples, final: bool = False) -> None:
        """``run``: every sample of the run so far, from its first."""
        n = len(run)
        if not final and n - self._sums.n < STILL_CHUNK:
            return
        self._sums.extend(run)
        t = run.t_s
        half = 0.5 * self.c.window_s
        ti = t[self._done :]
        hi = np.searchsorted(t, ti + half, side="right")
        m = len(ti) if final else int(np.count_nonzero(hi < n))  # hi grows with i
        if m == 0:
            return
        lo = np.searchsorted(t, ti[:m] - half, side="left")
        self._verdicts.append(_still(self._sums, lo, hi[:m], self.c))
        self._done += m
        if self._done < n:
            self._sums.drop_before(int(np.searchsorted(t, t[self._done] - half, side="left")))

    def mask(self) -> NDArray[np.bool_]:
        """The verdicts worked out so far, in sample order."""
        return np.concatenate(self._verdicts) if self._verdicts else np.zeros(0, dtype=bool)


def _still(
    s: _Sums, lo: NDArray[np.intp], hi: NDArray[np.intp], c: StationCriteria
) -> NDArray[np.bool_]:
    """The verdicts of the samples whose windows are ``[lo, hi)``."""
    std = _window_std(s, lo, hi)
    limit = np.array([c.accel_std_max_v] * 3 + [c.mag_std_max_v] * 3)
    quiet = std <= limit
    if c.one_noisy_channel:  # per triad, at most one channel over its limit
        ok = (quiet[:, :3].sum(axis=1) >= 2) & (quiet[:, 3:].sum(axis=1) >= 2)
    else:
        ok = quiet.all(axis=1)
    rate_ok, measurable = _rotation_ok(s, _window_noise(s, lo, hi), lo, hi, c)
    # a pair with a channel over its limit does not vote either (a noisy channel's noise need
    # not be white: its successive differences can understate it)
    measurable &= quiet[:, _PAIR_CHANNELS].all(axis=2)
    ok &= (~measurable | rate_ok).all(axis=1)
    return np.asarray(ok)


def still_mask(samples: Samples, c: StationCriteria) -> NDArray[np.bool_]:
    """Where, within one run of candidate samples, the tool is still (see StationCriteria)."""
    m = StillMask(c)
    m.update(samples, final=True)
    return m.mask()


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``[start, stop)`` of every run of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def stations_in_run(
    run: Samples,
    c: StationCriteria,
    stream: str = "",
    shock_max_g: float = 0.0,
    still: NDArray[np.bool_] | None = None,
) -> list[StationReading]:
    """The stations of one complete run of candidate samples: its still spans, trimmed
    (``still``: its ``still_mask`` where already worked out)."""
    out: list[StationReading] = []
    if len(run) < c.min_samples:
        return out
    for a, b in _runs(still_mask(run, c) if still is None else still):
        t = run.t_s[a:b]
        # the samples trim_s inside both ends: a slice of the (sorted) times, so views
        lo = a + int(np.searchsorted(t, t[0] + c.trim_s, side="left"))
        hi = a + int(np.searchsorted(t, t[-1] - c.trim_s, side="right"))
        if hi - lo < c.min_samples:
            continue
        s = run.select(slice(lo, hi))
        if s.t_s[-1] - s.t_s[0] < c.min_duration_s:
            continue
        out.append(
            StationReading(
                stream=stream,
                t_start_s=float(s.t_s[0]),
                t_end_s=float(s.t_s[-1]),
                v=s.v.mean(axis=0),
                temp_c=float(s.temp_c.mean()),
                n_samples=len(s),
                v_std=s.v.std(axis=0, ddof=1),
                status=int(np.bitwise_or.reduce(s.status)),
                shock_max_g=shock_max_g,
                source="can",
            )
        )
    return out


class SampleBuffer:
    """Samples held block by block in arrays that grow by doubling: appending a block costs
    its own length (amortised), reading every held sample back (``samples``) is a view, never
    a join of the blocks. What a live stage holds between stations (a bus gives blocks of a
    sample or two)."""

    def __init__(self) -> None:
        self._n = 0
        self._held = Samples.empty()  # capacity rows, the first _n of them in use

    def __len__(self) -> int:
        return self._n

    def append(self, block: Samples) -> None:
        k = len(block)
        if self._n + k > len(self._held):
            grown = Samples.concatenate([self.samples(), block])
            cap = max(2 * len(grown), 64)
            self._held = Samples.concatenate([grown, _zeros(cap - len(grown))])
            self._n = len(grown)
            return
        h, a, b = self._held, self._n, self._n + k
        h.t_s[a:b] = block.t_s
        h.v[a:b] = block.v
        h.temp_c[a:b] = block.temp_c
        h.shock_g[a:b] = block.shock_g
        h.status[a:b] = block.status
        self._n = b

    def samples(self) -> Samples:
        """Every held sample, as views (valid until the next ``append`` or ``keep``)."""
        return self._held.select(slice(0, self._n))

    def keep(self, index: slice | NDArray[np.bool_]) -> None:
        """Hold only the samples ``index`` picks (of ``samples()``)."""
        kept = self.samples().select(index)
        self._n = 0
        self.append(kept)

    def clear(self) -> None:
        self._n = 0


def _zeros(n: int) -> Samples:
    return Samples(
        np.zeros(n), np.zeros((n, 6)), np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.uint16)
    )


class StationDetector:
    """Station detection over a stream of sample blocks (live) or one array (batch).

    ``feed`` returns the stations whose run of candidate samples ended in that block (a
    station is known once the pumps come back on, as the tool itself knows it); ``flush``
    closes the open run at the end of input. Samples of an open run are held until it ends, so
    where the blocks are cut never changes a station. ``shock_max_g`` of a station is the
    largest shock peak since the previous station's run ended. ``known_at`` holds, for each
    station the last ``feed`` returned, the index in its block of the sample that closed the
    station's run (a sample that is no candidate, or the first after a gap): where a live
    tool, fed sample by sample, would have known it.
    """

    def __init__(self, criteria: StationCriteria | None = None, stream: str = "") -> None:
        self.criteria = criteria or StationCriteria()
        self.stream = stream
        self._run = SampleBuffer()
        self._still = StillMask(self.criteria)
        self._last_t: float | None = None
        self._shock = 0.0
        self.known_at: list[int] = []

    @property
    def pending_s(self) -> float:
        """How long the open run of quiet samples has lasted (0 when none is open)."""
        if not len(self._run):
            return 0.0
        t = self._run.samples().t_s
        return float(t[-1] - t[0])

    def _close(self) -> list[StationReading]:
        if not len(self._run):
            return []
        run = self._run.samples()
        self._still.update(run, final=True)
        still = self._still.mask()
        found = stations_in_run(run, self.criteria, self.stream, self._shock, still)
        self._run.clear()
        self._still = StillMask(self.criteria)
        if found:
            self._shock = 0.0
        return found

    def feed(self, samples: Samples) -> list[StationReading]:
        n = len(samples)
        self.known_at = []
        if n == 0:
            return []
        out: list[StationReading] = []
        t = samples.t_s
        ok = candidates(samples, self.criteria)
        prev = t[0] if self._last_t is None else self._last_t
        gap = np.diff(t, prepend=prev) > self.criteria.max_gap_s
        self._last_t = float(t[-1])
        # pieces: runs of candidates, cut at gaps
        edges = sorted(
            {0, n, *np.flatnonzero(gap).tolist(), *(np.flatnonzero(np.diff(ok)) + 1).tolist()}
        )
        for a, b in itertools.pairwise(edges):
            piece_shock = float(samples.shock_g[a:b].max())
            if gap[a]:
                out += self._close()
            self.known_at += [a] * (len(out) - len(self.known_at))
            if ok[a]:
                self._run.append(samples.select(slice(a, b)))
                self._still.update(self._run.samples())
                self._shock = max(self._shock, piece_shock)
            else:
                out += self._close()
                self.known_at += [a] * (len(out) - len(self.known_at))
                self._shock = max(self._shock, piece_shock)
        return out

    def flush(self) -> list[StationReading]:
        return self._close()


def detect_stations(
    samples: Samples, criteria: StationCriteria | None = None, stream: str = ""
) -> list[StationReading]:
    """Every station of a whole recording's samples (batch form of StationDetector)."""
    det = StationDetector(criteria, stream)
    return det.feed(samples) + det.flush()
