"""Drift tracking: an extended Kalman filter (filterpy) around the bench calibration.

``DriftTracker.update(station)`` runs once per survey station, in time order, and returns the
station's corrected solution (vectors and survey: the one computation of it) with the state;
``DriftTracker.update_rotation(circle)`` takes the rotating stretch between two stations when
the raw samples are at hand
(:mod:`estimators.drift.rotation_circle`); ``DriftTracker.smooth()`` runs once at the end (replay)
and returns every station again, corrected with a Rauch-Tung-Striebel pass over the whole run. The
state, process and measurement models are in :mod:`estimators.drift.model`, the guarded update
in :mod:`estimators.drift.update`. One tracker per tool (``StationReading.stream``).

At each station, in this order:

1. **Predict** to the station's mid-time: ``x = F x``, ``P = F P F^T + Q`` with ``F = I`` and the
   sheets' random walk ``Q`` over the elapsed time (filterpy ``ExtendedKalmanFilter.predict``);
   with ``TrackerConfig.drift_rate_tau_s`` each core state moves along a drift rate of its own
   (:class:`estimators.drift.model.DriftProcess`: ``F`` and ``Q`` of the integrated
   Gauss-Markov rate, 12 more filter states that no record or row shows).
2. **Innovation** ``y = z_ref - h(x)`` of ``[G_L, H_L, dip]`` against the references, with
   ``R = J_u diag(sigma_u^2) J_u^T + diag(sigma_ref^2)``: the averaged axis noise (sheet floor,
   or the station's own scatter) carried through the survey maths, plus the references'
   station-to-station uncertainty (:class:`ReferenceSigma`).
3. **Guards**, each recorded with its reason, none silent:

   - an overflow bit in the station's status: the average is of clipped readings. *Rejected*,
     unless the clipped sensors are all of a triad held as failed (:meth:`DriftTracker.hold`),
     whose readings the station's update then does not use.
   - a shock above ``shock_limit_g`` since the previous station (a jar impact): the sensors may
     have shifted, learning is *frozen* for this station and ``freeze_stations_after_shock - 1``
     more, the survey carried on the pre-shock state; so is any :meth:`DriftTracker.hold`
     (but one around a failed triad, which learns on from the measurement it does not enter).
   - ``NIS = y^T S^-1 y`` above the chi-square quantile of 3 degrees of freedom at
     ``gate_confidence`` (11.34 at 99 %): interference, a bad reading. *Rejected.* After
     ``reopen_after_rejections`` in a row the next failing station is taken with ``P`` scaled
     until its NIS is 3 (the filter is then what is off), and that is recorded too.

4. **Update**, Joseph form, with the states the station's geometry does not excite (excitation
   below ``consider_fraction``, see :func:`estimators.drift.update.innovation`) as Schmidt
   consider states: near vertical the lateral accelerometers carry no gravity, so their scale
   factors are held (not moved, variance growing by ``Q`` only), not left to wander on
   correlations; rotating-stretch updates keep holding them. ``P`` is symmetrised and checked
   positive definite (repaired and counted in ``repairs`` if ever not).

Drillstring interference: with ``TrackerConfig.soft_iron_prior_ppm`` set, the state carries the
BHA's soft-iron terms after the core 12 (:mod:`estimators.drift.model`), constant while the BHA
is in the hole (no process noise), learnt from the attitude varying across the stations.
:meth:`DriftTracker.new_bha` says a BHA change came before the next measurement: that predict
resets the soft-iron terms to their prior (``F`` zero on them, ``Q`` their prior variance, so
the smoother does not carry one BHA's terms into another's run) and opens the magnetometer
biases by the hard iron a new BHA may bring.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.samples import OVERFLOW_BITS
from estimators.core.sensor_model import ALL_SENSORS, FloatArray, TriadKind, triad_of
from estimators.core.sheets import SEVERE_SHOCK_G
from estimators.core.stations import StationReading
from estimators.core.survey import Surveys, compute_surveys
from estimators.drift.model import (
    MEASUREMENT_NAMES,
    N_MEASUREMENTS,
    N_REFERENCE_OFFSETS,
    N_SOFT_IRON,
    N_STATES,
    STATE_NAMES,
    DriftModel,
    DriftProcess,
    StationTerms,
    axis_noise,
    measurement_R,
    reference_vector,
    state_names,
    walk_sigma_per_sqrt_h,
)
from estimators.drift.rotation_circle import RotationReading
from estimators.drift.second_shot import (
    N_PAIR,
    SECOND_SHOT_UNITS,
    FirstShot,
    StationUpdate,
    first_shot,
    shot_pair,
)
from estimators.drift.smoothing import rts_smooth_segments
from estimators.drift.update import (
    Innovation,
    ensure_positive_definite,
    innovation,
    schmidt_joseph_update,
)
from estimators.errors import ReferenceValueError

Status = Literal["accepted", "rejected", "frozen"]
# why a second shot is not taken with its first: the pair's status, reason and innovation
_Refusal = tuple[Status, str, "Innovation | None"]

# ISCWSA MWD error model, Rev 5, 1 sigma (conventions.md): what is left of a bench calibration
# in the field, before any multi-station correction. State units: mG, nT, ppm.
ISCWSA_PRIOR_SIGMA: tuple[float, ...] = (0.41,) * 3 + (70.0,) * 3 + (500.0,) * 3 + (1600.0,) * 3
# A steel BHA's soft iron, axial and cross-axial, 1 sigma, ppm of the earth's field: the
# figures of pipeline/sim/interference.py's typical steel BHA (0.5 % and 0.1 %)
STEEL_BHA_SOFT_IRON_PPM: tuple[float, float] = (5000.0, 1000.0)
# The hard iron of a BHA, magnetometer x, y, z, 1 sigma, nT: ISCWSA MWD's axial magnetic
# interference AMIL (220 nT, estimators/uncertainty/models.py); it has no cross-axial term
BHA_HARD_IRON_SIGMA_NT: tuple[float, float, float] = (0.0, 0.0, 220.0)
# Offsets of the site's references over a run, gravity mG, total field nT, dip deg, 1 sigma: half
# the industry's field QC bands (300 nT, 0.3 deg: conventions.md), a geomagnetic model's error
# at a site taken as their 2 sigma; gravity 0.1 mG, the project's assumption
REFERENCE_OFFSET_SIGMA: tuple[float, float, float] = (0.1, 150.0, 0.15)
# The drift rates' correlation time, s (estimators.drift.model.DriftProcess): a temperature
# history and ageing move a coefficient smoothly over minutes, not by independent steps. Over
# the 360 s between a run's stations (60 s surveys, 300 s stands) the simulator's drift (a
# spline through random-walk knots 600 s apart, pipeline/sim/timeline.py) has 0.52 of a random
# walk's increment variance; this process at 200 s has 0.54 (1 - (tau/L)(1 - exp(-L/tau))).
# Shorter is rougher, a random walk in the limit; on the simulator's healthy runs 150 to 250 s
# do alike (tests/test_drift_interference.py's table), 400 s and longer gate good stations.
DRIFT_RATE_TAU_S = 200.0
# a triad judged failed: the measurement its sensors do not enter (G_L has no magnetometer in
# it, H_L no accelerometer), and the core states of that triad (biases, then scale factors)
_KEPT_MEASUREMENT: dict[TriadKind, int] = {"mag": 0, "accel": 1}
_TRIAD_STATES: dict[TriadKind, tuple[int, ...]] = {
    "accel": (0, 1, 2, 6, 7, 8),
    "mag": (3, 4, 5, 9, 10, 11),
}
# what a rotating stretch's lateral circle measures: the X and Y biases and scale factors
_LATERAL_STATES = tuple(STATE_NAMES.index(n) for n in ("b_X_nt", "b_Y_nt", "sf_X_ppm", "sf_Y_ppm"))
# the records' solution of a tracker made with ``surveys=False``: no station's
NO_SURVEYS = compute_surveys(np.zeros((0, 3)), np.zeros((0, 3)))


@dataclass(frozen=True)
class ReferenceSigma:
    """1-sigma uncertainty of the references from one station to the next (white).

    What changes between two stations 30 m and some minutes apart: diurnal variation of the
    field, its gradient along the hole, the gravity gradient with depth. An offset of the whole
    reference over the run is not white and is not modelled here: at these measurements it
    looks much like a sensor deviation (a total-field offset like a common magnetometer scale
    change) and would be absorbed as one.
    """

    gravity_g: float = 20e-6
    field_nt: float = 20.0
    dip_deg: float = 0.02

    def R(self) -> FloatArray:
        """Their diagonal covariance in measurement units (mG, nT, deg)."""
        return np.diag(np.array([1e3 * self.gravity_g, self.field_nt, self.dip_deg]) ** 2)


@dataclass(frozen=True)
class TrackerConfig:
    """Every knob of the drift tracker, with the defaults a run uses.

    Attributes
    ----------
    reference_sigma : the references' station-to-station uncertainty
    prior_sigma : 1-sigma of the bench solution's deviation at the first station, state units
        (default the ISCWSA MWD Rev 5 figures); a full ``P0`` can be given to the tracker instead
    walk_per_sqrt_h : random-walk intensity per state, state units per sqrt(h) (default: sheets)
    gate_confidence : NIS gate, chi-square with 3 degrees of freedom
    shock_limit_g : a shock peak above this since the previous station freezes learning
        (100 g: the "severe" shock level of MWD tools; drilling vibration stays well below it,
        jar impacts are hundreds to thousands of g)
    freeze_stations_after_shock : stations frozen by one shock, the first included
    reopen_after_rejections : after this many consecutive gate rejections the next failing
        reading is taken after all, with ``P`` scaled up until its NIS is its expected value
        (the filter, not the readings, is then what is off: a lock-out is never left to last)
    consider_fraction : excitation below which a state is a consider state at a station
    observed_fraction : a state counts as observed once its variance is below this fraction of
        what it would be without any measurement
    min_inc_deg : azimuth and gravity toolface are NaN below this inclination
    soft_iron_prior_ppm : 1-sigma of the soft-iron terms (axial, cross-axial) at the start of
        each BHA run, ppm; None (the default) leaves them out of the state (12 states)
    bha_hard_iron_sigma_nt : with soft iron, the 1-sigma hard iron of a BHA (x, y, z, nT): added
        to the magnetometer bias prior, and the change a BHA change may bring to those biases
    reference_offset_sigma : 1-sigma of constant offsets of the references over the run
        (gravity mG, total field nT, dip deg: ``REFERENCE_OFFSET_SIGMA``), three more states
        after any soft iron; None (the default) takes the references as exact but for
        ``reference_sigma``'s white part
    drift_rate_tau_s : correlation time of the drift rates, seconds: each core state moves
        along a rate of its own (a first-order Gauss-Markov process, :class:`DriftProcess`),
        12 more filter states after every other, walking at the sheets' rate over times
        longer than this (``DRIFT_RATE_TAU_S`` matches the simulator's drift); None (the
        default) makes each state a random walk (``F = I``, 12 fewer states). The rates stay
        inside the filter: records, rows and ``n_states`` are the other states'. With them a
        frozen or rejected station's survey is carried on the state predicted along its rates,
        not on the state before it
    """

    reference_sigma: ReferenceSigma = field(default_factory=ReferenceSigma)
    prior_sigma: tuple[float, ...] = ISCWSA_PRIOR_SIGMA
    walk_per_sqrt_h: tuple[float, ...] | None = None
    gate_confidence: float = 0.99
    shock_limit_g: float = SEVERE_SHOCK_G
    freeze_stations_after_shock: int = 1
    reopen_after_rejections: int = 5
    consider_fraction: float = 1e-3
    observed_fraction: float = 0.5
    min_inc_deg: float = 0.0
    soft_iron_prior_ppm: tuple[float, float] | None = None
    bha_hard_iron_sigma_nt: tuple[float, float, float] = BHA_HARD_IRON_SIGMA_NT
    reference_offset_sigma: tuple[float, float, float] | None = None
    drift_rate_tau_s: float | None = None

    @property
    def n_states(self) -> int:
        """The states a record reports (the filter's, less any drift rates)."""
        soft = 0 if self.soft_iron_prior_ppm is None else N_SOFT_IRON
        ref = 0 if self.reference_offset_sigma is None else N_REFERENCE_OFFSETS
        return N_STATES + soft + ref

    def walk(self) -> FloatArray:
        """The random-walk intensity of every state; soft iron does not walk."""
        core = (
            walk_sigma_per_sqrt_h()
            if self.walk_per_sqrt_h is None
            else np.asarray(self.walk_per_sqrt_h, dtype=np.float64)
        )
        return np.concatenate([core, np.zeros(self.n_states - N_STATES)])

    def process(self) -> DriftProcess:
        """The drift's process model (its ``F`` and ``Q`` of a step)."""
        return DriftProcess(self.walk(), self.drift_rate_tau_s)

    def prior(self) -> FloatArray:
        """1-sigma of every state at the first station: with soft iron, the magnetometer biases
        also carry the BHA's hard iron (a steel BHA's axial field is some hundred nT, several
        times the bench's 70 nT: left out, it would be learnt as soft iron)."""
        core = np.array(self.prior_sigma, dtype=np.float64)
        soft: tuple[float, ...] = ()
        if self.soft_iron_prior_ppm is not None:
            core[3:6] = np.hypot(core[3:6], self.bha_hard_iron_sigma_nt)
            soft = self.soft_iron_prior_ppm
        ref = () if self.reference_offset_sigma is None else self.reference_offset_sigma
        return np.concatenate([core, soft, ref])


@dataclass(frozen=True)
class TrackedSurvey:
    """One station as the drift tracker saw it.

    Attributes
    ----------
    index : arrival order at the tracker (0, 1, ...)
    station : the reading itself
    time_s : station mid-time
    corrected : the station's solution (G, H and the survey) with the bench calibration plus
        the tracked drift ``x``: computed once, here
    x : (n,) drift state after this station (``STATE_NAMES``, mG / nT / ppm, then any soft
        iron)
    sigma : (12,) its 1-sigma
    P : (12, 12) its covariance
    status : "accepted" (learnt from), "rejected" (not learnt: reading or gate), "frozen"
    reason : why, when not accepted
    nis : normalised innovation squared (NaN when it could not be formed); a second shot
        taken with its first (:meth:`DriftTracker.update_second_shot`): the pair's, 5 dof
    y : (3,) innovation ``z_ref - h(x)`` before the update: G_L mG, H_L nT, dip deg (a second
        shot taken with its first: the first's G_L, H_L and dip less its own)
    y_sigma : (3,) 1-sigma of the innovation (``sqrt(diag S)``)
    inhibited : states held as consider states at this station
    observed : states the run has determined so far (variance below ``observed_fraction``)
    smoothed : True for the output of :meth:`DriftTracker.smooth`
    """

    index: int
    station: StationReading
    time_s: float
    corrected: Surveys
    x: FloatArray
    sigma: FloatArray
    P: FloatArray
    status: Status
    reason: str
    nis: float
    y: FloatArray
    y_sigma: FloatArray
    inhibited: tuple[str, ...]
    observed: tuple[str, ...]
    smoothed: bool = False

    @property
    def accepted(self) -> bool:
        return self.status == "accepted"

    def state_row(self) -> dict[str, object]:
        """The tracker's columns of a survey row (``TRACKED_COLUMNS``): status, reason, NIS,
        every state with its 1-sigma."""
        row: dict[str, object] = {
            "drift": self.status,
            "drift_reason": self.reason,
            "nis": self.nis,
        }
        for name, value, sigma in zip(state_names(self.x.size), self.x, self.sigma, strict=True):
            row[name] = float(value)
            row[f"{name}_sigma"] = float(sigma)
        return row


def tracked_columns(n_states: int = N_STATES) -> tuple[str, ...]:
    """The tracker's survey-CSV columns for a state of ``n_states`` (:meth:`state_row`'s keys)."""
    names = state_names(n_states)
    return ("drift", "drift_reason", "nis", *[c for n in names for c in (n, f"{n}_sigma")])


TRACKED_COLUMNS: tuple[str, ...] = tracked_columns()


@dataclass(frozen=True)
class TrackedRotation:
    """One rotating stretch as the drift tracker saw it (see :class:`TrackedSurvey`)."""

    index: int
    reading: RotationReading
    time_s: float
    status: Status
    reason: str
    nis: float
    y: FloatArray  # (2,) centre minus its prediction, nT
    y_sigma: FloatArray
    x: FloatArray
    sigma: FloatArray


@dataclass(frozen=True)
class TrackedSecondShot:
    """Two shots at one depth as the drift tracker saw them (``update_second_shot``):
    ``first`` and ``second`` the shots' station indices; ``y`` (5,) the first shot's G_L (mG),
    H_L (nT), dip, inclination and azimuth (deg) less the second's
    (:mod:`estimators.drift.second_shot`); the state after it. Not accepted, the second shot
    was taken as a station on its own (``reason`` says why)."""

    index: int
    first: int
    second: int
    time_s: float
    status: Status
    reason: str
    nis: float
    y: FloatArray
    y_sigma: FloatArray
    x: FloatArray
    sigma: FloatArray


@dataclass
class _Step:
    """One measurement time of the filter: what the smoother needs."""

    Q: FloatArray  # the process noise that brought the filter here
    F: FloatArray  # and the transition (identity but at a BHA change)
    x: FloatArray  # filtered state and covariance after it
    P: FloatArray
    record: TrackedSurvey | None  # None for a rotating stretch
    terms: StationTerms | None
    t_s: float = -math.inf
    rotation: TrackedRotation | None = None  # the rotating stretch's record
    bha_change: str | None = None  # a BHA change came before it (taken again by a restart)
    second_shot: TrackedSecondShot | None = None  # this station is a second shot: its pair
    shot: FirstShot | None = None  # what its update left, for a shot after it at its depth
    held: NDArray[np.bool_] | None = None  # the states its geometry held (a station's)


@dataclass(frozen=True)
class Checkpoint:
    """:meth:`DriftTracker.checkpoint`: the tracker's and its filter's attributes, each list
    and dict copied (the arrays are never changed in place: every step makes new ones)."""

    tracker: dict[str, Any]
    kf: dict[str, Any]


# what the tracker is told from outside (hold / resume), not what its measurements make
_TOLD = ("_hold_reason", "_hold_triad", "_hold_circles")


def _shallow(attributes: dict[str, Any]) -> dict[str, Any]:
    return {
        k: list(v) if isinstance(v, list) else dict(v) if isinstance(v, dict) else v
        for k, v in attributes.items()
    }


@dataclass(frozen=True)
class Restart:
    """A known step of the states at ``t_s`` (a jar's damage, as the doctor estimated it):
    ``dx`` (state units) added to ``x`` and ``var`` to the diagonal of ``P`` before step
    ``first``, the first measurement after ``t_s``; the smoother does not cross it."""

    t_s: float
    dx: FloatArray
    var: FloatArray
    reason: str
    first: int


class DriftTracker:
    """The drift EKF of one tool (one stream) over one run.

    Parameters
    ----------
    bench : the bench calibration the run starts from (both triads)
    reference : gravity, total field and dip at the site (a field reference is required)
    config : the knobs (:class:`TrackerConfig`)
    P0 : optional (n, n) covariance of the bench solution's deviation, state units; overrides
        ``config.prior_sigma`` (e.g. from the calibration's own covariance); n is 12, or 14 with
        soft iron (the reported states: any drift rates take their stationary prior beside it)
    surveys : False for a tracker whose states alone are wanted (the doctor's jump trackers,
        :mod:`estimators.doctor.drift_evidence`): its records' ``corrected`` is then
        :data:`NO_SURVEYS`, the survey maths skipped
    """

    def __init__(
        self,
        bench: Calibration,
        reference: Reference,
        config: TrackerConfig | None = None,
        P0: ArrayLike | None = None,
        *,
        surveys: bool = True,
    ) -> None:
        self.config = config or TrackerConfig()
        self._surveys = surveys
        if not reference.has_field:
            raise ReferenceValueError(
                "drift tracking needs a field reference (total field and dip)"
            )
        self.reference = reference
        # filterpy takes a second to import: paid by the run that tracks, not by every command
        # that names a tracker's type (the doctor's parser, for one)
        from filterpy.kalman import ExtendedKalmanFilter  # noqa: PLC0415

        self._process = self.config.process()
        self._n = self.config.n_states  # the states records report (no drift rates)
        n = self._process.n_states
        self.model = DriftModel(
            bench,
            soft_iron=self.config.soft_iron_prior_ppm is not None,
            reference_offsets=self.config.reference_offset_sigma is not None,
            drift_rates=self._process.n_rates > 0,
        )
        self.kf = ExtendedKalmanFilter(dim_x=n, dim_z=N_MEASUREMENTS)
        self.kf.x = np.zeros(n)
        if P0 is None:
            self.kf.P = np.diag(self.config.prior() ** 2)
        else:
            self.kf.P = np.array(P0, dtype=np.float64)
        self.kf.P = _with_rate_prior(self.kf.P, self._process.rate_prior(), n)
        if self.kf.P.shape != (n, n):
            raise ValueError(f"P0 must be ({n}, {n}), not {self.kf.P.shape}")
        if not np.allclose(self.kf.P, self.kf.P.T) or ensure_positive_definite(self.kf.P)[1]:
            raise ValueError("P0 must be symmetric positive definite")
        self.kf.F = np.eye(n)
        self.kf.Q = np.zeros((n, n))
        self._bha_change: str | None = None
        self.bha_changes: list[tuple[float, str]] = []
        self._z_ref = reference_vector(reference)
        self._R_ref = self.config.reference_sigma.R()
        self._open_var = np.diag(self.kf.P).copy()
        self._P0 = self.P.copy()
        self._t_last: float | None = None
        self._freeze_left = 0
        self._freeze_reason = ""
        self._hold_reason: str | None = None
        self._hold_triad: TriadKind | None = None
        self._hold_circles = False  # the circles are learnt around the hold (:meth:`hold`)
        self._gate_streak: dict[str, int] = {}
        self._gates = {
            dof: _gate(self.config.gate_confidence, dof) for dof in (1, 2, N_MEASUREMENTS, N_PAIR)
        }
        self._stream: str | None = None
        self._held = np.zeros(n, dtype=bool)
        self._history: list[TrackedSurvey] = []
        self._steps: list[_Step] = []
        self._rotations: list[TrackedRotation] = []
        self._second_shots: list[TrackedSecondShot] = []
        self._gain: StationUpdate | None = None  # the last update applied
        self._restarts: dict[float, Restart] = {}
        self._cuts: set[float] = set()  # where the smoother stops (:meth:`cut`)
        self.repairs = 0

    # --- state ------------------------------------------------------------------------------
    @property
    def x(self) -> FloatArray:
        return np.asarray(self.kf.x, dtype=np.float64)

    @property
    def P(self) -> FloatArray:
        return np.asarray(self.kf.P, dtype=np.float64)

    @property
    def history(self) -> list[TrackedSurvey]:
        """Every station so far, as returned by :meth:`update`."""
        return list(self._history)

    def calibration(self) -> Calibration:
        """The bench calibration with the current drift estimate folded in."""
        return self.model.corrected(self.x)

    def hold(self, reason: str, failed: tuple[str, ...] = (), *, circles: bool = False) -> None:
        """Freeze learning from the next station on until :meth:`resume` (e.g. by the doctor).

        ``failed``: the sensors judged failed. Where they are of one triad, the stations go on
        teaching the other triad's states through the one measurement the failed sensors do
        not enter (G_L without the magnetometers, H_L without the accelerometers), gated with
        one degree of freedom, the failed triad's states (and the soft iron, with the
        magnetometers) held as consider states: the drift of the good triad is still followed.
        So do the rotating stretches' lateral magnetometer circles where no held sensor enters
        them: around failed accelerometers, or around magnetometers the caller vouches for
        (``circles``: a tilt of Z, whose row of ``m`` the lateral components do not carry; a
        failed Z's reading does enter them, through the bench's cross-axis terms), the held
        triad's states as consider states. Every other hold freezes the circles too.
        """
        self._hold_reason = reason
        triads = {triad_of(s) for s in failed}
        self._hold_triad = triads.pop() if len(triads) == 1 else None
        self._hold_circles = self._hold_triad == "accel" or (
            circles and self._hold_triad == "mag" and set(failed) <= {"Z"}
        )

    def resume(self) -> None:
        self._hold_reason = None
        self._hold_triad = None
        self._hold_circles = False

    @property
    def hold_state(self) -> tuple[str | None, TriadKind | None, bool]:
        """What :meth:`hold` set (the reason, the failed triad, the circles learnt around it)."""
        return (self._hold_reason, self._hold_triad, self._hold_circles)

    def checkpoint(self) -> Checkpoint:
        """The whole filter as it stands, for :meth:`rollback` (a measurement taken ahead of
        time, kept only if nothing it depends on changes before its turn)."""
        return Checkpoint(_shallow(self.__dict__), _shallow(self.kf.__dict__))

    def rollback(self, checkpoint: Checkpoint) -> None:
        """Back to ``checkpoint``: every measurement since is forgotten, as if never taken; a
        :meth:`hold` or :meth:`resume` told since stays told."""
        told = {k: self.__dict__[k] for k in _TOLD}
        self.__dict__.clear()
        self.__dict__.update(_shallow(checkpoint.tracker), **told)
        self.kf.__dict__.clear()
        self.kf.__dict__.update(_shallow(checkpoint.kf))

    @property
    def restarts(self) -> list[Restart]:
        """The restarts in force, in time order."""
        return sorted(self._restarts.values(), key=lambda r: r.t_s)

    def restart(
        self, t_s: float, dx: ArrayLike, var: ArrayLike, reason: str
    ) -> list[TrackedSurvey]:
        """Restart the filter around a known step of its states at ``t_s``.

        A bias or scale jump at a jar impact is not drift: instead of a random walk learning
        it station by station, the filter goes back to its state before the first
        measurement after ``t_s``, moves ``x`` by ``dx`` (state units, ``(n,)`` over
        ``STATE_NAMES``), adds ``diag(var)`` (the estimate's variance) to ``P``, and takes
        every measurement since again, as it stands now (held or not: the doctor holds it
        while the judgement is provisional, and then the measurements since only carry the
        state forward, shifted exactly). A later call for the same ``t_s`` replaces the
        earlier one (zeros withdraw it), and :meth:`smooth` smooths the stretch either side
        of a restart on its own.

        Returns the station records taken again (their corrected solutions with them), in
        arrival order; :attr:`history` holds them in place of the old ones.
        """
        n = self.x.size
        # a step of the core states leaves the optional ones (soft iron, references) alone
        dx = _padded(np.asarray(dx, dtype=np.float64), n)
        var = _padded(np.asarray(var, dtype=np.float64), n)
        if dx.shape != (n,) or var.shape != (n,) or np.any(var < 0):
            raise ValueError(f"dx and var must be ({n},), var >= 0")
        first = next((k for k, s in enumerate(self._steps) if s.t_s > t_s), len(self._steps))
        self._restarts.pop(t_s, None)
        if np.any(dx) or np.any(var):
            self._restarts[t_s] = Restart(t_s, dx, var, reason, first)
        return self._rerun(first)

    def cut(self, t_s: float) -> None:
        """Smooth either side of ``t_s`` on its own, the state left as it is: a jar the doctor
        saw, whatever it judged, may have changed a sensor by less than it can tell, and the
        stations before it must not take that from the stations after (a restart cuts too)."""
        self._cuts.add(t_s)

    def _rerun(self, first: int) -> list[TrackedSurvey]:
        """The filter from before step ``first`` again, each restart applied where it starts."""
        again = self._steps[first:]
        del self._steps[first:]
        if first:
            prev = self._steps[first - 1]
            self.kf.x, self.kf.P, self._t_last = prev.x.copy(), prev.P.copy(), prev.t_s
            # the states the geometry held as it was then (a pair or a circle next keeps them)
            held = next((s.held for s in reversed(self._steps) if s.held is not None), None)
            self._held = np.zeros(self.x.size, dtype=bool) if held is None else held.copy()
        else:
            self.kf.x, self.kf.P, self._t_last = np.zeros_like(self.x), self._P0.copy(), None
            self._held = np.zeros(self.x.size, dtype=bool)
        self._open_var = np.diag(self._P0) + sum(
            (np.diag(s.Q) for s in self._steps), np.zeros(self.x.size)
        )
        # the shock's freeze is taken again from the readings; a gate streak starts afresh
        self._freeze_left, self._gate_streak = 0, {}
        # each BHA change goes in again before its own measurement; one told since the last
        # measurement stays for the next new one
        pending, t_again = self._bha_change, self._t_last
        self.bha_changes = [c for c in self.bha_changes if t_again is not None and c[0] <= t_again]
        out = []
        for k in range(first, first + len(again) + 1):
            for r in self._restarts.values():
                if r.first == k:
                    self.kf.x = self.x + r.dx
                    self.kf.P = self.P + np.diag(r.var)
            if k == first + len(again):
                break
            step = again[k - first]
            self._bha_change = step.bha_change
            if step.rotation is not None:
                self._rotation(step.rotation.reading, step.rotation.index)
            elif step.record is not None and step.second_shot is not None:
                out.append(
                    self._second(step.record.station, step.record.index, step.second_shot.index)
                )
            elif step.record is not None:
                out.append(self._station(step.record.station, step.record.index))
        self._bha_change = pending
        return out

    @staticmethod
    def _keep(records: list[Any], index: int, rec: Any) -> None:
        if index == len(records):
            records.append(rec)
        else:
            records[index] = rec

    def new_bha(self, reason: str = "BHA change") -> None:
        """A BHA change (a trip) comes before the next measurement: reset the soft iron to its
        prior and open the magnetometer biases by a new BHA's hard iron, at that predict."""
        self._bha_change = reason

    # --- one station ------------------------------------------------------------------------
    def update(self, station: StationReading) -> TrackedSurvey:
        """Take one station (in time order) and return its corrected survey and the state."""
        return self._station(station, len(self._history))

    def _station(self, station: StationReading, index: int) -> TrackedSurvey:
        """:meth:`update`, the record kept as station ``index`` (a restart takes it again)."""
        t = station.t_mid_s
        terms = self.model.terms(station.v[None, :], np.array([station.temp_c]))
        problem = _reading_problem(station) or self._order_problem(t)
        if problem is None and self._stream is not None and station.stream != self._stream:
            problem = f"stream {station.stream!r} is not this tracker's {self._stream!r}"
        if problem is not None:
            # not part of the filter's time line: nothing is predicted, nothing learnt
            rec = self._record(index, station, terms, "rejected", problem, None, ())
            self._keep(self._history, index, rec)
            return rec

        self._stream = station.stream
        bha = self._bha_change
        Q = self._predict(t)
        x, P = self.x, self.P
        h_all, H_all, J_u_all = self.model.linearise(terms, x)
        h, Hj, J_u = h_all[0], H_all[0], J_u_all[0]
        v_std = np.full(6, np.nan) if station.v_std is None else station.v_std
        sigma_u = axis_noise(terms, v_std[None, :], station.n_samples, station.quantum_v)[0]
        R = measurement_R(J_u, sigma_u, self._R_ref)
        inn = innovation(P, Hj, R, self._z_ref - h)

        status: Status = "accepted"
        reason = ""
        saturated = [s for s in ALL_SENSORS if station.status & OVERFLOW_BITS[s]]
        triad = self._hold_triad if self._hold_reason is not None else None
        # under a hold of one failed triad the station teaches through the one measurement
        # that triad does not enter: its own sensors' clipping does not reach that
        if saturated and not (triad is not None and {triad_of(s) for s in saturated} == {triad}):
            status, reason = "rejected", f"saturated ({', '.join(saturated)} overflow)"
        elif station.shock_max_g > self.config.shock_limit_g:
            self._freeze_left = max(self.config.freeze_stations_after_shock, 1)
            number = station.seq if station.seq >= 0 else index
            self._freeze_reason = f"shock of {station.shock_max_g:.0f} g before station {number}"
        used = list(range(N_MEASUREMENTS))
        if status == "accepted" and triad is not None and self._freeze_left == 0:
            status, reason, inn, inhibited = self._learn_without(triad, inn, Hj, R)
            used = [_KEPT_MEASUREMENT[triad]]
        else:
            if status == "accepted":
                status, reason, inn = self._guard(inn, Hj, R, "station")
            inhibited = self._apply(inn, Hj, R) if status == "accepted" else ()
        if status == "frozen" and self._freeze_left > 0:
            self._freeze_left -= 1

        rec = self._record(index, station, terms, status, reason, inn, inhibited)
        self._keep(self._history, index, rec)
        gain = self._gain if status == "accepted" else None
        shot = first_shot(gain, self.P.copy(), J_u[used], sigma_u)
        self._steps.append(
            _Step(
                Q, *self._filter_now(), rec, terms, t, None, bha, shot=shot, held=self._held.copy()
            )
        )
        return rec

    def _filter_now(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The filter's transition, state and covariance as they now stand, copied: what a
        :class:`_Step` keeps of the measurement just taken."""
        return self.kf.F.copy(), self.x.copy(), self.P.copy()

    def update_rotation(self, reading: RotationReading) -> TrackedRotation:
        """Take the lateral-magnetometer circle of a rotating stretch (between two stations).

        The centre measures the X and Y bias deviations directly
        (:mod:`estimators.drift.rotation_circle`); gated at the same confidence with 2 degrees
        of freedom, frozen like a station.
        """
        return self._rotation(reading, len(self._rotations))

    def _rotation(self, reading: RotationReading, index: int) -> TrackedRotation:
        """:meth:`update_rotation`, the record kept as stretch ``index``."""
        t = reading.t_mid_s
        problem = self._order_problem(t)
        if problem is None and self._stream is not None and reading.stream != self._stream:
            problem = f"stream {reading.stream!r} is not this tracker's {self._stream!r}"
        if problem is None and not np.all(np.isfinite(reading.centre_nt)):
            problem = "no usable circle"
        if problem is not None:
            rot = self._rotation_record(index, reading, "rejected", problem, None)
            self._keep(self._rotations, index, rot)
            return rot
        bha = self._bha_change
        Q = self._predict(t)
        if reading.shock_max_g > self.config.shock_limit_g:
            self._freeze_left = max(self.config.freeze_stations_after_shock, 1)
            self._freeze_reason = f"shock of {reading.shock_max_g:.0f} g while rotating"
        Hj = reading.jacobian(self.model.mag.m, self.model.n_states)
        y = reading.centre_nt - Hj @ self.x
        inn = innovation(self.P, Hj, reading.centre_cov, y)
        around = self._hold_reason is not None and self._hold_circles
        status, reason, inn = self._guard(inn, Hj, reading.centre_cov, "rotation", around)
        if status == "accepted":
            # the circle sees only X and Y, but the other states may learn through their
            # correlations, except those the last station's geometry held: they stay held
            consider = self._held.copy()
            if around:
                assert self._hold_triad is not None
                consider[list(_TRIAD_STATES[self._hold_triad])] = True
                if self._hold_triad == "mag":  # a tilted Z: X and Y are what the circle sees
                    consider[list(_LATERAL_STATES)] = False
                reason = f"circle learnt around the hold: {self._hold_reason}"
            self._apply(inn, Hj, reading.centre_cov, consider=self._with_rates(consider))
        rot = self._rotation_record(index, reading, status, reason, inn)
        self._keep(self._rotations, index, rot)
        self._steps.append(_Step(Q, *self._filter_now(), None, None, t, rot, bha))
        return rot

    def update_second_shot(self, station: StationReading) -> TrackedSurvey:
        """Take a second shot: ``station`` at the depth of the station taken last, the tool
        turned on bottom between them (the caller knows: no pumping between, the same MD).

        Where the station taken last was learnt from and nothing came between (no other
        measurement, BHA change, hold or freeze), the station is taken as its difference from
        that one, not against the references again (:mod:`estimators.drift.second_shot`),
        gated with 5 degrees of freedom, with consider states of its own as a station's;
        else, and where the pair fails its gate, as a station on its own
        (:meth:`update`). Either way :attr:`second_shots` records the pair, and a restart
        between the two shots is in it (the pair compares the stepped state with the
        unstepped one). Returns the second shot's record; the first shot's stays as it was
        streamed.
        """
        if not self._history:
            return self.update(station)
        return self._second(station, len(self._history), len(self._second_shots))

    def _second(self, station: StationReading, index: int, pair_index: int) -> TrackedSurvey:
        """:meth:`update_second_shot`, the records kept as station ``index`` and pair
        ``pair_index`` (a restart takes them again)."""
        first = self._history[index - 1]
        last = self._steps[-1] if self._steps else None
        t = station.t_mid_s
        refused: _Refusal | None = self._not_a_pair(station, first, last)
        if refused is None:
            # _not_a_pair has seen to these
            assert last is not None
            assert last.terms is not None
            assert last.shot is not None
            before = (self.x.copy(), self.P.copy(), self._t_last, self._open_var.copy())
            Q = self._predict(t)
            stretch = (station.t_start_s, station.t_end_s)
            if stretch == (first.station.t_start_s, first.station.t_end_s):
                # the readings do not time the two shots apart (a mud-pulse tool's frames name
                # only the pumps-off stretch both were taken in): the drift over all of it
                Q_shots = self._process.transition(stretch[1] - stretch[0])[1]
                self.kf.P = self.P + Q_shots
                self._open_var = self._open_var + np.diag(Q_shots)
                Q = Q + Q_shots
            terms = self.model.terms(station.v[None, :], np.array([station.temp_c]))
            sigma_u = axis_noise(
                terms, _v_std(station)[None, :], station.n_samples, station.quantum_v
            )[0]
            pair = shot_pair(
                self.model, last.terms, terms, (last.x, self.x), (last.shot.sigma_u, sigma_u)
            )
            # the first shot's state error reaches the second's through F (I: random walks)
            F_shots = self.kf.F if self._process.n_rates else None
            Hj, R, y = pair.of_second(last.shot, self.P, F_shots)
            inn = innovation(self.P, Hj, R, y)
            status, reason, inn = self._guard(inn, Hj, R, "second shot")
            if status == "accepted":
                # its own consider states: it sees the lateral states a station near
                # vertical holds, which is what it is for
                inhibited = self._apply(inn, Hj, R)
                own = replace(
                    inn, y=inn.y[:N_MEASUREMENTS], S=inn.S[:N_MEASUREMENTS, :N_MEASUREMENTS]
                )
                rec = self._record(index, station, terms, status, reason, own, inhibited)
                record = self._pair_record(pair_index, first, rec, status, reason, inn)
                self._keep(self._history, index, rec)
                shot = first_shot(self._gain, self.P.copy(), pair.J_u2, sigma_u)
                self._steps.append(
                    _Step(
                        Q,
                        *self._filter_now(),
                        rec,
                        terms,
                        t,
                        second_shot=record,
                        shot=shot,
                        held=self._held.copy(),
                    )
                )
                return rec
            # the two shots disagree: not a pair after all, the station on its own
            self.kf.x, self.kf.P, self._t_last, self._open_var = before
            refused = (status, f"{reason}: taken as a station on its own", inn)
        rec = self._station(station, index)
        if not self._steps or self._steps[-1].record is not rec:
            return rec  # unreadable: not in the filter's time line
        status, reason, inn_pair = refused
        record = self._pair_record(pair_index, first, rec, status, reason or rec.reason, inn_pair)
        self._steps[-1].second_shot = record
        return rec

    def _not_a_pair(
        self, station: StationReading, first: TrackedSurvey, last: _Step | None
    ) -> _Refusal | None:
        """Why the station is not taken as its difference from the station taken last, as a
        pair's status and reason (None: it is)."""
        frozen = (
            self._hold_reason is not None
            or self._freeze_left > 0
            or station.shock_max_g > self.config.shock_limit_g
        )
        if frozen:
            return ("frozen", "", None)  # the station's own record says why
        if first.status != "accepted":
            return (first.status, f"the first shot was not learnt from ({first.status})", None)
        if (
            last is None
            or last.record is None
            or last.record.index != first.index
            or last.terms is None
            or last.shot is None
        ):
            return ("rejected", "a measurement came between the two shots", None)
        if self._bha_change is not None:
            return ("rejected", "a BHA change came between the two shots", None)
        saturated = any(station.status & OVERFLOW_BITS[s] for s in ALL_SENSORS)
        problem = _reading_problem(station) or self._order_problem(station.t_mid_s)
        if problem is None and saturated:
            problem = "saturated"
        if problem is None and station.stream != self._stream:
            problem = f"stream {station.stream!r} is not this tracker's {self._stream!r}"
        if problem is not None:
            return ("rejected", f"the second shot was not learnt from: {problem}", None)
        return None

    def _pair_record(
        self,
        index: int,
        first: TrackedSurvey,
        second: TrackedSurvey,
        status: Status,
        reason: str,
        inn: Innovation | None,
    ) -> TrackedSecondShot:
        record = TrackedSecondShot(
            index,
            first.index,
            second.index,
            second.time_s,
            status,
            reason,
            math.nan if inn is None else inn.nis,
            np.full(N_PAIR, np.nan) if inn is None else inn.y.copy(),
            np.full(N_PAIR, np.nan) if inn is None else np.sqrt(np.diag(inn.S)),
            self.x[: self._n].copy(),
            np.sqrt(np.diag(self.P))[: self._n],
        )
        self._keep(self._second_shots, index, record)
        return record

    @property
    def second_shots(self) -> list[TrackedSecondShot]:
        """Every pair of shots so far, as :meth:`update_second_shot` took them."""
        return list(self._second_shots)

    @property
    def rotations(self) -> list[TrackedRotation]:
        """Every rotating stretch so far, as returned by :meth:`update_rotation`."""
        return list(self._rotations)

    def _order_problem(self, t: float) -> str | None:
        if self._t_last is not None and t < self._t_last:
            return f"out of order: mid-time {t:.1f} s is before the previous {self._t_last:.1f} s"
        return None

    def _predict(self, t: float) -> FloatArray:
        """filterpy's predict over the time since the last measurement; returns its ``Q``
        (``kf.F`` is the transition it used)."""
        dt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        F, Q = self._process.transition(dt)
        if self._bha_change is not None:
            F, Q = self._bha_reset(F, Q)
            self.bha_changes.append((t, self._bha_change))
            self._bha_change = None
        self.kf.F, self.kf.Q = F, Q
        self.kf.predict()
        self._open_var = np.diag(F) * self._open_var + np.diag(Q)
        return Q

    def _bha_reset(self, F: FloatArray, Q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The transition of a BHA change: soft iron back to its prior, hard iron opened."""
        F, Q = F.copy(), Q.copy()
        mag_bias = np.arange(3, 6)
        Q[mag_bias, mag_bias] += np.asarray(self.config.bha_hard_iron_sigma_nt) ** 2
        soft = np.arange(N_STATES, N_STATES + len(self.config.soft_iron_prior_ppm or ()))
        F[soft, soft] = 0.0
        Q[soft, soft] += self.config.prior()[soft] ** 2
        return F, Q

    def _learn_without(
        self, triad: TriadKind, inn: Innovation, Hj: FloatArray, R: FloatArray
    ) -> tuple[Status, str, Innovation, tuple[str, ...]]:
        """A station under a hold of one failed triad (:meth:`hold`): the update by the one
        measurement it does not enter. Returns the status, its reason, the innovation as
        recorded (all three measurements, the NIS of the one used) and the consider states."""
        k = [_KEPT_MEASUREMENT[triad]]
        H1, R1 = Hj[k], R[np.ix_(k, k)]
        used = innovation(self.P, H1, R1, inn.y[k])
        recorded = replace(inn, nis=used.nis)
        name = MEASUREMENT_NAMES[k[0]]
        gate = self._gates[1]
        if used.nis > gate:
            why = f"{name} alone (NIS {used.nis:.1f} > {gate:.2f}): {self._hold_reason}"
            return "rejected", why, recorded, ()
        held = np.zeros(self.model.n_states, dtype=bool)
        held[list(_TRIAD_STATES[triad])] = True
        if triad == "mag":
            held[N_STATES : N_STATES + len(self.config.soft_iron_prior_ppm or ())] = True
        consider = self._with_rates(held | (used.excitation < self.config.consider_fraction))
        inhibited = self._apply(used, H1, R1, consider=consider)
        return "accepted", f"{name} alone: {self._hold_reason}", recorded, inhibited

    def _guard(
        self, inn: Innovation, Hj: FloatArray, R: FloatArray, kind: str, around: bool = False
    ) -> tuple[Status, str, Innovation]:
        """Freeze, then the NIS gate (a frozen reading is not gated), then lock-out recovery.

        Returns the status, its reason and the innovation to update with (recomputed with the
        scaled ``P`` when the gate reopens). Rejections are counted per kind of measurement:
        circles that pass say nothing about stations that do not. ``around``: the measurement
        is learnt around a hold (:meth:`hold`), not frozen by it.
        """
        if self._freeze_left > 0:
            return "frozen", f"learning frozen: {self._freeze_reason}", inn
        if self._hold_reason is not None and not around:
            return "frozen", f"learning held: {self._hold_reason}", inn
        dof = inn.y.size
        gate = self._gates[dof]
        streak = self._gate_streak.get(kind, 0)
        if inn.nis <= gate:
            self._gate_streak[kind] = 0
            return "accepted", "", inn
        if streak >= self.config.reopen_after_rejections:
            scale = _covariance_scale(self.P, Hj, R, inn.y, float(dof))
            self.kf.P = self.P * scale
            self._gate_streak[kind] = 0
            return (
                "accepted",
                f"gate reopened after {streak} consecutive rejections (NIS {inn.nis:.1f}): "
                f"P scaled by {scale:.3g}",
                innovation(self.P, Hj, R, inn.y),
            )
        self._gate_streak[kind] = streak + 1
        units: tuple[str, ...] = ("mG", "nT", "deg") if dof == N_MEASUREMENTS else ("nT", "nT")
        if kind == "second shot":
            units = SECOND_SHOT_UNITS
        off = ", ".join(f"{v:+.3g} {u}" for v, u in zip(inn.y, units, strict=True))
        return (
            "rejected",
            f"NIS {inn.nis:.1f} > {gate:.2f} (chi-square {dof} dof, "
            f"{100 * self.config.gate_confidence:g} %): off by {off}",
            inn,
        )

    def _apply(
        self,
        inn: Innovation,
        Hj: FloatArray,
        R: FloatArray,
        consider: NDArray[np.bool_] | None = None,
    ) -> tuple[str, ...]:
        """Schmidt/Joseph update of the filterpy state; returns the consider states.

        Without ``consider`` given, they are the states this measurement barely excites, and
        they are remembered as the states the geometry currently holds.
        """
        if consider is None:
            consider = self._with_rates(inn.excitation < self.config.consider_fraction)
            self._held = consider
        x_post, P_post, K = schmidt_joseph_update(self.x, self.P, Hj, R, inn.y, consider)
        self._gain = StationUpdate(self.P, Hj, K, inn.y, inn.S)  # for a shot after this one
        P_post, repaired = ensure_positive_definite(P_post)
        self.repairs += int(repaired)
        kf = self.kf
        kf.x, kf.P, kf.K, kf.R, kf.y, kf.S = x_post, P_post, K, R, inn.y, inn.S
        kf.SI = np.linalg.inv(inn.S)
        kf.x_post, kf.P_post = kf.x.copy(), kf.P.copy()
        reported = self.model.names[: self._n]
        return tuple(n for n, c in zip(reported, consider[: self._n], strict=True) if c)

    # --- the whole run ----------------------------------------------------------------------
    def smooth(self) -> list[TrackedSurvey]:
        """Every station again, corrected with the RTS-smoothed state (uses every station).

        Stations that never entered the filter (unreadable, out of order) are returned as they
        were. The tracker itself is left as it was: streaming may go on afterwards.
        """
        if not self._steps:
            return self.history
        xs = np.array([s.x for s in self._steps])
        Ps = np.array([s.P for s in self._steps])
        n = self.model.n_states
        Fs = np.array([s.F for s in self._steps[1:]] + [np.eye(n)])
        Qs = np.array([s.Q for s in self._steps[1:]] + [np.zeros((n, n))])
        cut_at = [next((k for k, s in enumerate(self._steps) if s.t_s > t), 0) for t in self._cuts]
        starts = sorted({r.first for r in self._restarts.values()} | set(cut_at))
        x_s, P_s = rts_smooth_segments(xs, Ps, Fs, Qs, starts)
        by_index = {}
        for k, step in enumerate(self._steps):
            if step.record is not None and step.terms is not None:
                rec = step.record
                by_index[rec.index] = self._resurvey(rec, step.terms, x_s[k], P_s[k])
        return [by_index.get(r.index, r) for r in self._history]

    # --- helpers ----------------------------------------------------------------------------
    def _record(
        self,
        index: int,
        station: StationReading,
        terms: StationTerms,
        status: Status,
        reason: str,
        inn: Innovation | None,
        inhibited: tuple[str, ...],
    ) -> TrackedSurvey:
        y = np.full(N_MEASUREMENTS, np.nan) if inn is None else inn.y
        S = np.full((N_MEASUREMENTS, N_MEASUREMENTS), np.nan) if inn is None else inn.S
        nis = math.nan if inn is None else inn.nis
        n = self._n
        x, P = self.x[:n].copy(), self.P[:n, :n].copy()
        return TrackedSurvey(
            index=index,
            station=station,
            time_s=station.t_mid_s,
            corrected=self._solution(terms, x),
            x=x,
            sigma=np.sqrt(np.diag(P)),
            P=P,
            status=status,
            reason=reason,
            nis=nis,
            y=np.asarray(y, dtype=np.float64).copy(),
            y_sigma=np.sqrt(np.diag(np.asarray(S, dtype=np.float64))),
            inhibited=inhibited,
            observed=self._observed(P),
        )

    def _rotation_record(
        self,
        index: int,
        reading: RotationReading,
        status: Status,
        reason: str,
        inn: Innovation | None,
    ) -> TrackedRotation:
        return TrackedRotation(
            index=index,
            reading=reading,
            time_s=reading.t_mid_s,
            status=status,
            reason=reason,
            nis=math.nan if inn is None else inn.nis,
            y=np.full(2, np.nan) if inn is None else inn.y.copy(),
            y_sigma=np.full(2, np.nan) if inn is None else np.sqrt(np.diag(inn.S)),
            x=self.x[: self._n].copy(),
            sigma=np.sqrt(np.diag(self.P))[: self._n],
        )

    def _resurvey(
        self,
        rec: TrackedSurvey,
        terms: StationTerms,
        x: FloatArray,
        P: FloatArray,
        smoothed: bool = True,
    ) -> TrackedSurvey:
        n = self._n
        x, P = x[:n], P[:n, :n]
        return replace(
            rec,
            corrected=self._solution(terms, x),
            x=x,
            sigma=np.sqrt(np.diag(P)),
            P=P,
            smoothed=smoothed,
        )

    def _solution(self, terms: StationTerms, x: FloatArray) -> Surveys:
        """The station's solution through the sensor model with the deviations ``x``."""
        if not self._surveys:
            return NO_SURVEYS
        return self.model.surveys(terms, x[None, :], self.config.min_inc_deg)

    def _with_rates(self, consider: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """``consider`` with each drift rate held where its state is: no measurement sees a
        rate, and one left free would wander on the correlations its state is held from."""
        out = np.array(consider, dtype=bool)
        if self._process.n_rates:
            out[self._n :] = out[:N_STATES]
        return out

    def _observed(self, P: FloatArray) -> tuple[str, ...]:
        ratio = np.diag(P) / self._open_var[: P.shape[0]]
        limit = self.config.observed_fraction
        names = self.model.names[: ratio.size]
        return tuple(n for n, r in zip(names, ratio, strict=True) if r < limit)


@functools.cache
def _gate(confidence: float, dof: int) -> float:
    """The NIS gate: the chi-square quantile of ``dof`` degrees of freedom at ``confidence``
    (scipy's quantile costs about 0.1 ms, and the doctor starts a dozen trackers a judgement)."""
    # scipy.stats takes a second to import: paid by the run that tracks (as filterpy)
    from scipy.stats import chi2  # noqa: PLC0415

    return float(chi2.ppf(confidence, dof))


def _covariance_scale(
    P: FloatArray, Hj: FloatArray, R: FloatArray, y: FloatArray, target: float
) -> float:
    """The factor ``a >= 1`` with ``y^T (a H P H^T + R)^-1 y = target``."""
    HPH = Hj @ P @ Hj.T

    # scipy.optimize takes half a second to import: paid only when a gate streak is rescued
    from scipy.optimize import brentq  # noqa: PLC0415

    def excess(log_a: float) -> float:
        return float(y @ np.linalg.solve(math.exp(log_a) * HPH + R, y)) - target

    if excess(0.0) <= 0.0:
        return 1.0
    hi = 1.0
    while excess(hi) > 0.0 and hi < 60.0:
        hi *= 2.0
    return math.exp(brentq(excess, 0.0, hi)) if excess(hi) <= 0.0 else math.exp(hi)


def _v_std(station: StationReading) -> FloatArray:
    return np.full(6, np.nan) if station.v_std is None else station.v_std


def _reading_problem(station: StationReading) -> str | None:
    bad = [s for s, v in zip(ALL_SENSORS, station.v, strict=True) if not math.isfinite(v)]
    if bad:
        return f"no usable reading from {', '.join(bad)}"
    if not math.isfinite(station.temp_c):
        return "no usable temperature"
    return None


def observed_mask(record: TrackedSurvey) -> NDArray[np.bool_]:
    """``record.observed`` as a boolean mask over the record's states."""
    return np.array([n in record.observed for n in state_names(record.x.size)])


__all__ = [
    "BHA_HARD_IRON_SIGMA_NT",
    "DRIFT_RATE_TAU_S",
    "ISCWSA_PRIOR_SIGMA",
    "MEASUREMENT_NAMES",
    "REFERENCE_OFFSET_SIGMA",
    "STATE_NAMES",
    "STEEL_BHA_SOFT_IRON_PPM",
    "TRACKED_COLUMNS",
    "Checkpoint",
    "DriftTracker",
    "ReferenceSigma",
    "Restart",
    "TrackedRotation",
    "TrackedSecondShot",
    "TrackedSurvey",
    "TrackerConfig",
    "observed_mask",
    "tracked_columns",
]


def _with_rate_prior(P: FloatArray, rate_sigma: FloatArray, n: int) -> FloatArray:
    """A ``P`` given over the reported states (a record's, the doctor's fresh trackers) of a
    filter of ``n`` states, the drift rates appended from their stationary prior, apart from
    the rest; any other ``P`` as given (the caller checks its shape)."""
    k = rate_sigma.size
    if not k or P.shape != (n - k, n - k):
        return P
    out = np.pad(P, ((0, k), (0, k)))
    out[n - k :, n - k :] = np.diag(rate_sigma**2)
    return out


def _padded(v: FloatArray, n: int) -> FloatArray:
    """``v`` over the first states, zeros for the optional states after them."""
    if v.ndim == 1 and N_STATES <= v.size < n:
        return np.concatenate([v, np.zeros(n - v.size)])
    return v
