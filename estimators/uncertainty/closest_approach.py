"""The point of a minimum-curvature well path closest to given points, in closed form.

Between stations ``j`` and ``j+1`` the path is a circular arc (minimum curvature): from ``P_j``
with unit tangent ``a = t_j``, turning by the dogleg ``beta`` towards ``t_{j+1}`` on radius
``R = dMD / beta``. With ``b`` the unit normal in the arc's plane (the part of ``t_{j+1}``
across ``a``), the arc is

.. math::

    p(\\theta) = P_j + R\\,(\\sin\\theta\\, a + (1 - \\cos\\theta)\\, b),
    \\qquad 0 \\le \\theta \\le \\beta,

and for a point ``Q`` with ``q = Q - P_j``, ``|Q - p(theta)|^2`` is smallest where
``(q.a) sin(theta) + (R - q.b) cos(theta)`` is largest: ``theta* = atan2(q.a, R - q.b)``, or
the better end of the arc when ``theta*`` falls outside it (the out-of-plane part of ``q`` does
not depend on ``theta``). A straight interval (``beta`` ~ 0) is the projection onto ``a``,
clamped to the interval. Every interval is tried, so the closest point is the path's, not only
that of the intervals beside the nearest station.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from estimators.core.sensor_model import FloatArray

STRAIGHT_RAD = 1e-9  # doglegs below this are straight lines (R > 1e9 dMD)
_PAIRS_PER_CHUNK = 500_000  # bounds the (points x intervals) arrays


@dataclass(frozen=True)
class PathGeometry:
    """A well path as minimum-curvature arcs: positions ``(m, 3)`` NEV, unit tangents
    ``(m, 3)``, measured depths ``(m,)``."""

    md_m: FloatArray
    position_m: FloatArray
    tangent: FloatArray

    @classmethod
    def of(
        cls, md_m: ArrayLike, position_m: ArrayLike, inc_rad: ArrayLike, azi_rad: ArrayLike
    ) -> PathGeometry:
        i = np.asarray(inc_rad, dtype=np.float64)
        a = np.asarray(azi_rad, dtype=np.float64)
        t = np.stack([np.sin(i) * np.cos(a), np.sin(i) * np.sin(a), np.cos(i)], axis=-1)
        return cls(np.asarray(md_m, dtype=np.float64), np.asarray(position_m, dtype=np.float64), t)


@dataclass(frozen=True)
class ClosestPoints:
    """For each query point: the closest point's interval ``j`` and fraction of it (by MD),
    its measured depth, position and distance."""

    interval: FloatArray
    fraction: FloatArray
    md_m: FloatArray
    position_m: FloatArray
    distance_m: FloatArray


def _arcs(path: PathGeometry, Q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For each of ``Q`` and each interval ``(n, m-1)``: the distance along the interval of its
    closest point, and the squared distance to it; and each interval's radius."""
    P, t = path.position_m[:-1], path.tangent[:-1]
    t1 = path.tangent[1:]
    dmd = np.diff(path.md_m)
    cos_beta = np.clip(np.sum(t * t1, axis=1), -1.0, 1.0)
    beta = np.arccos(cos_beta)
    curved = beta > STRAIGHT_RAD
    b = t1 - cos_beta[:, None] * t
    nb = np.linalg.norm(b, axis=1)
    b = b / np.where(nb > 0, nb, 1.0)[:, None]
    R = dmd / np.where(curved, beta, 1.0)
    q = Q[:, None, :] - P[None]
    qa = np.einsum("nmk,mk->nm", q, t)
    qb = np.einsum("nmk,mk->nm", q, b)
    theta = np.arctan2(qa, R - qb)
    # off the arc: the end with the larger f(theta) = qa sin(theta) + (R - qb) cos(theta)
    f_end = qa * np.sin(beta) + (R - qb) * np.cos(beta)
    end = np.where(f_end > R - qb, beta, 0.0)
    theta = np.where((theta >= 0.0) & (theta <= beta), theta, end)
    x_line = np.clip(qa, 0.0, dmd)
    q2 = np.einsum("nmk,nmk->nm", q, q)
    arc2 = q2 - 2 * R * (qa * np.sin(theta) + (qb - R) * (1.0 - np.cos(theta)))
    line2 = q2 - 2 * x_line * qa + x_line**2
    return (
        np.where(curved, theta * R, x_line),
        np.maximum(np.where(curved, arc2, line2), 0.0),
        R,
    )


def _points(path: PathGeometry, x: FloatArray, R: FloatArray, j: FloatArray) -> FloatArray:
    """Positions at distance ``x`` along intervals ``j`` (indexed arrays)."""
    ji = j.astype(int)
    P, a = path.position_m[ji], path.tangent[ji]
    t1 = path.tangent[ji + 1]
    cos_beta = np.clip(np.sum(a * t1, axis=1), -1.0, 1.0)
    b = t1 - cos_beta[:, None] * a
    nb = np.linalg.norm(b, axis=1)
    curved = np.arccos(cos_beta) > STRAIGHT_RAD
    b = b / np.where(nb > 0, nb, 1.0)[:, None]
    Rj = R[ji]
    theta = np.where(curved, x / np.where(curved, Rj, 1.0), 0.0)
    along = np.where(curved, Rj * np.sin(theta), x)
    across = np.where(curved, Rj * (1.0 - np.cos(theta)), 0.0)
    out: FloatArray = P + along[:, None] * a + across[:, None] * b
    return out


def closest_points(path: PathGeometry, points_m: ArrayLike) -> ClosestPoints:
    """The closest point of ``path`` (two or more stations) to each of ``points_m`` ``(n, 3)``."""
    Q = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    m = path.md_m.size
    if m < 2:
        raise ValueError("a path needs two stations")
    chunk = max(1, _PAIRS_PER_CHUNK // (m - 1))
    dmd = np.diff(path.md_m)
    out_j, out_x = [], []
    R: FloatArray = np.zeros(m - 1)
    for s in range(0, Q.shape[0], chunk):
        q = Q[s : s + chunk]
        x, d2, R = _arcs(path, q)
        best = np.argmin(d2, axis=1)
        out_j.append(best)
        out_x.append(x[np.arange(q.shape[0]), best])
    j = np.concatenate(out_j)
    x = np.concatenate(out_x)
    position = _points(path, x, R, j.astype(np.float64))
    fraction = np.where(dmd[j] > 0, x / np.where(dmd[j] > 0, dmd[j], 1.0), 0.0)
    return ClosestPoints(
        interval=j.astype(np.float64),
        fraction=fraction,
        md_m=path.md_m[j] + x,
        position_m=position,
        distance_m=np.linalg.norm(position - Q, axis=1),
    )
