"""Stand readings of one triad and the residual blocks they give (eqs 16-17 and their kin).

A triad is calibrated from N static positions. :class:`AccelStand` holds accelerometer voltages
with what the stand knows (gravity; tilt, and the roll position where it is reported);
:class:`MagStand` holds magnetometer voltages with the reference field, dip, the stand heading
where present, and G from the already calibrated accelerometers. ``blocks(V, noise)`` evaluates
every residual at the triad's vectors ``V`` (G or H) with its gradient in ``V`` and its expected
noise (the weight), as :class:`Block` s.

Expected noise of each residual, from the per-axis noise of one averaged reading (sigma_G in g,
sigma_H in nT), propagated to first order:

==========  ==============================================  =====
residual    sigma                                           unit
==========  ==============================================  =====
e_g (16)    2 g sigma_G                                     g^2
e_T (17)    sigma_G / g                                     rad
e_tf        sigma_G / g (the toolface term is scaled by     rad
            sin T)
e_H         2 F sigma_H                                     nT^2
e_dip       sqrt((sigma_H / F)^2 + (sigma_G / g)^2)         rad
e_azi       |dAzi/dH| sigma_H (+) |dAzi/dG| sigma_G         rad
==========  ==============================================  =====
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.bench import residuals as res
from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind
from estimators.errors import InputError

IntArray = NDArray[np.intp]
AZIMUTH_MIN_SIN = np.sin(np.radians(1.0))  # azimuth is not used within 1 deg of vertical


@dataclass(frozen=True)
class Noise:
    """Per-axis noise (1 sigma) of one averaged reading: of the triad's vector, and of G."""

    vector: float
    gravity_g: float = 0.0


@dataclass(frozen=True)
class Block:
    """One kind of residual over the stand positions that have it."""

    name: str
    station: IntArray  # (m,) position index of each row (a vertical tilt has 2 rows)
    e: FloatArray  # (m,)
    de_dv: FloatArray  # (m, 3) gradient in the triad's vector
    sigma: FloatArray  # (m,) expected noise of e
    unit: str


def _column(name: str, a: ArrayLike | None, n: int) -> FloatArray | None:
    if a is None:
        return None
    out = np.asarray(a, dtype=np.float64).reshape(-1)
    if out.shape != (n,):
        raise InputError(f"{name} has {out.size} values for {n} stand positions")
    return out


def _check_finite(**arrays: FloatArray | None) -> None:
    for name, a in arrays.items():
        if a is None:
            continue
        bad = ~np.isfinite(a)
        if bad.any():
            row = int(np.flatnonzero(bad.reshape(len(a), -1).any(axis=1))[0])
            raise InputError(f"stand position {row + 1}: {name} is not a finite number")


def _rows(v: ArrayLike, name: str) -> FloatArray:
    out = np.asarray(v, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != 3:
        raise InputError(f"{name} must be (N, 3), not {out.shape}")
    return out


def _split_tilt(
    tilt_rad: FloatArray, G: FloatArray, station: IntArray, sigma: FloatArray
) -> list[Block]:
    vertical = res.is_vertical(tilt_rad)
    blocks = []
    idx = station[~vertical]
    e, d = res.tilt(G[~vertical], tilt_rad[~vertical])
    ev, dv = res.tilt_vertical(G[vertical])
    sv = station[vertical]
    blocks.append(
        Block(
            "tilt",
            np.concatenate([idx, np.repeat(sv, 2)]),
            np.concatenate([e, ev.reshape(-1)]),
            np.concatenate([d, dv.reshape(-1, 3)]),
            np.concatenate([sigma[~vertical], np.repeat(sigma[vertical], 2)]),
            "rad",
        )
    )
    return blocks


@dataclass(frozen=True)
class AccelStand:
    """Accelerometer readings at N stand positions.

    ``tilt_deg`` None is the magnitude-only (stand-free) case; ``toolface_deg`` where the stand
    reports its roll position.
    """

    volts: FloatArray
    temp_c: FloatArray
    gravity_g: FloatArray
    tilt_deg: FloatArray | None = None
    toolface_deg: FloatArray | None = None
    kind: ClassVar[TriadKind] = "accel"

    def __post_init__(self) -> None:
        v = _rows(self.volts, "accelerometer volts")
        n = len(v)
        object.__setattr__(self, "volts", v)
        for name in ("temp_c", "gravity_g", "tilt_deg", "toolface_deg"):
            raw = getattr(self, name)
            if name == "gravity_g" and np.ndim(raw) == 0:
                raw = np.full(n, float(raw))
            object.__setattr__(self, name, _column(name, raw, n))
        _check_finite(
            volts=v,
            temp_c=self.temp_c,
            gravity_g=self.gravity_g,
            tilt_deg=self.tilt_deg,
            toolface_deg=self.toolface_deg,
        )

    def __len__(self) -> int:
        return len(self.volts)

    @property
    def references(self) -> tuple[str, ...]:
        refs = ["g"]
        if self.tilt_deg is not None:
            refs.append("tilt")
        if self.toolface_deg is not None and self.tilt_deg is not None:
            refs.append("toolface")
        return tuple(refs)

    def select(self, keep: NDArray[np.bool_] | slice) -> AccelStand:
        """The positions ``keep`` marks (a slice: views of these arrays, no copies)."""
        return AccelStand(
            self.volts[keep],
            self.temp_c[keep],
            self.gravity_g[keep],
            None if self.tilt_deg is None else self.tilt_deg[keep],
            None if self.toolface_deg is None else self.toolface_deg[keep],
        )

    def blocks(self, G: FloatArray, noise: Noise) -> list[Block]:
        n = len(self)
        station = np.arange(n)
        g = self.gravity_g
        e, d = res.magnitude_sq(G, g)
        out = [Block("g", station, e, d, 2.0 * g * noise.vector, "g^2")]
        if self.tilt_deg is None:
            return out
        tilt = np.radians(self.tilt_deg)
        out += _split_tilt(tilt, G, station, noise.vector / g)
        if self.toolface_deg is not None:
            rows = ~res.is_vertical(tilt)
            e, d = res.toolface(G[rows], np.radians(self.toolface_deg[rows]), tilt[rows])
            out.append(Block("toolface", station[rows], e, d, noise.vector / g[rows], "rad"))
        return out

    def candidates(
        self, coeffs: TriadCoefficients, T_C: float, temps_c: Sequence[float]
    ) -> tuple[AccelStand, list[dict[str, float]]]:
        """Noise-free readings of this tool at a catalogue of stand positions."""
        tilt, tf, temp = _catalogue(temps_c)
        g = float(np.median(self.gravity_g))
        t, f = np.radians(tilt), np.radians(tf)
        G = g * np.column_stack([-np.sin(t) * np.cos(f), np.sin(t) * np.sin(f), np.cos(t)])
        volts = coeffs.to_volts(G, temp, T_C)
        stand = AccelStand(
            volts,
            temp,
            np.full(len(tilt), g),
            tilt if self.tilt_deg is not None else None,
            tf if self.toolface_deg is not None else None,
        )
        return stand, _labels(tilt, tf, temp, None)


@dataclass(frozen=True)
class MagStand:
    """Magnetometer readings at N stand positions, with G from the calibrated accelerometers."""

    volts: FloatArray
    temp_c: FloatArray
    G: FloatArray | None
    field_nt: float
    dip_deg: float | None = None
    azimuth_deg: FloatArray | None = None
    tilt_deg: FloatArray | None = None
    kind: ClassVar[TriadKind] = "mag"

    def __post_init__(self) -> None:
        v = _rows(self.volts, "magnetometer volts")
        n = len(v)
        object.__setattr__(self, "volts", v)
        if self.G is not None:
            object.__setattr__(self, "G", _rows(self.G, "G"))
            if len(self.G) != n:
                raise InputError(f"G has {len(self.G)} rows for {n} stand positions")
        elif self.dip_deg is not None or self.azimuth_deg is not None:
            raise InputError("dip and azimuth residuals need G from the accelerometers")
        for name in ("temp_c", "azimuth_deg", "tilt_deg"):
            object.__setattr__(self, name, _column(name, getattr(self, name), n))
        _check_finite(
            volts=v,
            temp_c=self.temp_c,
            G=self.G,
            azimuth_deg=self.azimuth_deg,
            tilt_deg=self.tilt_deg,
        )
        if not np.isfinite(self.field_nt) or self.field_nt <= 0:
            raise InputError(f"reference field {self.field_nt} nT is not a positive number")

    def __len__(self) -> int:
        return len(self.volts)

    @property
    def references(self) -> tuple[str, ...]:
        refs = ["field"]
        if self.dip_deg is not None:
            refs.append("dip")
        if self.azimuth_deg is not None:
            refs.append("azimuth")
        return tuple(refs)

    def select(self, keep: NDArray[np.bool_] | slice) -> MagStand:
        """The positions ``keep`` marks (a slice: views of these arrays, no copies)."""
        return replace(
            self,
            volts=self.volts[keep],
            temp_c=self.temp_c[keep],
            G=None if self.G is None else self.G[keep],
            azimuth_deg=None if self.azimuth_deg is None else self.azimuth_deg[keep],
            tilt_deg=None if self.tilt_deg is None else self.tilt_deg[keep],
        )

    def _azimuth_rows(self, G: FloatArray) -> NDArray[np.bool_]:
        if self.tilt_deg is not None:
            s = np.abs(np.sin(np.radians(self.tilt_deg)))
        else:
            s = np.hypot(G[:, 0], G[:, 1]) / np.linalg.norm(G, axis=1)
        return np.asarray(s > AZIMUTH_MIN_SIN)

    def blocks(self, H: FloatArray, noise: Noise) -> list[Block]:
        n = len(self)
        station = np.arange(n)
        F = self.field_nt
        e, d = res.magnitude_sq(H, F)
        out = [Block("field", station, e, d, np.full(n, 2.0 * F * noise.vector), "nT^2")]
        if self.G is None:
            return out
        gl = np.linalg.norm(self.G, axis=1)
        if self.dip_deg is not None:
            e, dH, _ = res.dip(self.G, H, np.radians(self.dip_deg))
            sig = np.sqrt((noise.vector / F) ** 2 + (noise.gravity_g / gl) ** 2)
            out.append(Block("dip", station, e, dH, sig, "rad"))
        if self.azimuth_deg is not None:
            rows = self._azimuth_rows(self.G)
            G, Hr = self.G[rows], H[rows]
            e, dH, _ = res.azimuth(G, Hr, np.radians(self.azimuth_deg[rows]))
            # weights from the gradients at vectors of the reference sizes, so that they do
            # not depend on how far the starting coefficients are from the truth
            _, dHn, dGn = res.azimuth(
                G / gl[rows, None],
                Hr * (F / np.linalg.norm(Hr, axis=1))[:, None],
                np.zeros(len(G)),
            )
            sig = np.hypot(
                np.linalg.norm(dHn, axis=1) * noise.vector,
                np.linalg.norm(dGn, axis=1) * noise.gravity_g,
            )
            out.append(Block("azimuth", station[rows], e, dH, sig, "rad"))
        return out

    def candidates(
        self, coeffs: TriadCoefficients, T_C: float, temps_c: Sequence[float]
    ) -> tuple[MagStand, list[dict[str, float]]]:
        tilt, tf, temp = _catalogue(temps_c)
        heading = float(np.median(self.azimuth_deg)) if self.azimuth_deg is not None else 0.0
        g = 1.0 if self.G is None else float(np.median(np.linalg.norm(self.G, axis=1)))
        dip = self.dip_deg if self.dip_deg is not None else 0.0
        G, H = tool_vectors(
            np.radians(tilt),
            np.radians(np.full(len(tilt), heading)),
            np.radians(tf),
            g,
            earth_field_ned(self.field_nt, dip),
        )
        stand = replace(
            self,
            volts=coeffs.to_volts(H, temp, T_C),
            temp_c=temp,
            G=G if self.G is not None else None,
            azimuth_deg=np.full(len(tilt), heading) if self.azimuth_deg is not None else None,
            tilt_deg=tilt,
        )
        return stand, _labels(tilt, tf, temp, heading if self.azimuth_deg is not None else None)


Stand = AccelStand | MagStand

CATALOGUE_TILTS_DEG = (0.0, 45.0, 90.0, 135.0, 180.0)
CATALOGUE_ROLLS_DEG = tuple(float(a) for a in range(0, 360, 45))


def _catalogue(temps_c: Sequence[float]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Every catalogue attitude at every temperature: tilt, toolface, temperature arrays."""
    att = [
        (t, r) for t in CATALOGUE_TILTS_DEG for r in CATALOGUE_ROLLS_DEG if 0 < t < 180 or r == 0
    ]
    tilt = np.array([a[0] for a in att] * len(temps_c))
    tf = np.array([a[1] for a in att] * len(temps_c))
    temp = np.repeat(np.asarray(temps_c, dtype=np.float64), len(att))
    return tilt, tf, temp


def _labels(
    tilt: FloatArray, tf: FloatArray, temp: FloatArray, heading: float | None
) -> list[dict[str, float]]:
    out = []
    for t, f, c in zip(tilt, tf, temp, strict=True):
        lab = {"tilt_deg": float(t), "toolface_deg": float(f), "temp_c": float(c)}
        if heading is not None:
            lab["azimuth_deg"] = heading
        out.append(lab)
    return out
