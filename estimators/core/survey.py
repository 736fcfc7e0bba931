"""Survey maths: totals, inclination, azimuth, toolfaces and dip from tool-frame G and H.

Every formula inverts :func:`estimators.core.attitude.tool_vectors` exactly (tested to 1e-9 deg).
Azimuth uses the corrected eq (12) of conventions.md:

.. math::

    Azi = \\operatorname{atan2}\\big((G_A H_B - G_B H_A) G_L,\\;
          H_C (G_A^2 + G_B^2) - G_C (G_A H_A + G_B H_B)\\big)

Where a quantity is undefined it is NaN, never a number made of noise: azimuth and gravity
toolface at inclination 0 or 180 deg (and below ``min_inc_deg`` of either), azimuth where the
field has no component across gravity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.core.sensor_model import FloatArray
from estimators.core.survey_one import one_station

DEFAULT_MIN_INC_DEG = 0.0


def _vec(a: ArrayLike) -> FloatArray:
    out = np.asarray(a, dtype=np.float64)
    return out[None, :] if out.ndim == 1 else out


def total(v: ArrayLike) -> FloatArray:
    """Eqs (9), (10): magnitude of each row."""
    x = _vec(v)
    # np.linalg.norm(x, axis=1)'s own sum, without its checks: a few rows a call, live
    return np.asarray(np.sqrt(np.add.reduce(x * x, axis=1)))


def inclination_rad(G: ArrayLike) -> FloatArray:
    """Eq (11), with atan2 so that 0..180 deg comes out whole."""
    G = _vec(G)
    return np.arctan2(np.hypot(G[:, 0], G[:, 1]), G[:, 2])


def _near_vertical(G: FloatArray, min_inc_deg: float) -> FloatArray:
    s = np.hypot(G[:, 0], G[:, 1]) / total(G)
    limit = np.sin(np.radians(min_inc_deg))
    return np.asarray((s <= limit) | (s == 0.0))


def azimuth_rad(G: ArrayLike, H: ArrayLike, min_inc_deg: float = DEFAULT_MIN_INC_DEG) -> FloatArray:
    """Corrected eq (12), 0..2pi from magnetic north; NaN where undefined."""
    G, H = _vec(G), _vec(H)
    GL = total(G)
    num = (G[:, 0] * H[:, 1] - G[:, 1] * H[:, 0]) * GL
    den = H[:, 2] * (G[:, 0] ** 2 + G[:, 1] ** 2) - G[:, 2] * (
        G[:, 0] * H[:, 0] + G[:, 1] * H[:, 1]
    )
    azi = np.mod(np.arctan2(num, den), 2 * np.pi)
    undefined = _near_vertical(G, min_inc_deg) | ((num == 0.0) & (den == 0.0))
    return np.where(undefined, np.nan, azi)


def gravity_toolface_rad(G: ArrayLike, min_inc_deg: float = DEFAULT_MIN_INC_DEG) -> FloatArray:
    """Gravity (high-side) toolface, 0..2pi; NaN at vertical."""
    G = _vec(G)
    tf = np.mod(np.arctan2(G[:, 1], -G[:, 0]), 2 * np.pi)
    return np.where(_near_vertical(G, min_inc_deg), np.nan, tf)


def magnetic_toolface_rad(H: ArrayLike) -> FloatArray:
    """Magnetic toolface: the angle of the tool's A axis from magnetic north about the tool axis.

    Equal to azimuth + gravity toolface for a vertical tool; what steers near vertical.
    """
    H = _vec(H)
    tf = np.mod(np.arctan2(-H[:, 1], H[:, 0]), 2 * np.pi)
    return np.where((H[:, 0] == 0.0) & (H[:, 1] == 0.0), np.nan, tf)


def dip_rad(G: ArrayLike, H: ArrayLike) -> FloatArray:
    """Dip, positive down: ``sin(dip) = G.H / (G_L H_L)``, computed by atan2 for accuracy."""
    G, H = _vec(G), _vec(H)
    along = np.einsum("ij,ij->i", G, H)
    across = total(_cross(G, H))
    return np.asarray(np.arctan2(along, across), dtype=np.float64)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``np.cross`` of rows of 3-vectors, its products and differences in its order (the same
    numbers), without its axis handling (most of its cost on a few rows)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def true_azimuth_deg(azi_mag_deg: ArrayLike, declination_deg: float) -> FloatArray:
    """Magnetic to true north: add the (east-positive) declination, wrap to 0..360."""
    return np.mod(np.asarray(azi_mag_deg, dtype=np.float64) + declination_deg, 360.0)


def wrap_deg(a: ArrayLike) -> FloatArray:
    """An angle difference folded into -180..180 deg."""
    return np.asarray((np.asarray(a, dtype=np.float64) + 180.0) % 360.0 - 180.0)


@dataclass(frozen=True)
class Surveys:
    """A survey solution per station: the tool-frame vectors and every quantity from them.

    The one solution type: vectorised over stations (or samples), ``station(k)`` is one
    station's solution as a view of the same arrays. ``G`` ``(N, 3)`` in g and ``H`` ``(N, 3)``
    in nT are the vectors the rest is computed from (:func:`compute_surveys`); angles in
    degrees, totals in g and nT; NaN where undefined.
    """

    G: FloatArray
    H: FloatArray
    inc_deg: FloatArray
    azi_deg: FloatArray
    gtf_deg: FloatArray
    mtf_deg: FloatArray
    gl_g: FloatArray
    hl_nt: FloatArray
    dip_deg: FloatArray

    def __len__(self) -> int:
        return len(self.inc_deg)

    def select(self, index: slice | NDArray[np.intp] | NDArray[np.bool_]) -> Surveys:
        """The solution of some stations (a view for a slice)."""
        return Surveys(**{k: getattr(self, k)[index] for k in _FIELDS})

    def station(self, k: int) -> Surveys:
        """Station ``k`` alone: a one-station view of the same arrays."""
        return self.select(slice(k, k + 1 if k != -1 else None))


_FIELDS = tuple(Surveys.__dataclass_fields__)


def compute_surveys(
    G: ArrayLike, H: ArrayLike, min_inc_deg: float = DEFAULT_MIN_INC_DEG
) -> Surveys:
    """All survey quantities at once from G ``(N, 3)`` in g and H ``(N, 3)`` in nT.

    Each station's result depends on that station alone, whatever else is in the call: one
    station alone (a live station) goes the scalar way, :func:`estimators.core.survey_one.
    one_station`, to the same bits.
    """
    G, H = _vec(G), _vec(H)
    if G.shape == H.shape == (1, 3):
        values = np.array(one_station(G[0].tolist(), H[0].tolist(), min_inc_deg))
        inc, azi, gtf, mtf, gl, hl, dip = (values[k : k + 1] for k in range(7))
        return Surveys(G, H, inc, azi, gtf, mtf, gl, hl, dip)
    return Surveys(
        G=G,
        H=H,
        inc_deg=np.degrees(inclination_rad(G)),
        azi_deg=np.degrees(azimuth_rad(G, H, min_inc_deg)),
        gtf_deg=np.degrees(gravity_toolface_rad(G, min_inc_deg)),
        mtf_deg=np.degrees(magnetic_toolface_rad(H)),
        gl_g=total(G),
        hl_nt=total(H),
        dip_deg=np.degrees(dip_rad(G, H)),
    )
