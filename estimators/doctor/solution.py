"""The solution a verdict puts in force after an impact: full, without a failed sensor, or with
the fitted changes corrected.

The doctor's judgement of each sensor (:class:`estimators.doctor.sensor_judgement.
SensorJudgement`) says how to survey on (cli.md): with one sensor *failed*, without it (the
missing component rebuilt from the magnitude and dip constraints,
:mod:`estimators.doctor.degraded_survey`); with a bias or scale change judged *degraded*, with
the fitted change corrected; with an axis tilt judged *degraded*, with the tilt corrected.
:class:`SolutionPlan` is that, from the impact on; :func:`solve`
surveys one station under it; :func:`restart_step` is the change in the drift tracker's state
units, for a tracker restarted around it (:meth:`estimators.drift.tracker.DriftTracker.restart`)
instead of learning the step as drift.

Two failed sensors leave nothing to rebuild from (the verdict is to pull the tool): the plan is
then the full solution, as is noise that station averaging beats. The drift tracker's states
cannot carry a tilt: :func:`solve` folds it into the tracker's calibration too, and the tracker
holds the tilted sensor's triad (:mod:`pipeline.runtime.stages.alerts`) rather than learn the
tilt as bias and scale drift.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, SENSORS, FloatArray, TriadKind, triad_of
from estimators.core.survey import Surveys, compute_surveys
from estimators.doctor.degraded_survey import degraded_surveys
from estimators.doctor.faults import (
    Correction,
    corrected_calibration,
    corrected_vectors,
    vectors_without_axis,
)
from estimators.doctor.sensor_judgement import SensorJudgement
from estimators.drift.model import BIAS_SCALE, SF_SCALE, STATE_NAMES

FULL = "full"
# the changes a restart of the drift tracker carries (its states are biases and scale factors)
RESTARTABLE = ("bias_jump", "scale_change")
# the changes a plan corrects: the restartable ones and a tilt, folded in whatever the tracker
CORRECTABLE = (*RESTARTABLE, "misalignment")


def correction_text(c: Correction) -> str:
    """``B +4.1 mg``, ``X -250 nT``, ``A +3.00 %``, ``A tilt +0.30/-0.02 deg`` (the two new
    terms of the sensor's row of ``m``): a fitted change as the solution names it."""
    if c.fault == "misalignment":
        return f"{c.sensor} tilt " + "/".join(f"{np.degrees(d):+.2f}" for d in c.params) + " deg"
    p = c.params[0]
    if c.fault == "scale_change":
        return f"{c.sensor} {100 * p:+.2f} %"
    if triad_of(c.sensor) == "accel":
        return f"{c.sensor} {1e3 * p:+.1f} mg"
    return f"{c.sensor} {p:+.0f} nT"


@dataclass(frozen=True)
class SolutionPlan:
    """How the stations after the impact at ``t_s`` are surveyed: without the one failed sensor
    (``without``) and with the fitted changes of the degraded ones corrected (``corrections``,
    bias and scale changes and tilts)."""

    t_s: float
    without: str | None = None
    corrections: tuple[Correction, ...] = ()
    # the failed sensor's fitted change, where its readings follow one the doctor will not
    # correct by (too large or too uncertain): so corrected, its reading still tells the sign
    # of the rebuilt component where the dip constraint cannot. Not compared: a fit refined
    # from one judgement to the next is the same plan, the stations since not surveyed again
    without_fit: Correction | None = field(default=None, compare=False)

    @property
    def label(self) -> str:
        """``full``, ``without X``, ``corrected B +4.1 mg``, or both joined by ``; ``."""
        parts = [f"without {self.without}"] if self.without else []
        parts += [f"corrected {correction_text(c)}" for c in self.corrections]
        return "; ".join(parts) or FULL

    @property
    def full(self) -> bool:
        return self.without is None and not self.corrections


def plan_of(sensors: Mapping[str, SensorJudgement], t_s: float) -> SolutionPlan:
    """The plan a judgement of every sensor puts in force after the impact at ``t_s``."""
    failed = [s for s in ALL_SENSORS if sensors[s].status == "failed"]
    corrections = tuple(
        j.correction
        for s in ALL_SENSORS
        if (j := sensors[s]).status == "degraded"
        and j.correction is not None
        and j.correction.fault in CORRECTABLE
    )
    if len(failed) != 1:
        return SolutionPlan(t_s, None, corrections)
    j = sensors[failed[0]]
    fit = j.correction if j.fault in CORRECTABLE else None
    return SolutionPlan(t_s, failed[0], corrections, fit)


def plan_at(plans: Mapping[float, SolutionPlan], t_s: float) -> SolutionPlan | None:
    """The plan in force at ``t_s``: that of the latest impact before it (None before any)."""
    before = [t for t in plans if t < t_s]
    return plans[max(before)] if before else None


@dataclass(frozen=True)
class Solved:
    """One station surveyed under a plan: the solution's ``label`` (``full`` where the plan
    could not be followed), the ``surveys`` (one station), and ``reason``, empty where the
    solution holds, else why it does not (the degraded survey's geometry, a missing reference)."""

    label: str
    surveys: Surveys
    reason: str = ""


def solve(
    plan: SolutionPlan,
    cal: Calibration,
    v: FloatArray,
    temp_c: float,
    t_s: float,
    ref: Reference,
    *,
    fold_corrections: bool,
    min_inc_deg: float = 0.0,
) -> Solved | None:
    """One station (mean volts ``v`` (6,), at ``temp_c`` and mid-time ``t_s``) under ``plan``
    with calibration ``cal``; None where the plan leaves the caller's solution as it is.

    ``fold_corrections``: apply the plan's corrections to ``cal`` (the bench calibration);
    False where ``cal`` already carries the bias and scale changes (a drift tracker restarted
    around them): a tilt is folded in all the same, the tracker having no state for it.
    """
    corrections = tuple(
        c for c in plan.corrections if fold_corrections or c.fault not in RESTARTABLE
    )
    if plan.without is None:
        if not corrections:
            return None
        fixed = corrected_calibration(cal, corrections)
        temp = np.array([temp_c])
        G = fixed.gravity(v[None, :3], temp)
        H = fixed.field(v[None, 3:], temp)
        return Solved(plan.label, compute_surveys(G, H, min_inc_deg))
    if not ref.has_field:
        G = corrected_vectors(cal, "accel", v[None, :3], np.array([temp_c]), np.array([t_s]))
        H = corrected_vectors(cal, "mag", v[None, 3:], np.array([temp_c]), np.array([t_s]))
        why = f"no field reference to survey without {plan.without}: the full solution"
        return Solved(FULL, compute_surveys(G, H, min_inc_deg), why)
    G, H, reason = _without(plan.without, cal, v, temp_c, t_s, corrections, ref, plan.without_fit)
    return Solved(plan.label, compute_surveys(G, H, min_inc_deg), reason)


def _without(
    sensor: str,
    cal: Calibration,
    v: FloatArray,
    temp_c: float,
    t_s: float,
    corrections: tuple[Correction, ...],
    ref: Reference,
    fit: Correction | None,
) -> tuple[FloatArray, FloatArray, str]:
    """G and H, ``(1, 3)``, with the failed sensor's axis reading rebuilt
    (:func:`estimators.doctor.degraded_survey.degraded_surveys`: ``V = V0 + u c``), and why the
    rebuilt solution does not hold at this station ("" where it does).

    With the failed sensor's ``fit``, the full solution with it corrected gives that axis'
    reading (``V`` projected on ``c``), the sign hint where the dip cannot tell the root: a
    coin's toss there had put a toolface reflected (251x the bench-only azimuth error, a 0.2
    deg tilt of A judged failed on seed 2)."""
    kind = triad_of(sensor)
    other: TriadKind = "mag" if kind == "accel" else "accel"
    axis = SENSORS[kind].index(sensor)
    cols, other_cols = (slice(0, 3), slice(3, 6)) if kind == "accel" else (slice(3, 6), slice(0, 3))
    temp, t = np.array([temp_c]), np.array([t_s])
    V0, c = vectors_without_axis(cal, kind, v[None, cols], temp, t, corrections, axis)
    W = corrected_vectors(cal, other, v[None, other_cols], temp, t, corrections)
    G0, H0 = (V0, W) if kind == "accel" else (W, V0)
    hint = None
    if fit is not None:
        V_fit = corrected_vectors(cal, kind, v[None, cols], temp, t, (*corrections, fit))
        hint = np.einsum("ij,ij->i", V_fit - V0, c) / np.einsum("ij,ij->i", c, c)
    d = degraded_surveys(G0, H0, sensor, ref, column=c, sign_hint=hint)
    u = (d.component - V0[:, axis]) / c[:, axis]
    V = V0 + u[:, None] * c
    G, H = (V, W) if kind == "accel" else (W, V)
    return G, H, d.reasons[0]


def restart_step(plan: SolutionPlan, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The plan's corrections as a step of the drift tracker's state (``x`` now, state units
    over ``STATE_NAMES``) and the variance of that step, for
    :meth:`estimators.drift.tracker.DriftTracker.restart`.

    A bias jump ``b`` (g or nT) moves ``b_<sensor>`` by ``b`` in state units; a scale change
    ``k`` (relative) multiplies ``1 + 1e-6 s`` by ``1 + k``, so ``s`` moves by
    ``k (1e6 + s)``. The variance is the fit's sigma carried the same way (the size itself
    where the fit gave none). A tilt is no step of these states: it is left out.
    """
    dx = np.zeros_like(x)
    var = np.zeros_like(x)
    for c in plan.corrections:
        if c.fault not in RESTARTABLE:
            continue
        j = ALL_SENSORS.index(c.sensor)
        if c.fault == "bias_jump":
            n = next(k for k, name in enumerate(STATE_NAMES) if name.startswith(f"b_{c.sensor}_"))
            per = 1.0 / BIAS_SCALE[j]
        else:
            n = STATE_NAMES.index(f"sf_{c.sensor}_ppm")
            per = 1.0 / SF_SCALE + x[n]
        dx[n] += c.params[0] * per
        sigma = c.sigma[0] if c.sigma else c.params[0]
        var[n] += (sigma * per) ** 2
    return dx, var
