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
clamped to the interval. Every interval that can hold it is tried (not only the two beside the
nearest station), so the closest point is the path's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import KDTree

from estimators.core.sensor_model import FloatArray

STRAIGHT_RAD = 1e-9  # doglegs below this are straight lines (R > 1e9 dMD)
# points searched together: a group's intervals are the union of its points' candidates, so
# neighbouring points (a well's stations) share them; bounds the (points x intervals) arrays
_POINTS_PER_GROUP = 64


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

    @cached_property
    def stations(self) -> KDTree:
        """The stations' positions, indexed once for the nearest-station searches."""
        return KDTree(self.position_m)

    @cached_property
    def longest_interval_m(self) -> float:
        return float(np.diff(self.md_m).max())


@dataclass(frozen=True)
class ClosestPoints:
    """For each query point: the closest point's interval ``j`` and fraction of it (by MD),
    its measured depth, position and distance."""

    interval: FloatArray
    fraction: FloatArray
    md_m: FloatArray
    position_m: FloatArray
    distance_m: FloatArray


def _arcs(path: PathGeometry, Q: FloatArray, js: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
    """For each of ``Q`` and each interval ``js`` ``(n, len(js))``: the distance along the
    interval of its closest point, and the squared distance to it."""
    P, t, t1 = path.position_m[js], path.tangent[js], path.tangent[js + 1]
    dmd = path.md_m[js + 1] - path.md_m[js]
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
    return np.where(curved, theta * R, x_line), np.maximum(np.where(curved, arc2, line2), 0.0)


def _points(path: PathGeometry, x: FloatArray, j: NDArray[np.intp]) -> FloatArray:
    """Positions at distance ``x`` along intervals ``j`` (indexed arrays)."""
    P, a = path.position_m[j], path.tangent[j]
    t1 = path.tangent[j + 1]
    cos_beta = np.clip(np.sum(a * t1, axis=1), -1.0, 1.0)
    beta = np.arccos(cos_beta)
    b = t1 - cos_beta[:, None] * a
    nb = np.linalg.norm(b, axis=1)
    curved = beta > STRAIGHT_RAD
    b = b / np.where(nb > 0, nb, 1.0)[:, None]
    Rj = (path.md_m[j + 1] - path.md_m[j]) / np.where(curved, beta, 1.0)
    theta = np.where(curved, x / np.where(curved, Rj, 1.0), 0.0)
    along = np.where(curved, Rj * np.sin(theta), x)
    across = np.where(curved, Rj * (1.0 - np.cos(theta)), 0.0)
    out: FloatArray = P + along[:, None] * a + across[:, None] * b
    return out


def _candidates(path: PathGeometry, Q: FloatArray) -> NDArray[np.intp]:
    """The intervals that can hold the closest point of any of ``Q``: every point of interval
    ``j`` is within its length ``dMD_j`` of station ``j``, and the closest point is no farther
    than the nearest station (``d_near``), so only stations within ``d_near + max dMD`` of a
    point begin (or end) an interval worth trying."""
    tree = path.stations
    d_near, _ = tree.query(Q)
    balls = tree.query_ball_point(Q, np.asarray(d_near) + path.longest_interval_m)
    near = np.unique(np.concatenate([np.asarray(b, dtype=np.intp) for b in np.atleast_1d(balls)]))
    js: NDArray[np.intp] = np.unique(np.concatenate([near, near - 1]))
    return js[(js >= 0) & (js < path.md_m.size - 1)]


def closest_points(path: PathGeometry, points_m: ArrayLike) -> ClosestPoints:
    """The closest point of ``path`` (two or more stations) to each of ``points_m`` ``(n, 3)``.

    Exact: each group of points tries only the intervals :func:`_candidates` keeps, so the cost
    per point follows the intervals near it, not the length of the path."""
    Q = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    m = path.md_m.size
    if m < 2:
        raise ValueError("a path needs two stations")
    out_j, out_x = [], []
    for s in range(0, Q.shape[0], _POINTS_PER_GROUP):
        q = Q[s : s + _POINTS_PER_GROUP]
        js = _candidates(path, q)
        x, d2 = _arcs(path, q, js)
        best = np.argmin(d2, axis=1)
        out_j.append(js[best])
        out_x.append(x[np.arange(q.shape[0]), best])
    j = np.concatenate(out_j)
    x = np.concatenate(out_x)
    position = _points(path, x, j)
    dmd = path.md_m[j + 1] - path.md_m[j]
    fraction = np.where(dmd > 0, x / np.where(dmd > 0, dmd, 1.0), 0.0)
    return ClosestPoints(
        interval=j.astype(np.float64),
        fraction=fraction,
        md_m=path.md_m[j] + x,
        position_m=position,
        distance_m=np.linalg.norm(position - Q, axis=1),
    )
