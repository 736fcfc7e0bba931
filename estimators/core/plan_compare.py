"""The well against its plan: where a point lies off the planned path, and where the bit is.

Both paths are minimum-curvature paths (:mod:`estimators.core.wellpath`) in one frame: north,
east, down (m) from the plan's first station. Between two stations the path is a circular arc;
at arc length ``s`` from station 1 (dogleg ``beta``, radius ``R = dMD / beta``)

.. math::

    p(s) = p_1 + R\\,(\\sin\\theta\\, t_1 + (1 - \\cos\\theta)\\, n), \\quad
    t(s) = \\cos\\theta\\, t_1 + \\sin\\theta\\, n, \\quad \\theta = s / R,

with ``t_1`` the unit tangent at station 1 and ``n = (t_2 - \\cos\\beta\\, t_1) / \\sin\\beta``
the arc's normal (a straight line where ``beta`` is 0), so any MD between stations has an
exact position and direction.

A point's **closest point on the plan** minimises ``|p - q(s)|`` over the plan's MD: the
nearest of the plan sampled every ``step_m``, then Newton steps ``s <- s + (p - q(s)) . t(s)``
(exact where the plan is straight; quadratic on an arc). Its offsets are taken in the plan's
frame there: **high** along the high side ``h = dt/dI = (cos I cos A, cos I sin A, -sin I)``
(positive above the plan), **right** along ``r = t x h = (-sin A, cos A, 0)`` (positive right,
looking down the hole), and the 3D distance ``|p - q|``.

**Projection to the bit** from the last survey: constant build and turn. The build rate
``dI/dMD`` and the turn rate ``dA/dMD`` of the last course (the previous survey to the last,
azimuth change wrapped to +-180 deg) carry on over the sensor offset; the bit's position is
the minimum-curvature step to that inclination and azimuth. It is exact on a section drilled at
a constant build and turn (the usual steering intent of a directional driller), where the
"last dogleg" alternative (the last arc continued in its plane) would drift off azimuth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray
from estimators.core.survey import wrap_deg
from estimators.core.wellpath import WellPath, course_steps, minimum_curvature

PLAN_STEP_M = 1.0  # the plan's sampling for the closest-point search
_NEWTON_STEPS = 4
_STRAIGHT_RAD = 1e-9  # a dogleg below this is a straight course


def tangent(inc_deg: ArrayLike, azi_deg: ArrayLike) -> FloatArray:
    """Unit tangents (north, east, down), one row per inclination and azimuth."""
    i, a = np.radians(np.asarray(inc_deg, np.float64)), np.radians(np.asarray(azi_deg, np.float64))
    return np.stack([np.sin(i) * np.cos(a), np.sin(i) * np.sin(a), np.cos(i)], axis=-1)


@dataclass(frozen=True)
class Trajectory:
    """Stations (MD, inclination, true azimuth) and their minimum-curvature path."""

    md_m: FloatArray
    inc_deg: FloatArray
    azi_deg: FloatArray
    path: WellPath

    @classmethod
    def from_stations(
        cls, md_m: ArrayLike, inc_deg: ArrayLike, azi_deg: ArrayLike, tvd0_m: float = 0.0
    ) -> Trajectory:
        md = np.asarray(md_m, np.float64)
        inc = np.asarray(inc_deg, np.float64)
        azi = np.asarray(azi_deg, np.float64)
        if md.ndim != 1 or md.size < 1 or np.any(np.diff(md) <= 0):
            raise ValueError("a trajectory needs stations in increasing measured depth")
        return cls(md, inc, azi, minimum_curvature(md, inc, azi, tvd0_m=tvd0_m))

    @property
    def xyz(self) -> FloatArray:
        """Station positions (north, east, down), one row per station."""
        p = self.path
        return np.column_stack([p.north_m, p.east_m, p.tvd_m])

    def at(self, md_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Positions and unit tangents at any MD, exact on the arcs; straight on along the
        end tangent above the first station and beyond the last."""
        md = np.atleast_1d(np.asarray(md_m, np.float64))
        xyz, t = self.xyz, tangent(self.inc_deg, self.azi_deg)
        if self.md_m.size == 1:
            ds = md - self.md_m[0]
            return xyz[0] + ds[:, None] * t[0], np.repeat(t[:1], md.size, axis=0)
        k = np.clip(np.searchsorted(self.md_m, md, side="right") - 1, 0, self.md_m.size - 2)
        t1, t2 = t[k], t[k + 1]
        dmd = self.md_m[k + 1] - self.md_m[k]
        s = md - self.md_m[k]
        s_in = np.clip(s, 0.0, dmd)
        extra = s - s_in  # < 0 above the first station, > 0 beyond the last: straight on
        cos_b = np.clip(np.einsum("ij,ij->i", t1, t2), -1.0, 1.0)
        beta = np.arccos(cos_b)
        curved = (beta > _STRAIGHT_RAD)[:, None]
        beta_safe = np.where(beta > _STRAIGHT_RAD, beta, 1.0)
        theta = (s_in * beta / dmd)[:, None]
        n = (t2 - cos_b[:, None] * t1) / np.sin(beta_safe)[:, None]
        R = (dmd / beta_safe)[:, None]
        arc = R * (np.sin(theta) * t1 + (1 - np.cos(theta)) * n)
        p = xyz[k] + np.where(curved, arc, s_in[:, None] * t1)
        tan = np.where(curved, np.cos(theta) * t1 + np.sin(theta) * n, t1)
        return p + extra[:, None] * tan, tan


@dataclass(frozen=True)
class PlanOffsets:
    """Points against the plan, one value per point.

    ``plan_md_m``: MD of the closest point on the plan; ``high_m``, ``right_m``: offsets from
    it along the plan's high side and to its right; ``distance_m``: 3D distance to it.
    """

    plan_md_m: FloatArray
    high_m: FloatArray
    right_m: FloatArray
    distance_m: FloatArray


def closest_on_plan(
    plan: Trajectory, points_ned: ArrayLike, step_m: float = PLAN_STEP_M
) -> PlanOffsets:
    """Each point (rows of north, east, down) against the plan (see the module docstring)."""
    p = np.atleast_2d(np.asarray(points_ned, np.float64))
    lo, hi = float(plan.md_m[0]), float(plan.md_m[-1])
    grid = np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / step_m)) + 1))
    q_grid, _ = plan.at(grid)
    d2 = ((p[:, None, :] - q_grid[None, :, :]) ** 2).sum(axis=-1)
    s = grid[np.argmin(d2, axis=1)]
    for _ in range(_NEWTON_STEPS):
        q, t = plan.at(s)
        s = np.clip(s + np.einsum("ij,ij->i", p - q, t), lo, hi)
    q, t = plan.at(s)
    d = p - q
    horiz = np.hypot(t[:, 0], t[:, 1])
    inc = np.arctan2(horiz, t[:, 2])
    azi = np.arctan2(t[:, 1], t[:, 0])
    h = np.column_stack([np.cos(inc) * np.cos(azi), np.cos(inc) * np.sin(azi), -np.sin(inc)])
    r = np.column_stack([-np.sin(azi), np.cos(azi), np.zeros_like(azi)])
    return PlanOffsets(
        plan_md_m=s,
        high_m=np.einsum("ij,ij->i", d, h),
        right_m=np.einsum("ij,ij->i", d, r),
        distance_m=np.linalg.norm(d, axis=1),
    )


@dataclass(frozen=True)
class BitProjection:
    """The bit projected from each survey: MD, inclination, azimuth and position (N, E, down)."""

    md_m: FloatArray
    inc_deg: FloatArray
    azi_deg: FloatArray
    xyz: FloatArray


def project_to_bit(well: Trajectory, offset_m: float) -> BitProjection:
    """The bit ``offset_m`` ahead of every station, at the build and turn rates of the course
    ending there (the first station: straight ahead, no course behind it)."""
    md, inc, azi = well.md_m, well.inc_deg, well.azi_deg
    dmd = np.diff(md)
    build = np.concatenate([[0.0], np.diff(inc) / dmd])
    turn = np.concatenate([[0.0], wrap_deg(np.diff(azi)) / dmd])
    inc_bit = np.clip(inc + build * offset_m, 0.0, 180.0)
    azi_bit = np.mod(azi + turn * offset_m, 360.0)
    rad = np.radians
    dn, de, dv, _ = course_steps(
        np.full(md.shape, offset_m), rad(inc), rad(inc_bit), rad(azi), rad(azi_bit)
    )
    return BitProjection(md + offset_m, inc_bit, azi_bit, well.xyz + np.column_stack([dn, de, dv]))


def vertical_section(xyz: ArrayLike, azimuth_deg: float) -> FloatArray:
    """Horizontal displacement along ``azimuth_deg`` (the section's direction), m."""
    p = np.atleast_2d(np.asarray(xyz, np.float64))
    a = np.radians(azimuth_deg)
    return np.asarray(p[:, 0] * np.cos(a) + p[:, 1] * np.sin(a))


def closure_azimuth_deg(xyz: ArrayLike) -> float:
    """The direction from the origin to the last point, deg true (0 where it has not moved)."""
    p = np.atleast_2d(np.asarray(xyz, np.float64))[-1]
    if np.hypot(p[0], p[1]) < 1e-9:
        return 0.0
    return float(np.mod(np.degrees(np.arctan2(p[1], p[0])), 360.0))
