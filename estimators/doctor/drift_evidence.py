"""What the drift tracker tells the doctor: the tracked calibration before an impact, and the
coefficient jumps across it.

The tracker (:class:`estimators.drift.tracker.DriftTracker`, one per tool, as the runtime's drift
stage runs it) estimates at every station the deviations ``x`` of the six biases (mG, nT) and
scale factors (ppm) from the bench calibration, with covariance ``P``, from *every* station
since the start of the run (and the rotating stretches between them), not only the few the
doctor's residual fit looks at.

- :func:`tracked_before`: the tracker's estimate at the last station before a time, as a
  calibration (bench with ``x`` folded in) and the 1-sigma of its biases: what the degraded
  survey starts from (the drift up to the failure is then tracked, not merely bounded).
- :func:`tracked_baseline`: the residuals (G_L, H_L, dip against the references) the tracked
  calibration accounts for at each station, for the doctor's residual fit to subtract: before
  the first impact the tracker's own estimate at each station (drift is not damage), after it
  the estimate at the last station before the impact (so the residuals after are the
  tracker's innovations, the change not absorbed).
- :func:`impact_jumps`: the jump of the coefficients across each impact, as
  :class:`estimators.doctor.fault_fit.CoefficientJumps` evidence. The running tracker itself is a
  poor witness of a jump (its random walk is slow, its gate rejects the first readings after a
  change, and the doctor holds it once a sensor is judged changed), so the jump is estimated by
  a tracker started afresh at the impact: around the calibration tracked at the last station
  before (``bench + x_b``), with ``P0 = P_b + Q_shock`` where ``Q_shock = diag(shock_sigma^2)`` is
  what a shock may do to a sensor, updated by the stations after the impact up to the next one.
  Its state is then the jump ``x_a`` (from the tracked calibration before), with covariance
  ``P_a``; ``CoefficientJumps`` scores a hypothesis by ``(x_a - predicted) / sqrt(diag P_a)``.

  The tracker has no state for an axis tilt, so a tilt is learnt as bias and scale jumps, by
  amounts that depend on the attitudes of the stations after the impact (C tilted towards A
  moves A's bias and C's scale factor). What it would learn, ``T d`` for a tilt ``d``, is
  found from the same stations: the jump tracker again around the calibration with a small
  tilt of each sensor folded in, whose state differs from ``x_a`` by ``T`` times that tilt
  (:class:`_FreshJump`). Predicting no jump for a tilt had made the jump evidence always count
  against it: C tilts of 0.2 to 0.4 deg were judged A bias shifts.

Units of the jumps: ``B_*`` in g (accelerometers) or nT, ``SF_*`` relative, as
``CoefficientJumps`` and :class:`estimators.doctor.faults.Correction` take them.

A tracker with optional states (the BHA's soft iron, the references' offsets: ``--soft-iron``,
``--reference-offsets``) gives the same evidence, its states told by the size of the records'
``x``: the tracked calibration folds the soft iron in (:meth:`DriftModel.corrected`), the
residuals are taken against the references as tracked (offsets added), and the tracker started
at an impact carries the optional states too, around the values tracked before (a shock moves
neither the BHA's magnetisation nor the site's field: its ``Q_shock`` leaves them alone). The
jumps are of the 12 sensor states.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, FloatArray
from estimators.core.stations import StationReading
from estimators.core.survey import dip_rad, total, wrap_deg
from estimators.doctor.fault_fit import CoefficientJumps
from estimators.doctor.faults import Correction, corrected_calibration
from estimators.doctor.gaps import Gap, station_cadence_s, station_slots
from estimators.doctor.impacts import Impact
from estimators.drift.model import (
    BIAS_SCALE,
    N_STATES,
    REFERENCE_OFFSET_NAMES,
    SF_SCALE,
    SOFT_IRON_NAMES,
    DriftModel,
    state_names,
)
from estimators.drift.tracker import (
    REFERENCE_OFFSET_SIGMA,
    STEEL_BHA_SOFT_IRON_PPM,
    DriftTracker,
    TrackedSurvey,
    TrackerConfig,
)

JUMP_NAMES: tuple[str, ...] = tuple(
    [f"B_{s}" for s in ALL_SENSORS] + [f"SF_{s}" for s in ALL_SENSORS]
)
# state units (mG, nT, ppm) -> the units of CoefficientJumps (g, nT, relative)
_TO_JUMP = np.concatenate([BIAS_SCALE, np.full(6, SF_SCALE)])


@dataclass(frozen=True)
class TrackedState:
    """The tracker's estimate at one station.

    Attributes
    ----------
    t_s : the station's end time
    calibration : the bench calibration with the tracked deviations folded in
    bias_sigma : (6,) 1-sigma of each sensor's bias deviation, g (A, B, C) and nT (X, Y, Z)
    sf_sigma : (6,) 1-sigma of each relative scale-factor deviation
    """

    t_s: float
    calibration: Calibration
    bias_sigma: FloatArray
    sf_sigma: FloatArray


@dataclass(frozen=True)
class JumpConfig:
    """How the jump across an impact is estimated.

    ``shock_sigma`` is the prior 1-sigma of a change at a shock, state units (mG, nT, ppm):
    broad (ten times the gross end of the doctor's sizes would still be within three sigma),
    so that the stations after decide. ``max_after``: stations after the impact used: the
    nearest, since the jump is the change *at* the impact and stations farther off mix in the
    drift since (on runs drifting at twice the sheets' rate, eight stations after turned four
    clean runs of 32 into false bias shifts, three did not). ``information_share``: the
    weight ``w`` of the jump's information (see the module docstring). ``config``: the
    tracker's knobs; the jump tracker takes the first station after the shock (the running
    tracker freezes it).
    """

    shock_sigma: tuple[float, ...] = (30.0,) * 3 + (3000.0,) * 3 + (30000.0,) * 6
    max_after: int = 8
    information_share: float = 0.5
    config: TrackerConfig = field(default_factory=TrackerConfig)
    tilt_step_rad: float = 1e-3


def _model(bench: Calibration, n_states: int) -> DriftModel:
    """The tracker's model of a state of ``n_states`` entries (its optional states by name)."""
    names = state_names(n_states)
    return DriftModel(
        bench,
        soft_iron=SOFT_IRON_NAMES[0] in names,
        reference_offsets=REFERENCE_OFFSET_NAMES[0] in names,
    )


def tracked_reference(ref: Reference, x: FloatArray) -> Reference:
    """The references as a tracker of state ``x`` has them: with its reference offsets added
    (``ref`` itself without them)."""
    names = state_names(x.size)
    if REFERENCE_OFFSET_NAMES[0] not in names or ref.field_nt is None or ref.dip_deg is None:
        return ref
    d_g, d_f, d_dip = (float(x[names.index(n)]) for n in REFERENCE_OFFSET_NAMES)
    return replace(
        ref,
        gravity_g=ref.gravity_g + BIAS_SCALE[0] * d_g,
        field_nt=ref.field_nt + d_f,
        dip_deg=ref.dip_deg + d_dip,
    )


def _fresh_config(config: TrackerConfig, n_states: int) -> TrackerConfig:
    """The jump tracker's knobs for a running tracker of ``n_states``: its optional states on
    (their prior comes with ``P0``: the values here only say which), no shock freeze."""
    names = state_names(n_states)
    soft = config.soft_iron_prior_ppm or STEEL_BHA_SOFT_IRON_PPM
    ref = config.reference_offset_sigma or REFERENCE_OFFSET_SIGMA
    return replace(
        config,
        shock_limit_g=np.inf,
        soft_iron_prior_ppm=soft if SOFT_IRON_NAMES[0] in names else None,
        reference_offset_sigma=ref if REFERENCE_OFFSET_NAMES[0] in names else None,
    )


def _before(history: Sequence[TrackedSurvey], t_s: float) -> TrackedSurvey | None:
    """The tracker's record at the last station that ended before ``t_s`` and entered the
    filter (rejected unreadable stations carry no state worth having)."""
    best = None
    for rec in history:
        if rec.station.t_end_s < t_s and np.isfinite(rec.nis):
            best = rec
    return best


def tracked_before(
    history: Sequence[TrackedSurvey], bench: Calibration, t_s: float
) -> TrackedState | None:
    """The calibration tracked at the last station before ``t_s`` (None if there is none)."""
    rec = _before(history, t_s)
    if rec is None:
        return None
    sigma = rec.sigma[:N_STATES] * _TO_JUMP
    cal = _model(bench, rec.x.size).corrected(rec.x)
    return TrackedState(float(rec.station.t_end_s), cal, sigma[:6], sigma[6:])


def tracked_states(
    history: Sequence[TrackedSurvey], bench: Calibration, impacts: Sequence[Impact]
) -> list[TrackedState]:
    """:func:`tracked_before` at every impact (those with a station before them)."""
    out = [tracked_before(history, bench, imp.time_s) for imp in impacts]
    return [s for s in out if s is not None]


def impact_jumps(
    history: Sequence[TrackedSurvey],
    bench: Calibration,
    ref: Reference,
    stations: Sequence[StationReading],
    impacts: Sequence[Impact],
    config: JumpConfig | None = None,
    gaps: Sequence[Gap] = (),
) -> list[CoefficientJumps]:
    """The coefficient jump across each impact (see the module docstring).

    ``history``: the running tracker's records (:attr:`DriftTracker.history`); ``stations``:
    every station of the stream, in any order. An impact with no tracked station before it,
    or no usable station after it, gives no block. The stations after are counted in slots, a
    gap taking those of the stations it hid (:mod:`estimators.doctor.gaps`: the jump is the
    change at the impact, and a gap must not pull in stations farther off).
    """
    config = config or JumpConfig()
    if not ref.has_field:
        return []
    order = sorted(stations, key=lambda s: s.t_start_s)
    times = sorted(i.time_s for i in impacts)
    ends = sorted(i.t_end_s for i in impacts)
    shock_var = np.asarray(config.shock_sigma, dtype=np.float64) ** 2
    cadence_s = station_cadence_s(np.array([s.t_start_s for s in order]), gaps)
    out: list[CoefficientJumps] = []
    for n, t0 in enumerate(times):
        rec = _before(history, t0)
        if rec is None:
            continue
        t_next = times[n + 1] if n + 1 < len(times) else np.inf
        after = [s for s in order if s.t_start_s > ends[n] and s.t_end_s < t_next]
        slots = station_slots(np.array([s.t_start_s for s in after]), ends[n], gaps, cadence_s)
        after = [s for s, slot in zip(after, slots, strict=True) if slot < config.max_after]
        if not after:
            continue
        n = rec.x.size
        # around the state before: its sensor and soft-iron terms folded into the calibration,
        # its reference offsets into the references
        base = _model(bench, n).corrected(rec.x)
        q_shock = np.diag(np.concatenate([shock_var, np.zeros(n - N_STATES)]))
        fresh = _FreshJump(
            tracked_reference(ref, rec.x), _fresh_config(config.config, n), rec.P + q_shock, after
        )
        found = fresh.first(base)
        if found is None:
            continue
        first, taken, clean = found
        var = np.diag(first.P)[:N_STATES]
        jump = first.x[:N_STATES] * _TO_JUMP
        # where every station was taken as the gate found it, the open gate's plain run is this
        plain = jump if clean else None
        out.append(
            CoefficientJumps(
                JUMP_NAMES,
                jump,
                np.sqrt(var / config.information_share) * _TO_JUMP,
                t_s=float(t0),
                tilt_response=fresh.tilt_response(
                    base, first.station.t_end_s, taken, config.tilt_step_rad, plain
                ),
            )
        )
    return out


@dataclass(frozen=True)
class _FreshJump:
    """The tracker started afresh at an impact (see the module docstring), on the stations
    after it, around a calibration."""

    ref: Reference
    config: TrackerConfig
    P0: FloatArray
    after: Sequence[StationReading]

    def _smoothed(
        self, cal: Calibration, stations: Sequence[StationReading], config: TrackerConfig
    ) -> tuple[list[TrackedSurvey], list[TrackedSurvey]]:
        """The records as filtered and as smoothed (RTS), their states only: the jumps are the
        states, no survey of these trackers is ever shown."""
        fresh = DriftTracker(cal, self.ref, config, P0=self.P0, surveys=False)
        used = [fresh.update(s) for s in stations]
        return used, fresh.smooth()

    def first(self, cal: Calibration) -> tuple[TrackedSurvey, list[StationReading], bool] | None:
        """The state at the first station after the impact, smoothed (RTS) with the later
        ones (the change at the impact, the drift since told apart by the random walk), the
        stations that entered the filter, and whether every station entered it as the gate
        found it (then a tracker with the gate open on them runs the same steps); None if
        none entered."""
        used, smoothed = self._smoothed(cal, self.after, self.config)
        if not any(u.accepted for u in used):
            return None
        first = next(r for r in smoothed if r.accepted or r.status == "frozen")
        clean = all(u.accepted and not u.reason for u in used)
        return first, [s for s, u in zip(self.after, used, strict=True) if u.accepted], clean

    def tilt_response(
        self,
        base: Calibration,
        first_t_s: float,
        taken: Sequence[StationReading],
        step_rad: float,
        plain: FloatArray | None = None,
    ) -> dict[str, FloatArray]:
        """What a tilt of each sensor makes this tracker learn as jumps at the station that
        ended at ``first_t_s`` (units of :data:`JUMP_NAMES` per rad), by differences: a tilt
        ``d`` of the readings after the impact is accounted for by a calibration whose row of
        ``m`` has it (:func:`estimators.doctor.faults.corrected_calibration`), and a tracker
        around that calibration learns ``jump - T d`` from the same stations, to first order
        in ``d``. The same stations: those ``taken`` by the tracker the jump came from, with
        its gate open, since a gate deciding otherwise for a slightly tilted calibration would
        make the differences a station's whole weight, not a slope. ``plain``: the jump
        around ``base`` itself, where :meth:`first` found it on these very steps."""
        open_gate = replace(self.config, gate_confidence=1.0)
        k = next(i for i, s in enumerate(taken) if s.t_end_s >= first_t_s)

        def state(cal: Calibration) -> FloatArray:
            x = self._smoothed(cal, taken, open_gate)[1][k].x[:N_STATES]
            return np.asarray(x * _TO_JUMP, dtype=np.float64)

        if plain is None:
            plain = state(base)
        out: dict[str, FloatArray] = {}
        for sensor in ALL_SENSORS:
            cols = []
            for j in range(2):
                d = [0.0, 0.0]
                d[j] = step_rad
                tilted = corrected_calibration(base, [Correction(sensor, "misalignment", tuple(d))])
                cols.append((plain - state(tilted)) / step_rad)
            out[sensor] = np.column_stack(cols)
        return out


def _residuals(cal: Calibration, ref: Reference, v: FloatArray, temp_c: FloatArray) -> FloatArray:
    """``(K, 3)``: G_L - g (g), H_L - F (nT), dip - dip_ref (deg)."""
    G, H = cal.gravity(v[:, :3], temp_c), cal.field(v[:, 3:], temp_c)
    out = np.full((len(v), 3), np.nan)
    out[:, 0] = total(G) - ref.gravity_g
    if ref.field_nt is not None:
        out[:, 1] = total(H) - ref.field_nt
    if ref.dip_deg is not None:
        out[:, 2] = wrap_deg(np.degrees(dip_rad(G, H)) - ref.dip_deg)
    return out


def tracked_baseline(
    history: Sequence[TrackedSurvey],
    bench: Calibration,
    ref: Reference,
    stations: Sequence[StationReading],
    impacts: Sequence[Impact],
) -> FloatArray:
    """``(K, 3)`` per station (in the order given): bench residuals minus tracked residuals.

    With ``r(cal)`` the residuals of a station under a calibration, the baseline is
    ``r(bench) - r(bench + x_j)`` (the latter against the references as tracked, where the
    tracker has their offsets), where ``x_j`` is the tracker's state after station ``k``
    itself when ``k`` is before the first impact, else after the last station before the
    first impact (a prediction: the random walk's mean stays put). Subtracted from the bench
    residuals it leaves ``r(bench + x_j)``. Zero where the tracker has no state to offer.
    """
    out = np.zeros((len(stations), 3))
    if not stations or not history:
        return out
    first = min((i.time_s for i in impacts), default=np.inf)
    by_start = {round(r.station.t_start_s, 6): r for r in history if np.isfinite(r.nis)}
    last_before = _before(history, first)
    model = _model(bench, history[0].x.size)
    v = np.array([s.v for s in stations])
    temp = np.array([s.temp_c for s in stations])
    r_bench = _residuals(bench, ref, v, temp)
    groups: dict[int, tuple[TrackedSurvey, list[int]]] = {}
    for k, st in enumerate(stations):
        rec = by_start.get(round(st.t_start_s, 6)) if st.t_end_s < first else last_before
        if rec is None:
            continue
        groups.setdefault(rec.index, (rec, []))[1].append(k)
    for rec, ks in groups.values():
        idx = np.array(ks)
        cal = model.corrected(rec.x)
        tracked = _residuals(cal, tracked_reference(ref, rec.x), v[idx], temp[idx])
        out[idx] = r_bench[idx] - tracked
    return np.nan_to_num(out)


@dataclass(frozen=True)
class DriftInputs:
    """Everything the doctor takes from a drift tracker, ready for
    :func:`estimators.doctor.diagnosis.diagnose` (``drift=``)."""

    evidence: tuple[CoefficientJumps, ...] = ()
    tracked: tuple[TrackedState, ...] = ()
    baseline: FloatArray | None = None


def drift_inputs(
    history: Sequence[TrackedSurvey],
    bench: Calibration,
    ref: Reference,
    stations: Sequence[StationReading],
    impacts: Sequence[Impact],
    config: JumpConfig | None = None,
    gaps: Sequence[Gap] = (),
) -> DriftInputs:
    """:func:`impact_jumps`, :func:`tracked_states` and :func:`tracked_baseline` at once
    (``baseline`` in the order of ``stations``); empty without history or field reference."""
    if not history or not ref.has_field:
        return DriftInputs()
    return DriftInputs(
        tuple(impact_jumps(history, bench, ref, stations, impacts, config, gaps)),
        tuple(tracked_states(history, bench, impacts)),
        tracked_baseline(history, bench, ref, stations, impacts),
    )
