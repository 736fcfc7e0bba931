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
from dataclasses import dataclass, replace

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
    SHORT_WORDS,
    DoctorConfig,
    Episode,
    SensorJudgement,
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


def judge_episode(
    members: tuple[Impact, ...],
    t0: float,
    before_idx: NDArray[np.intp],
    after_idx: NDArray[np.intp],
    verdicts: dict[str, ChannelVerdict],
    ch: StationChannels,
    cal: Calibration,
    ref: Reference,
    v: FloatArray,
    temp: FloatArray,
    t_mid: FloatArray,
    fixed: Sequence[Correction],
    failed_before: set[str],
    extra: Sequence[EvidenceBlock],
    rotation: tuple[tuple[Stretch, ...], tuple[Stretch, ...]],
    cfg: DoctorConfig,
    baseline: FloatArray | None = None,
) -> Episode:
    """Judge every sensor across one impact at ``t0``.

    ``before_idx``/``after_idx`` index the station arrays ``v``, ``temp``, ``t_mid``;
    ``verdicts`` are the channel checks; ``fixed`` the changes found at earlier impacts and
    ``failed_before`` the sensors already failed; ``extra`` more evidence blocks (drift
    filter); ``rotation`` the rotating stretches (before, after) nearest the impact;
    ``baseline`` ``(K, 3)`` residuals to subtract first (the drift tracker's, see
    :func:`estimators.doctor.drift_evidence.tracked_baseline`), indexed like ``v``.
    """
    sensors: dict[str, SensorJudgement] = {}
    n_after = len(after_idx)
    when = f"the impact at {t0:.1f} s" if np.isfinite(t0) else "the start of the recording"
    # 1. channel-level faults
    pinned = {s for s, c in verdicts.items() if c.fault in ("stuck", "dead", "saturated")}
    broken = pinned | failed_before
    extra = [b.without(broken) if isinstance(b, CoefficientJumps) else b for b in extra]
    # 2. station residuals on the triads that still hold together
    usable: dict[TriadKind, bool] = {k: not (set(SENSORS[k]) & broken) for k in ("accel", "mag")}
    use = np.array([usable["accel"], usable["mag"], usable["accel"] and usable["mag"]])
    idx = np.concatenate([before_idx, after_idx[: cfg.max_after]])
    base = None if baseline is None else baseline[idx]
    ranking: Ranking | None = None
    found: list[Correction] = []
    residual_text: dict[str, str] = {}
    residual_fault: dict[str, _Finding] = {}
    ok_conf: dict[str, float] = {}
    if n_after and use.any():
        block_all = StationBlock(
            cal, ref, v[idx], temp[idx], t_mid[idx], np.ones((len(idx), 3)),
            np.array(cfg.offset_sigma), use, baseline=base, fixed=tuple(fixed),
        )  # fmt: skip
        local_before = np.arange(len(before_idx))
        sub = StationChannels(
            ch.t_mid_s[idx], ch.n[idx], ch.mean_v[idx], ch.noise_v[idx], ch.ptp_v[idx],
            ch.lf_ratio[idx], ch.psd_freq_hz, ch.psd[idx],
        )  # fmt: skip
        sigma = residual_sigma(block_all, t0, local_before, sub, cal, ref, cfg)
        # with stations before, a change is judged against the error the tool already had
        common = cfg.bias_sigma if len(before_idx) else None
        block = StationBlock(
            cal, ref, v[idx], temp[idx], t_mid[idx], sigma, np.array(cfg.offset_sigma), use,
            common, base, fixed=tuple(fixed),
        )  # fmt: skip
        candidates = [s for s in ALL_SENSORS if usable[triad_of(s)] and s not in broken]
        quiet_xy = all(verdicts[s].fault is None for s in ("X", "Y"))
        if usable["mag"] and quiet_xy and rotation[1] and np.isfinite(t0):
            field_nt = float(ref.field_nt or 50000.0)
            extra = [
                RotationBlock(
                    cal, field_nt, rotation[0], rotation[1],
                    np.array(cfg.rotation_sigma) / [field_nt, field_nt, 1, 1],
                    np.array(cfg.rotation_prior) / [field_nt, field_nt, 1, 1],
                    tuple(fixed), cfg.drift_mag_nt_rt_s / field_nt, t0,
                ),
                *extra,
            ]  # fmt: skip
        blocks: list[EvidenceBlock] = [block, *extra]
        ranking = rank_hypotheses(blocks, t0, candidates)
        p_fits = ranking.posterior()[1]
        for pass_no in range(2):
            best = ranking.best if pass_no == 0 else None
            ranked = ranking
            if pass_no == 1:
                if not found:
                    break
                # a second change in the other triad, with the first one held
                other = "mag" if found[0].kind == "accel" else "accel"
                cands2 = [s for s in candidates if triad_of(s) == other]
                if not cands2:
                    break
                block2 = StationBlock(
                    cal, ref, v[idx], temp[idx], t_mid[idx], sigma,
                    np.array(cfg.offset_sigma), use, common, base, fixed=(*fixed, *found),
                )  # fmt: skip
                extra2 = [
                    replace(b, fixed=(*fixed, *found)) if isinstance(b, RotationBlock) else b
                    for b in extra
                ]
                ranked = rank_hypotheses([block2, *extra2], t0, cands2)
                best = ranked.best
                null_chi2 = ranked.null.chi2
            else:
                null_chi2 = ranking.null.chi2
            if best is None or best.sensor is None:
                break
            ok, in_tol = _accepted(best, null_chi2, cfg, ref)
            if not ok:
                break
            corr = best.correction(t0)
            assert corr is not None
            found.append(corr)
            # the posterior of this (sensor, class) among all hypotheses of its ranking
            conf = float(ranked.posterior()[1][0])
            reduced = best.chi2 / max(best.n_obs - best.n_params, 1)
            unexplained = reduced > cfg.explained
            residual_fault[best.sensor] = _Finding(
                best, in_tol, 0.5 * conf if unexplained else conf, unexplained
            )
            residual_text[best.sensor] = _residual_evidence(
                best, ranked, block, len(before_idx), in_tol,
                unexplained, when,
            )  # fmt: skip
        # confidence that an unflagged sensor did not change materially
        for k, f in enumerate(ranking.fits):
            if f.sensor is None or f.fault is None:
                continue
            tol = tolerance(f.sensor, f.fault, cfg, ref) * cfg.materiality
            size = float(np.linalg.norm(f.params))
            spread = float(np.linalg.norm(f.sigma)) + 1e-30
            p_big = normal_cdf((size - tol) / spread)  # that the true size is over tol
            risk = float(p_fits[k]) * p_big
            ok_conf[f.sensor] = min(ok_conf.get(f.sensor, 1.0), 1.0 - risk)
    # 3. one judgement per sensor
    for s in ALL_SENSORS:
        cv = verdicts[s]
        if s in failed_before and cv.fault is None:
            sensors[s] = SensorJudgement(
                s, "ok", None, 0.5, "failed at an earlier impact; " + cv.evidence, None, t0,
                "failed earlier",
            )  # fmt: skip
            continue
        if cv.fault is not None and cv.fault != "noisy":
            sensors[s] = SensorJudgement(
                s, "failed", cv.fault, cv.confidence, cv.evidence, None, t0, cv.summary
            )
            continue
        if cv.fault == "noisy":
            status: Status = _noise_status(s, cv, ch, after_idx, rails(cal)[1], cfg, ref)
            extra_txt = f"; residuals also suggest {residual_text[s]}" if s in residual_text else ""
            usable_txt = "averages still good" if status == "degraded" else "too noisy to use"
            sensors[s] = SensorJudgement(
                s, status, "noisy", cv.confidence, cv.evidence + extra_txt, None, t0,
                f"{cv.summary}, station {usable_txt}",
            )  # fmt: skip
            continue
        if s in residual_fault:
            finding = residual_fault[s]
            fit, in_tol, conf, unexplained = (
                finding.fit,
                finding.in_tol,
                finding.confidence,
                finding.unexplained,
            )
            assert fit.fault is not None
            fault: FaultClass = "other" if unexplained else fit.fault
            tol = tolerance(s, fit.fault, cfg, ref)
            sigma_tol = float(np.linalg.norm(fit.sigma)) / tol
            status = (
                "failed"
                if unexplained or in_tol > cfg.gross or sigma_tol > cfg.well_determined
                else "degraded"
            )
            text = residual_text[s] + "; " + cv.evidence
            if status == "degraded":
                text += "; compensate with the fitted change (the drift tracker can follow it)"
            elif not unexplained:
                text += "; too large to trust the sensor after it"
            words = "unexplained change, closest" if unexplained else SHORT_WORDS[fit.fault]
            summary = f"{words} {size_text(s, fit.fault, fit.params, fit.sigma)}, {in_tol:.1f}x tol"
            sensors[s] = SensorJudgement(
                s, status, fault, conf, text, fit.correction(t0), t0, summary
            )
            continue
        if n_after == 0:
            sensors[s] = SensorJudgement(
                s, "ok", None, 0.0, cv.evidence, None, t0, "not judged: no station after"
            )
            continue
        if not usable[triad_of(s)]:
            why = ", ".join(sorted(set(SENSORS[triad_of(s)]) & broken))
            text = f"{cv.evidence}; residual check not possible while {why} is failed"
            sensors[s] = SensorJudgement(
                s, "ok", None, min(cv.confidence, 0.8), text, None, t0,
                f"{cv.summary}; residuals not checkable",
            )  # fmt: skip
            continue
        conf = min(cv.confidence, ok_conf.get(s, 0.99))
        text = f"no change at {when}: {_ok_residual_text(s, ranking, cfg, ref)}; {cv.evidence}"
        sensors[s] = SensorJudgement(
            s, "ok", None, conf, text, None, t0, f"no change, {cv.summary}"
        )
    return Episode(members, t0, before_idx, after_idx, sensors, verdicts, ranking, tuple(found))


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
