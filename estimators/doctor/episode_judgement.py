"""The judgement across one impact: channel checks, then the best single-sensor change.

For the stations before and after an impact (see :mod:`estimators.doctor.diagnosis`), every sensor
gets a :class:`estimators.doctor.sensor_judgement.SensorJudgement`: a channel fault found by
:mod:`estimators.doctor.channel_checks` (pinned, dead, saturated, noisy) first; else the change the
station residuals (and the rotation circle, and any extra evidence such as a drift filter's
coefficient jumps) single out, when it is significant and material; else ok, with the
confidence that it did not change materially.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from estimators.core.calibration import Calibration
from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, SENSORS, FloatArray, TriadKind, triad_of
from estimators.doctor.channel_checks import ChannelVerdict
from estimators.doctor.channel_stats import StationChannels
from estimators.doctor.fault_fit import (
    CoefficientJumps,
    EvidenceBlock,
    HypothesisFit,
    Ranking,
    StationBlock,
    rank_hypotheses,
)
from estimators.doctor.faults import Correction, FaultClass, Status
from estimators.doctor.gaussian import normal_cdf
from estimators.doctor.impacts import Impact
from estimators.doctor.rotation_conic import RotationBlock, Stretch
from estimators.doctor.sensor_judgement import (
    CLASS_WORDS,
    SELF_REFERENCE,
    SHORT_WORDS,
    DoctorConfig,
    Episode,
    SensorJudgement,
    StationSet,
    rails,
    size_text,
    tolerance,
)


def residual_sigma(
    block: StationBlock,
    t0: float,
    before_idx: NDArray[np.intp],
    ch: StationChannels,
    cal: Calibration,
    ref: Reference,
    config: DoctorConfig,
) -> FloatArray:
    """Per-station sigma of each residual: drift/calibration scatter (the floor, or what the
    stations before showed) plus the averaged sensor noise of each station."""
    floor = np.array(config.residual_floor)
    scatter = np.zeros(3)
    if len(before_idx) >= 3:
        r = block.raw_residuals()[before_idx]
        scatter = np.nan_to_num(np.nanstd(r, axis=0))
    base = np.maximum(floor, scatter)
    a_sf = np.abs(cal.require("accel").sf[:, 0])
    m_sf = np.abs(cal.require("mag").sf[:, 0])
    n = np.maximum(ch.n, 1)[:, None]
    noise = np.nan_to_num(ch.noise_v)
    s_g = np.sqrt(((noise[:, :3] / a_sf) ** 2 / n).sum(axis=1))
    s_h = np.sqrt(((noise[:, 3:] / m_sf) ** 2 / n).sum(axis=1))
    field_nt = ref.field_nt or 50000.0
    s_dip = np.degrees(np.hypot(s_g / ref.gravity_g, s_h / field_nt))
    meas = np.column_stack([s_g, s_h, s_dip])
    # the common bias nuisance is the tool's error at the impact; stations away from it have
    # drifted from that by a random walk; with no impact, from the calibration the recording
    # starts with
    t_ref = t0 if np.isfinite(t0) or not len(block.t_s) else float(np.min(block.t_s))
    dt = np.abs(block.t_s - t_ref)
    d_g = config.drift_accel_g_rt_s * np.sqrt(dt)
    d_h = config.drift_mag_nt_rt_s * np.sqrt(dt)
    d_dip = np.degrees(np.hypot(d_g / ref.gravity_g, d_h / field_nt))
    drift = np.column_stack([d_g, d_h, d_dip])
    return np.asarray(np.sqrt(base[None, :] ** 2 + meas**2 + drift**2), dtype=np.float64)


def _accepted(
    fit: HypothesisFit, null_chi2: float, cfg: DoctorConfig, ref: Reference
) -> tuple[bool, float]:
    """Significant and material? Returns (accepted, size in tolerances)."""
    assert fit.sensor is not None
    assert fit.fault is not None
    tol = tolerance(fit.sensor, fit.fault, cfg, ref)
    size = float(np.linalg.norm(fit.params))
    try:
        z = float(np.sqrt(fit.params @ np.linalg.solve(fit.cov, fit.params)))
    except np.linalg.LinAlgError:
        z = 0.0
    gain = null_chi2 - fit.chi2
    ok = gain >= cfg.chi2_threshold and z >= cfg.min_z and size >= cfg.materiality * tol
    return ok, size / tol


@dataclass(frozen=True)
class EpisodeWindow:
    """One impact (or several with no station between them) and what is known across it.

    ``before_idx``/``after_idx`` index the :class:`StationSet` (``after_idx``: every station up
    to the next impact, for the channel checks; ``fit_after_idx``: the first ``max_after``
    station slots of them, a gap taking the slots of the stations it hid, for the residual fit:
    :mod:`estimators.doctor.gaps`); ``verdicts`` are the channel checks; ``evidence`` more
    evidence blocks (drift filter) measured across this impact;
    ``rotation`` the rotating stretches (before, after) nearest it.
    """

    members: tuple[Impact, ...]
    t0: float
    before_idx: NDArray[np.intp]
    after_idx: NDArray[np.intp]
    fit_after_idx: NDArray[np.intp]
    verdicts: dict[str, ChannelVerdict]
    evidence: Sequence[EvidenceBlock] = ()
    rotation: tuple[tuple[Stretch, ...], tuple[Stretch, ...]] = ((), ())

    @property
    def when(self) -> str:
        return (
            f"the impact at {self.t0:.1f} s"
            if np.isfinite(self.t0)
            else "the start of the recording"
        )


@dataclass(frozen=True)
class EarlierFindings:
    """What earlier impacts left: the changes found (held fixed) and the sensors failed."""

    fixed: Sequence[Correction] = ()
    failed: frozenset[str] = frozenset()


@dataclass(frozen=True)
class _ResidualCheck:
    """The station-residual check of one impact: the stations it uses (those before, then at
    most ``max_after`` after), the residuals that count, and every block built from them."""

    cal: Calibration
    ref: Reference
    stations: StationSet  # the stations used, in the check's own order
    n_before: int
    broken: frozenset[str]  # pinned, dead or saturated now, or failed at an earlier impact
    use: NDArray[np.bool_]  # G_L, H_L, dip: a failed triad leaves its own and the dip out
    usable: dict[TriadKind, bool]
    offset_sigma: FloatArray

    def block(
        self,
        sigma: FloatArray,
        fixed: Sequence[Correction],
        common: tuple[float, float] | None = None,
    ) -> StationBlock:
        st = self.stations
        return StationBlock(
            self.cal, self.ref, st.v, st.temp_c, st.t_mid_s, sigma, self.offset_sigma, self.use,
            common, st.baseline, fixed=tuple(fixed),
        )  # fmt: skip


@dataclass
class _ResidualFindings:
    """What the residual check found: the ranking, the changes accepted (at most one per
    triad) with their evidence, and the confidence that each other sensor did not change."""

    ranking: Ranking | None = None
    found: list[Correction] = field(default_factory=list)
    faults: dict[str, _Finding] = field(default_factory=dict)
    texts: dict[str, str] = field(default_factory=dict)
    ok_confidence: dict[str, float] = field(default_factory=dict)


def judge_episode(
    window: EpisodeWindow,
    stations: StationSet,
    cal: Calibration,
    ref: Reference,
    earlier: EarlierFindings,
    cfg: DoctorConfig,
) -> Episode:
    """Judge every sensor across one impact at ``window.t0``.

    Without a field reference (``ref`` is the diagnosis' own, :data:`SELF_REFERENCE`) and with
    no station before the change, the station residuals are not judged: every sensor the
    channel checks do not fault is ``ok`` with ``inconclusive="no reference"``. The maths: with
    no station before, a change is the readings' distance from the references (the fit has no
    common-bias nuisance to compare before with after); the total field and dip would be the
    median of the very stations judged, which absorbs any change of the magnetometers and
    leaves only their scatter; and the accelerometers' G_L would be judged against the default
    1 g (local gravity differs from it by up to 2.7 mg, most of the 3 mg tolerance) with the
    drift of the whole run in it, which the drift tracker, needing the field reference, did not
    follow. What the residuals would say is then drift and reference error as much as damage:
    inconclusive, never degraded or failed.

    ``stations`` are every station of the diagnosis (``baseline``: the drift tracker's
    residuals to subtract first, see
    :func:`estimators.doctor.drift_evidence.tracked_baseline`); ``earlier`` the changes found at
    earlier impacts and the sensors already failed.
    """
    # 1. channel-level faults
    pinned = {s for s, c in window.verdicts.items() if c.fault in ("stuck", "dead", "saturated")}
    # 2. station residuals on the triads that still hold together
    check = _residual_check(window, stations, cal, ref, frozenset(pinned | earlier.failed), cfg)
    # with no station before the change the residuals are judged against the references
    # themselves; a reference the diagnosis made of the same stations cannot judge them
    inconclusive = ref.source == SELF_REFERENCE and check.n_before == 0
    findings = _ResidualFindings()
    if len(window.after_idx) and check.use.any() and not inconclusive:
        findings = _find_changes(window, check, earlier.fixed, cfg)
    # 3. one judgement per sensor
    sensors = {
        s: _judge_sensor(s, window, stations.channels, check, findings, earlier, cfg, inconclusive)
        for s in ALL_SENSORS
    }
    return Episode(
        window.members, window.t0, window.before_idx, window.after_idx, sensors,
        window.verdicts, findings.ranking, tuple(findings.found),
    )  # fmt: skip


def _residual_check(
    window: EpisodeWindow,
    stations: StationSet,
    cal: Calibration,
    ref: Reference,
    broken: frozenset[str],
    cfg: DoctorConfig,
) -> _ResidualCheck:
    usable: dict[TriadKind, bool] = {k: not (set(SENSORS[k]) & broken) for k in ("accel", "mag")}
    use = np.array([usable["accel"], usable["mag"], usable["accel"] and usable["mag"]])
    idx = np.concatenate([window.before_idx, window.fit_after_idx])
    return _ResidualCheck(
        cal, ref, stations.select(idx), len(window.before_idx), broken, use, usable,
        np.array(cfg.offset_sigma),
    )  # fmt: skip


def _find_changes(
    window: EpisodeWindow, check: _ResidualCheck, fixed: Sequence[Correction], cfg: DoctorConfig
) -> _ResidualFindings:
    """The best single-sensor change, then a second one in the other triad with the first
    held, each taken when significant and material."""
    t0, ref, st = window.t0, check.ref, check.stations
    block_all = check.block(np.ones((len(st.t_mid_s), 3)), fixed)
    local_before = np.arange(check.n_before)
    sigma = residual_sigma(block_all, t0, local_before, st.channels, check.cal, ref, cfg)
    # with stations before, a change is judged against the error the tool already had
    common = cfg.bias_sigma if check.n_before else None
    block = check.block(sigma, fixed, common)
    candidates = [s for s in ALL_SENSORS if check.usable[triad_of(s)] and s not in check.broken]
    extra = _extra_evidence(window, check, fixed, cfg)
    ranking = rank_hypotheses([block, *extra], t0, candidates)
    out = _ResidualFindings(ranking)
    if _take_best(ranking, block, window, check, cfg, out):
        # a second change in the other triad, with the first one held
        other = "mag" if out.found[0].kind == "accel" else "accel"
        cands2 = [s for s in candidates if triad_of(s) == other]
        if cands2:
            held = (*fixed, *out.found)
            # the jumps the first change made at this impact are not the second's to explain
            extra2 = [
                replace(b, fixed=held)
                if isinstance(b, RotationBlock)
                else replace(b, fixed=tuple(out.found))
                if isinstance(b, CoefficientJumps)
                else b
                for b in extra
            ]
            ranked = rank_hypotheses([check.block(sigma, held, common), *extra2], t0, cands2)
            _take_best(ranked, block, window, check, cfg, out)
    out.ok_confidence = _ok_confidences(ranking, cfg, ref)
    return out


def _extra_evidence(
    window: EpisodeWindow, check: _ResidualCheck, fixed: Sequence[Correction], cfg: DoctorConfig
) -> list[EvidenceBlock]:
    """The window's evidence blocks without the broken sensors' coefficients, and the rotating
    stretches either side as a block on X and Y where the magnetometers allow."""
    extra: list[EvidenceBlock] = [
        b.without(check.broken) if isinstance(b, CoefficientJumps) else b for b in window.evidence
    ]
    before, after = window.rotation
    quiet_xy = all(window.verdicts[s].fault is None for s in ("X", "Y"))
    if check.usable["mag"] and quiet_xy and after and np.isfinite(window.t0):
        field_nt = float(check.ref.field_nt or 50000.0)
        per_field = np.array([field_nt, field_nt, 1, 1])
        rotation = RotationBlock(
            check.cal, field_nt, before, after,
            np.array(cfg.rotation_sigma) / per_field, np.array(cfg.rotation_prior) / per_field,
            tuple(fixed), cfg.drift_mag_nt_rt_s / field_nt, window.t0,
        )  # fmt: skip
        extra = [rotation, *extra]
    return extra


def _take_best(
    ranked: Ranking,
    block: StationBlock,
    window: EpisodeWindow,
    check: _ResidualCheck,
    cfg: DoctorConfig,
    out: _ResidualFindings,
) -> bool:
    """Take the best fit of ``ranked`` into ``out`` if it is significant and material (against
    the ranking's own no-change fit); ``block`` is the evidence its words describe."""
    best = ranked.best
    if best is None or best.sensor is None:
        return False
    ok, in_tol = _accepted(best, ranked.null.chi2, cfg, check.ref)
    if not ok:
        return False
    corr = best.correction(window.t0)
    assert corr is not None
    out.found.append(corr)
    # the posterior of this (sensor, class) among all hypotheses of its ranking
    conf = float(ranked.posterior()[1][0])
    reduced = best.chi2 / max(best.n_obs - best.n_params, 1)
    unexplained = reduced > cfg.explained
    out.faults[best.sensor] = _Finding(
        best, in_tol, 0.5 * conf if unexplained else conf, unexplained
    )
    out.texts[best.sensor] = _residual_evidence(
        best, ranked, block, check.n_before, in_tol, unexplained, window.when
    )
    return True


def _ok_confidences(ranking: Ranking, cfg: DoctorConfig, ref: Reference) -> dict[str, float]:
    """The confidence that a sensor did not change materially: one minus the largest risk, over
    its hypotheses, that the hypothesis holds and its change is over the materiality."""
    p_fits = ranking.posterior()[1]
    out: dict[str, float] = {}
    for k, f in enumerate(ranking.fits):
        if f.sensor is None or f.fault is None:
            continue
        tol = tolerance(f.sensor, f.fault, cfg, ref) * cfg.materiality
        size = float(np.linalg.norm(f.params))
        spread = float(np.linalg.norm(f.sigma)) + 1e-30
        p_big = normal_cdf((size - tol) / spread)  # that the true size is over tol
        risk = float(p_fits[k]) * p_big
        out[f.sensor] = min(out.get(f.sensor, 1.0), 1.0 - risk)
    return out


def _judge_sensor(
    s: str,
    window: EpisodeWindow,
    ch: StationChannels,
    check: _ResidualCheck,
    findings: _ResidualFindings,
    earlier: EarlierFindings,
    cfg: DoctorConfig,
    inconclusive: bool,
) -> SensorJudgement:
    """One sensor's judgement: a channel fault first, then a residual change, else ok
    (``inconclusive``: the residuals could not be judged, see :func:`judge_episode`)."""
    cv, t0, ref = window.verdicts[s], window.t0, check.ref
    if s in earlier.failed and cv.fault is None:
        return SensorJudgement(
            s, "ok", None, 0.5, "failed at an earlier impact; " + cv.evidence, None, t0,
            "failed earlier",
        )  # fmt: skip
    if cv.fault is not None and cv.fault != "noisy":
        return SensorJudgement(
            s, "failed", cv.fault, cv.confidence, cv.evidence, None, t0, cv.summary
        )
    if cv.fault == "noisy":
        status: Status = _noise_status(s, cv, ch, window.after_idx, rails(check.cal)[1], cfg, ref)
        also = findings.texts.get(s)
        extra_txt = f"; residuals also suggest {also}" if also is not None else ""
        usable_txt = "averages still good" if status == "degraded" else "too noisy to use"
        return SensorJudgement(
            s, status, "noisy", cv.confidence, cv.evidence + extra_txt, None, t0,
            f"{cv.summary}, station {usable_txt}",
        )  # fmt: skip
    if s in findings.faults:
        return _changed(s, findings.faults[s], findings.texts[s], cv, t0, cfg, ref)
    if len(window.after_idx) == 0:
        return SensorJudgement(
            s, "ok", None, 0.0, cv.evidence, None, t0, "not judged: no station after"
        )
    if not check.usable[triad_of(s)]:
        why = ", ".join(sorted(set(SENSORS[triad_of(s)]) & check.broken))
        text = f"{cv.evidence}; residual check not possible while {why} is failed"
        return SensorJudgement(
            s, "ok", None, min(cv.confidence, 0.8), text, None, t0,
            f"{cv.summary}; residuals not checkable",
        )  # fmt: skip
    if inconclusive:
        text = (
            f"inconclusive: no reference: with no station before {window.when}, the station "
            "residuals are judged against the field references only (--site and --date, or "
            f"--ref-field and --ref-dip); {cv.evidence}"
        )
        return SensorJudgement(
            s, "ok", None, 0.0, text, None, t0, f"no reference; {cv.summary}",
            inconclusive="no reference",
        )  # fmt: skip
    conf = min(cv.confidence, findings.ok_confidence.get(s, 0.99))
    residual = _ok_residual_text(s, findings.ranking, cfg, ref)
    text = f"no change at {window.when}: {residual}; {cv.evidence}"
    return SensorJudgement(s, "ok", None, conf, text, None, t0, f"no change, {cv.summary}")


def _changed(
    s: str,
    finding: _Finding,
    residual_text: str,
    cv: ChannelVerdict,
    t0: float,
    cfg: DoctorConfig,
    ref: Reference,
) -> SensorJudgement:
    """A sensor the residuals single out: degraded (compensate) or failed (too large, too
    uncertain, or a change no single-sensor hypothesis explains)."""
    fit, in_tol, unexplained = finding.fit, finding.in_tol, finding.unexplained
    assert fit.fault is not None
    fault: FaultClass = "other" if unexplained else fit.fault
    tol = tolerance(s, fit.fault, cfg, ref)
    sigma_tol = float(np.linalg.norm(fit.sigma)) / tol
    accel_tilt = fit.fault == "misalignment" and triad_of(s) == "accel"
    determined = cfg.well_determined_accel_tilt if accel_tilt else cfg.well_determined
    status: Status = (
        "failed" if unexplained or in_tol > cfg.gross or sigma_tol > determined else "degraded"
    )
    text = residual_text + "; " + cv.evidence
    if status == "degraded":
        text += "; compensate with the fitted change (the drift tracker can follow it)"
    elif not unexplained:
        text += "; too large to trust the sensor after it"
    words = "unexplained change, closest" if unexplained else SHORT_WORDS[fit.fault]
    summary = f"{words} {size_text(s, fit.fault, fit.params, fit.sigma)}, {in_tol:.1f}x tol"
    return SensorJudgement(
        s, status, fault, finding.confidence, text, fit.correction(t0), t0, summary
    )


@dataclass(frozen=True)
class _Finding:
    fit: HypothesisFit
    in_tol: float
    confidence: float
    unexplained: bool


def _noise_status(
    sensor: str,
    cv: ChannelVerdict,
    ch: StationChannels,
    after_idx: NDArray[np.intp],
    sf: FloatArray,
    cfg: DoctorConfig,
    ref: Reference,
) -> Status:
    """Noise that averaging at a station still beats is degraded; beyond that, failed."""
    j = ALL_SENSORS.index(sensor)
    per_v = 1.0 / abs(float(sf[j]))
    n = float(np.median(ch.n[after_idx])) if len(after_idx) else 1.0
    per_sample = cv.noise_after_v * per_v
    averaged = per_sample / np.sqrt(max(n, 1.0))
    tol = tolerance(sensor, "bias_jump", cfg, ref)
    quiet_enough = averaged <= 0.2 * tol and per_sample <= 20 * tol
    return "degraded" if quiet_enough and not cv.overflow else "failed"


def _residual_evidence(
    fit: HypothesisFit,
    ranking: Ranking | None,
    block: StationBlock,
    n_before: int,
    in_tol: float,
    unexplained: bool,
    when: str,
) -> str:
    assert fit.sensor is not None
    assert fit.fault is not None
    r = block.raw_residuals()
    pre = r[:n_before]
    post = r[n_before:]
    base = np.nanmean(pre, axis=0) if n_before else np.zeros(3)
    jump = np.nanmax(np.abs(post - base), axis=0)
    parts = []
    if block.use[0]:
        parts.append(f"G_L by up to {jump[0] * 1e3:.1f} mg")
    if block.use[1]:
        parts.append(f"H_L by up to {jump[1]:.0f} nT")
    if block.use[2]:
        parts.append(f"dip by up to {jump[2]:.2f} deg")
    moved = ", ".join(parts)
    what = f"{CLASS_WORDS[fit.fault]} of {size_text(fit.sensor, fit.fault, fit.params, fit.sigma)}"
    n_post = len(post)
    text = (
        f"after {when} the station residuals ({moved} at {n_post} station"
        f"{'s' if n_post != 1 else ''}) follow {what} on {fit.sensor}, "
        f"{in_tol:.1f}x its QC tolerance"
    )
    if unexplained:
        text = (
            f"after {when} the station residuals changed ({moved}) in a way no single "
            f"bias, scale or tilt of one sensor explains; closest: {what} on {fit.sensor}"
        )
    elif ranking is not None and len(ranking.fits) > 1:
        second = ranking.fits[1]
        gap = float(ranking.scores[1] - ranking.scores[0])
        text += (
            f"; next best {CLASS_WORDS[str(second.fault)]} on {second.sensor} "
            f"(chi-square worse by {gap:.0f})"
        )
    return text


def _ok_residual_text(
    sensor: str, ranking: Ranking | None, cfg: DoctorConfig, ref: Reference
) -> str:
    if ranking is None:
        return "residuals not checked"
    mine = [f for f in ranking.fits if f.sensor == sensor and f.fault == "bias_jump"]
    if not mine:
        return "residuals not checked"
    f = mine[0]
    assert f.fault is not None
    return f"best-fitting bias shift {size_text(sensor, f.fault, f.params, f.sigma)}, not material"
