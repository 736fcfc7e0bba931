"""Surveying on with one failed sensor: the missing component from two constraints.

With one failed component ``i`` of a vector ``V`` (G or H) and the other triad ``W`` healthy, two
equations hold at a static station:

.. math::

    V_i^2 = R^2 - \\sum_{j \\ne i} V_j^2 \\qquad \\text{(magnitude: } R = g
    \\text{ or the reference total field } F)

    V_i W_i = g F \\sin(dip) - \\sum_{j \\ne i} V_j W_j \\qquad \\text{(dip: } G \\cdot H
    = g F \\sin(dip))

The magnitude gives ``|V_i|`` and is ill-conditioned where ``V_i`` is near 0 (its error is
``sigma / |V_i|``); the dip gives ``V_i`` with its sign and is ill-conditioned where ``W_i`` is
near 0. Both are linearised with the error budget and fused by inverse variance; the sign of
the magnitude solution is the dip solution's, or, for the axial accelerometer C when the dip
cannot tell, that of a tool pointing downhole (inclination below 90 deg). Where the caller
knows what the failed axis still reads (``sign_hint``: a sensor whose change the doctor fitted
but will not trust, a tilt or a gross scale change, still reads the right sign), that reading
picks the root the dip cannot, if it lies clearly nearer one root than the other.

For a failed magnetometer this is the short-collar idea: the dip route for Z fails near
horizontal (``G_C = cos I``) and the magnitude route where the tool axis is across the field,
and whatever error the reconstructed ``H_Z`` keeps moves azimuth by about
``dH_Z sin I sin Azi / (F cos dip)``: the classic breakdown near east-west at high inclination.
For a failed cross-axis accelerometer, inclination comes from ``G_C`` alone,
``I = acos(G_C / g)``, whose error ``dG_C / (g sin I)`` grows near vertical; its toolface needs
the sign of the missing component.

The errors of inclination, azimuth and toolface are propagated numerically through the whole
reconstruction (every healthy component and every reference perturbed by its sigma), so they
hold the correlations. The solution *holds* at a station where ``k_sigma`` errors stay within
the limits, the sign is resolved and the two constraints agree; elsewhere the reason is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.reference import Reference
from estimators.core.sensor_model import ALL_SENSORS, SENSORS, FloatArray, triad_of
from estimators.core.survey import (
    azimuth_rad,
    gravity_toolface_rad,
    inclination_rad,
    wrap_deg,
)

_TINY = 1e-12


@dataclass(frozen=True)
class ErrorBudget:
    """1-sigma errors the degraded solution is propagated with (g, nT, deg).

    The sensor errors may also be ``(K,)`` arrays, one per station (drift grows with time).
    """

    accel_g: float | FloatArray = 0.5e-3  # each healthy accelerometer component
    mag_nt: float | FloatArray = 50.0  # each healthy magnetometer component
    gravity_g: float = 0.3e-3  # reference gravity
    field_nt: float = 50.0  # reference total field
    dip_deg: float = 0.05  # reference dip


@dataclass(frozen=True)
class DegradedLimits:
    inc_deg: float = 0.2
    azi_deg: float = 1.0
    gtf_deg: float = 5.0
    k_sigma: float = 3.0  # errors are checked at this many sigma
    ambiguity_k: float = 2.5


@dataclass(frozen=True)
class DegradedSurveys:
    """Surveys without one failed sensor, per station, with errors (1 sigma) and validity."""

    sensor: str
    method: str
    inc_deg: FloatArray
    azi_deg: FloatArray
    gtf_deg: FloatArray
    inc_err_deg: FloatArray
    azi_err_deg: FloatArray
    gtf_err_deg: FloatArray
    component: FloatArray  # the reconstructed component, g or nT
    component_err: FloatArray
    holds: NDArray[np.bool_]  # the geometry holds: inclination and azimuth within the limits
    inc_holds: NDArray[np.bool_]  # inclination alone (a sign ambiguity does not touch it)
    gtf_holds: NDArray[np.bool_]
    within_limits: NDArray[np.bool_]  # ... and with the tool's actual errors, drift included
    reasons: tuple[str, ...]  # "" where it holds
    k_sigma: float = 3.0  # the multiple of the errors that ``holds`` checks against the limits

    @property
    def breaks_down(self) -> str:
        """Where the method fails, in words."""
        return BREAKDOWN[self.sensor]


BREAKDOWN = {
    "A": "inclination near vertical (from G_C alone); toolface near 90/270 deg, where the sign "
    "of G_A needs the dip constraint and H_X",
    "B": "inclination near vertical (from G_C alone); toolface near 0/180 deg, where the sign "
    "of G_B needs the dip constraint and H_Y",
    "C": "near horizontal (inclination ~90 deg): G_C is then near 0, its size ill-conditioned "
    "and its sign unknown",
    "X": "where both H_X and G_A are near 0 (near vertical with X across the field)",
    "Y": "where both H_Y and G_B are near 0 (near vertical with Y across the field)",
    "Z": "high inclination near east-west (magnetic), where the axial field carries the "
    "azimuth and the dip constraint (divided by G_C = cos I) is weak",
}


def _method(sensor: str) -> str:
    kind = triad_of(sensor)
    others = "".join(s for s in SENSORS[kind] if s != sensor)
    if kind == "accel":
        return (
            f"G_{sensor} from {others[0]}, {others[1]} with |G| = g and the dip (G.H = g F sin dip)"
        )
    return (
        f"H_{sensor} from {others[0]}, {others[1]} with the reference total field and dip "
        "(short-collar)"
    )


@dataclass(frozen=True)
class _Problem:
    """One evaluation of the reconstruction, per station: the failed triad's vector with the
    failed axis read as 0 (``V0``, ``(K, 3)``), the column one unit of that reading adds
    (``c``), the healthy triad (``W``), and the constraints' references: the magnitude ``R``
    (g or F) and ``g``, ``F``, ``dip_rad`` of the dip constraint."""

    V0: FloatArray
    c: FloatArray
    W: FloatArray
    R: FloatArray
    g: FloatArray
    F: FloatArray
    dip_rad: FloatArray


@dataclass(frozen=True)
class _Sigmas:
    """1-sigma errors: each healthy component of the failed triad (``V``) and of the other
    (``W``), the magnitude reference (``R``) and ``g F sin(dip)`` (``dot``)."""

    V: FloatArray
    W: FloatArray
    R: float
    dot: FloatArray


def _reconstruct(
    p: _Problem,
    i: int,
    sig: _Sigmas,
    root: FloatArray | None,
    downhole_default: bool,
    ambiguity_k: float,
    hint: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
    """The failed axis' (``i``) reading ``x`` in ``V = V0 + x c``: value, variance, root used
    (+1 or -1), ambiguous, constraints disagree.

    Magnitude: ``|V0 + x c|^2 = R^2``, roots ``x = (-V0.c +- sqrt(d)) / c.c`` with
    ``d = (V0.c)^2 - c.c (|V0|^2 - R^2)``; dip: ``x = (g F sin dip - V0.W) / (c.W)``.
    ``hint``: the failed axis' own reading, which picks the root where the dip does not
    resolve it and the reading is nearer one root than the other by over half their distance.
    """
    V0, c, W, R = p.V0, p.c, p.W, p.R
    sig_V, sig_W, sig_R, sig_dot = sig.V, sig.W, sig.R, sig.dot
    others = [j for j in range(3) if j != i]
    a = np.einsum("ij,ij->i", c, c)
    b = np.einsum("ij,ij->i", V0, c)
    disc = np.maximum(b**2 - a * (np.einsum("ij,ij->i", V0, V0) - R**2), 0.0)
    half = np.sqrt(disc) / a  # half the distance between the two roots
    dot = p.g * p.F * np.sin(p.dip_rad)
    cW = np.einsum("ij,ij->i", c, W)
    cW = np.where(np.abs(cW) > _TINY, cW, _TINY)
    x_lin = (dot - np.einsum("ij,ij->i", V0, W)) / cW
    root_given = root
    if root is None:
        x_plus = (-b + np.sqrt(disc)) / a
        x_minus = (-b - np.sqrt(disc)) / a
        root = np.where(np.abs(x_plus - x_lin) <= np.abs(x_minus - x_lin), 1.0, -1.0)
    x_mag = (-b + root * np.sqrt(disc)) / a
    V = V0 + x_mag[:, None] * c
    rest2 = (V[:, others] ** 2).sum(axis=1)
    var_mag = (R**2 * sig_R**2 + rest2 * sig_V**2) / np.maximum(disc, _TINY)
    var_lin = (
        sig_dot**2
        + sig_V**2 * (W[:, others] ** 2).sum(axis=1)
        + sig_W**2 * np.einsum("ij,ij->i", V, V)
    ) / cW**2
    resolved = half > ambiguity_k * np.sqrt(var_lin)
    if downhole_default:
        # the axial accelerometer: without the dip to tell, the tool points downhole (G_C > 0)
        g_c = V0[:, 2] + ((-b + np.sqrt(disc)) / a) * c[:, 2]
        down = np.where(g_c >= 0, 1.0, -1.0)
        root = np.where(resolved, root, down)
        x_mag = (-b + root * np.sqrt(disc)) / a
    if hint is not None and root_given is None:
        x_plus = (-b + np.sqrt(disc)) / a
        x_minus = (-b - np.sqrt(disc)) / a
        to_plus, to_minus = np.abs(x_plus - hint), np.abs(x_minus - hint)
        # nearer one root by over half their distance (2 * half): not a reading that tells
        # nothing (a dead axis near the roots' midpoint)
        tells = np.abs(to_plus - to_minus) > half
        hinted = ~resolved & tells
        root = np.where(hinted, np.where(to_plus <= to_minus, 1.0, -1.0), root)
        x_mag = (-b + root * np.sqrt(disc)) / a
        resolved = resolved | hinted
    matters = half > ambiguity_k * np.sqrt(var_mag)
    ambiguous = matters & ~resolved & (not downhole_default)
    w_mag, w_lin = 1.0 / var_mag, 1.0 / var_lin
    x = (x_mag * w_mag + x_lin * w_lin) / (w_mag + w_lin)
    var = 1.0 / (w_mag + w_lin)
    disagree = np.abs(x_mag - x_lin) > 4.0 * np.sqrt(var_mag + var_lin)
    return x, var, root, np.asarray(ambiguous), np.asarray(disagree & ~ambiguous)


def degraded_surveys(  # noqa: PLR0913  (the vectors and reference, the errors, the failed axis)
    G: FloatArray,
    H: FloatArray,
    failed: str,
    ref: Reference,
    budget: ErrorBudget = ErrorBudget(),
    limits: DegradedLimits = DegradedLimits(),
    column: FloatArray | None = None,
    geometry_budget: ErrorBudget = ErrorBudget(),
    sign_hint: FloatArray | None = None,
) -> DegradedSurveys:
    """Inclination, azimuth and toolface without sensor ``failed``, at each station.

    ``G`` (g) and ``H`` (nT) are ``(K, 3)``. Without ``column`` the failed sensor's component
    is simply ignored (orthogonal axes). With it, the failed triad's vector is
    ``V = V0 + x c``: ``G`` (or ``H``) is ``V0``, computed with the failed axis reading set to 0,
    and ``column`` is ``c``, ``(3,)`` or ``(K, 3)``, what one unit of that reading adds
    (``D (I - m)[:, i]``): the non-orthogonality terms carry the failed axis into the other
    components, so it must be solved for as an axis reading, not as a component.

    The errors are propagated with ``budget`` (the tool's actual state: calibration error and
    drift); whether the method's *geometry* holds is judged with ``geometry_budget`` (a
    freshly calibrated tool), so drift the tracker follows is not mistaken for a geometry
    that breaks down; ``within_limits`` says whether the actual errors meet the limits too.
    ``sign_hint``, ``(K,)``: what the failed axis still reads (the unit of ``x`` in
    ``V = V0 + x c``, or of the component without ``column``), where it can be trusted for
    the sign of the rebuilt component alone: it resolves the stations the dip leaves
    ambiguous. Needs the field reference (total field and dip).
    """
    angles, comp, var, ambiguous, disagree, err = _propagate(
        G, H, failed, ref, budget, limits, column, sign_hint
    )
    err_geo = _propagate(G, H, failed, ref, geometry_budget, limits, column, sign_hint)[5]
    k = limits.k_sigma
    defined = ~np.isnan(angles[:, 1]) & np.isfinite(comp)

    def meets(e: FloatArray) -> NDArray[np.bool_]:
        return np.asarray((k * e[:, 0] <= limits.inc_deg) & (k * e[:, 1] <= limits.azi_deg))

    holds = meets(err_geo) & defined & ~ambiguous & ~disagree
    within = meets(err) & defined & ~ambiguous & ~disagree
    inc_holds = (k * err_geo[:, 0] <= limits.inc_deg) & ~disagree & np.isfinite(comp)
    gtf_holds = holds & (k * err[:, 2] <= limits.gtf_deg)
    reasons = tuple(
        _reason(failed, angles[n], err_geo[n], bool(ambiguous[n]), bool(disagree[n]), limits)
        if not holds[n]
        else (
            ""
            if within[n]
            else f"geometry holds; the other sensors' drift since: +-{k * err[n, 0]:.2f} deg "
            f"inclination, +-{k * err[n, 1]:.1f} deg azimuth"
        )
        for n in range(len(comp))
    )
    return DegradedSurveys(
        sensor=failed,
        method=_method(failed),
        inc_deg=angles[:, 0],
        azi_deg=angles[:, 1],
        gtf_deg=angles[:, 2],
        inc_err_deg=err[:, 0],
        azi_err_deg=err[:, 1],
        gtf_err_deg=err[:, 2],
        component=comp,
        component_err=np.sqrt(var),
        holds=np.asarray(holds),
        inc_holds=np.asarray(inc_holds),
        gtf_holds=np.asarray(gtf_holds),
        within_limits=np.asarray(within),
        reasons=reasons,
        k_sigma=limits.k_sigma,
    )


def _propagate(
    G: FloatArray,
    H: FloatArray,
    failed: str,
    ref: Reference,
    budget: ErrorBudget,
    limits: DegradedLimits,
    column: FloatArray | None,
    sign_hint: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.bool_], FloatArray]:
    """Angles (K, 3), component, its variance, ambiguous, disagree, angle errors (K, 3)."""
    if failed not in ALL_SENSORS:
        raise ValueError(f"unknown sensor {failed!r}")
    if ref.field_nt is None or ref.dip_deg is None:
        raise ValueError("degraded surveying needs the field reference (total field and dip)")
    G = np.atleast_2d(np.asarray(G, dtype=np.float64))
    H = np.atleast_2d(np.asarray(H, dtype=np.float64))
    kind = triad_of(failed)
    i = SENSORS[kind].index(failed)
    K = len(G)
    acc = np.broadcast_to(np.asarray(budget.accel_g, dtype=np.float64), (K,))
    mag = np.broadcast_to(np.asarray(budget.mag_nt, dtype=np.float64), (K,))
    sig_V, sig_W = (acc, mag) if kind == "accel" else (mag, acc)
    sig_R = budget.gravity_g if kind == "accel" else budget.field_nt
    others = [j for j in range(3) if j != i]
    V_in = (G if kind == "accel" else H).copy()
    W0 = H if kind == "accel" else G
    if column is None:
        V_in[:, i] = 0.0
        c = np.zeros((K, 3))
        c[:, i] = 1.0
    else:
        c = np.broadcast_to(np.asarray(column, dtype=np.float64), (K, 3)).copy()
    # inputs: the two healthy V components, the three W components, g, F, dip
    base = np.column_stack(
        [
            V_in[:, others],
            W0,
            np.full(K, ref.gravity_g),
            np.full(K, ref.field_nt),
            np.full(K, np.radians(ref.dip_deg)),
        ]
    )
    dip_sigma = float(np.radians(budget.dip_deg))
    ones = np.ones(K)
    sigmas = [sig_V, sig_V, sig_W, sig_W, sig_W, budget.gravity_g * ones, budget.field_nt * ones]
    sigmas.append(dip_sigma * ones)

    def solve(
        x_in: FloatArray, root: FloatArray | None
    ) -> tuple[
        FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.bool_]
    ]:
        V0 = V_in.copy()
        V0[:, others] = x_in[:, :2]
        W = x_in[:, 2:5]
        g, F, dip = x_in[:, 5], x_in[:, 6], x_in[:, 7]
        R = g if kind == "accel" else F
        sig_dot = np.sqrt(
            (F * np.sin(dip) * budget.gravity_g) ** 2
            + (g * np.sin(dip) * budget.field_nt) ** 2
            + (g * F * np.cos(dip) * dip_sigma) ** 2
        )
        x, var, used, amb, dis = _reconstruct(
            _Problem(V0, c, W, R, g, F, dip), i, _Sigmas(sig_V, sig_W, sig_R, sig_dot), root,
            downhole_default=failed == "C", ambiguity_k=limits.ambiguity_k, hint=sign_hint,
        )  # fmt: skip
        V = V0 + x[:, None] * c
        Gs, Hs = (V, W) if kind == "accel" else (W, V)
        angles = np.column_stack(
            [
                np.degrees(inclination_rad(Gs)),
                np.degrees(azimuth_rad(Gs, Hs)),
                np.degrees(gravity_toolface_rad(Gs)),
            ]
        )
        return angles, V[:, i], var * c[:, i] ** 2, used, amb, dis

    angles, comp, var, root, ambiguous, disagree = solve(base, None)
    err2 = np.zeros((K, 3))
    for n, s in enumerate(sigmas):
        x = base.copy()
        x[:, n] += s
        shifted = solve(x, root)[0]
        err2 += wrap_deg(shifted - angles) ** 2
    return angles, comp, var, ambiguous, disagree, np.sqrt(err2)


def _geometry(sensor: str, inc: float, azi: float, gtf: float) -> str:
    notes = []
    if inc < 10.0 or inc > 170.0:
        notes.append(f"near vertical (inclination {inc:.1f} deg)")
    elif 75.0 <= inc <= 105.0:
        notes.append(f"near horizontal (inclination {inc:.1f} deg)")
    if sensor == "Z" and inc > 45.0 and abs(np.sin(np.radians(azi))) > 0.7:
        notes.append(f"near east-west (azimuth {azi:.0f} deg) at inclination {inc:.0f} deg")
    if sensor == "A" and abs(np.cos(np.radians(gtf))) < 0.3:
        notes.append(f"toolface {gtf:.0f} deg (G_A near 0)")
    if sensor == "B" and abs(np.sin(np.radians(gtf))) < 0.3:
        notes.append(f"toolface {gtf:.0f} deg (G_B near 0)")
    return "; ".join(notes)


def _reason(
    sensor: str,
    angles: FloatArray,
    err: FloatArray,
    ambiguous: bool,
    disagree: bool,
    limits: DegradedLimits,
) -> str:
    inc, azi, gtf = (float(a) for a in angles)
    parts = []
    geometry = _geometry(sensor, inc, azi, gtf)
    if geometry:
        parts.append(geometry)
    if ambiguous:
        parts.append(f"sign of the reconstructed {sensor} component ambiguous")
    if disagree:
        parts.append("magnitude and dip constraints disagree (another sensor or the reference)")
    k = limits.k_sigma
    if np.isnan(azi):
        parts.append("azimuth undefined")
    if k * err[0] > limits.inc_deg:
        parts.append(f"inclination +-{k * err[0]:.2f} deg > {limits.inc_deg:g}")
    if np.isfinite(err[1]) and k * err[1] > limits.azi_deg:
        parts.append(f"azimuth +-{k * err[1]:.1f} deg > {limits.azi_deg:g}")
    return "; ".join(parts) or "outside the limits"
