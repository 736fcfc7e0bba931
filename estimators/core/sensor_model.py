"""The paper's sensor model, eqs (1)-(8), both ways.

For one triad (accelerometers A, B, C or magnetometers X, Y, Z) with temperature offset
``dT = T_s - T_C``:

.. math::

    SF_i^* = SF_i + SFT1_i\\,dT + SFT2_i\\,dT^2 + SFT3_i\\,dT^3 \\qquad (1)

    B_i^* = B_i + BT1_i\\,dT + BT2_i\\,dT^2 + BT3_i\\,dT^3 \\qquad (2)

    u_i = V_i / SF_i^* - B_i^*

    \\mathbf{G} = D\\,(I - m)\\,\\mathbf{u} \\qquad (3)-(8)

where ``m`` is the non-orthogonality matrix with zero diagonal and ``D = diag(1, 1, -1)`` for the
accelerometers (eq 5: the C sensor is mounted reversed) and the identity for the magnetometers.
``u`` is what each sensor axis reads in physical units (g or nT) before the axes are
orthogonalised. The forward direction inverts this exactly: ``u = (I - m)^{-1} D G`` and
``V = SF^* (u + B^*)``.

Arrays are vectorised over samples: vectors are ``(N, 3)``, temperatures ``(N,)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.floating[Any]]
TriadKind = Literal["accel", "mag"]

SENSORS: dict[TriadKind, tuple[str, str, str]] = {"accel": ("A", "B", "C"), "mag": ("X", "Y", "Z")}
ALL_SENSORS: tuple[str, ...] = SENSORS["accel"] + SENSORS["mag"]
SIGN: dict[TriadKind, FloatArray] = {
    "accel": np.array([1.0, 1.0, -1.0]),
    "mag": np.array([1.0, 1.0, 1.0]),
}
DEFAULT_T_C = 30.0

SF_TERMS = ("SF", "SFT1", "SFT2", "SFT3")
BIAS_TERMS = ("B", "BT1", "BT2", "BT3")


def triad_of(sensor: str) -> TriadKind:
    """The triad a sensor letter belongs to."""
    for kind, letters in SENSORS.items():
        if sensor in letters:
            return kind
    raise KeyError(sensor)


def m_names(kind: TriadKind) -> list[tuple[str, int, int]]:
    """Non-orthogonality names with their (row, column) in ``m``: m_AB is row A, column B."""
    s = SENSORS[kind]
    return [(f"m_{s[i]}{s[j]}", i, j) for i in range(3) for j in range(3) if i != j]


def coefficient_names(kind: TriadKind) -> list[str]:
    """The 30 coefficient names of a triad in the project's canonical order.

    Per sensor SF, SFT1..3, B, BT1..3 (24), then m in row order (m_AB, m_AC, m_BA, ...).
    """
    names = [f"{t}_{s}" for s in SENSORS[kind] for t in SF_TERMS + BIAS_TERMS]
    return names + [n for n, _, _ in m_names(kind)]


def temperature_powers(temp_c: ArrayLike, T_C: float) -> FloatArray:
    """``[1, dT, dT^2, dT^3]`` per sample, shape ``(N, 4)``."""
    dT = np.atleast_1d(np.asarray(temp_c, dtype=np.float64)) - T_C
    out = np.empty((*dT.shape, 4))  # filled column by column: np.stack costs more, live
    out[..., 0] = 1.0
    out[..., 1] = dT
    out[..., 2] = dT**2
    out[..., 3] = dT**3
    return out


@dataclass(frozen=True)
class TriadCoefficients:
    """The 30 coefficients of one triad.

    Attributes
    ----------
    kind : "accel" or "mag"
    sf : (3, 4) array
        ``[SF, SFT1, SFT2, SFT3]`` per sensor; V/g (V/nT) and per degC powers.
    bias : (3, 4) array
        ``[B, BT1, BT2, BT3]`` per sensor; g (nT) and per degC powers.
    m : (3, 3) array
        Non-orthogonality, zero diagonal; ``m[i, j]`` is ``m_{ij}`` of eqs (3)-(8).
    """

    kind: TriadKind
    sf: FloatArray
    bias: FloatArray
    m: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        for name, shape in (("sf", (3, 4)), ("bias", (3, 4)), ("m", (3, 3))):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, not {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if np.any(np.diag(self.m) != 0.0):
            raise ValueError("the diagonal of m must be zero")

    @property
    def sensors(self) -> tuple[str, str, str]:
        return SENSORS[self.kind]

    @classmethod
    def nominal(cls, kind: TriadKind, sf: float) -> TriadCoefficients:
        """Manufacturer's starting point: every SF equal to ``sf``, everything else zero."""
        s = np.zeros((3, 4))
        s[:, 0] = sf
        return cls(kind, s, np.zeros((3, 4)), np.zeros((3, 3)))

    # --- canonical 30-vector -------------------------------------------------------------
    def to_vector(self) -> FloatArray:
        """Coefficients in the order of :func:`coefficient_names`."""
        per_sensor = np.concatenate([self.sf, self.bias], axis=1).ravel()
        return np.concatenate([per_sensor, [self.m[i, j] for _, i, j in m_names(self.kind)]])

    @classmethod
    def from_vector(cls, kind: TriadKind, x: ArrayLike) -> TriadCoefficients:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (30,):
            raise ValueError(f"a triad has 30 coefficients, got shape {x.shape}")
        per_sensor = x[:24].reshape(3, 8)
        m = np.zeros((3, 3))
        for k, (_, i, j) in enumerate(m_names(kind)):
            m[i, j] = x[24 + k]
        return cls(kind, per_sensor[:, :4], per_sensor[:, 4:], m)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(coefficient_names(self.kind), self.to_vector().tolist(), strict=True))

    # --- eqs (1), (2) --------------------------------------------------------------------
    def sf_star(self, temp_c: ArrayLike, T_C: float = DEFAULT_T_C) -> FloatArray:
        """Eq (1): full scale factor per sample and sensor, ``(N, 3)``."""
        return temperature_powers(temp_c, T_C) @ self.sf.T

    def bias_star(self, temp_c: ArrayLike, T_C: float = DEFAULT_T_C) -> FloatArray:
        """Eq (2): full bias per sample and sensor, ``(N, 3)``."""
        return temperature_powers(temp_c, T_C) @ self.bias.T

    # --- eqs (3)-(8) and their inverse ---------------------------------------------------
    def to_vector_frame(
        self, volts: ArrayLike, temp_c: ArrayLike, T_C: float = DEFAULT_T_C
    ) -> FloatArray:
        """Inverse model: voltages ``(N, 3)`` and temperature -> G (g) or H (nT), ``(N, 3)``."""
        u = volts_to_axes(volts, self.sf_star(temp_c, T_C), self.bias_star(temp_c, T_C))
        return axes_to_vector(u, self.m, SIGN[self.kind])

    def to_volts(
        self, vectors: ArrayLike, temp_c: ArrayLike, T_C: float = DEFAULT_T_C
    ) -> FloatArray:
        """Forward model: G (g) or H (nT) ``(N, 3)`` and temperature -> voltages ``(N, 3)``."""
        u = vector_to_axes(vectors, self.m, SIGN[self.kind])
        return axes_to_volts(u, self.sf_star(temp_c, T_C), self.bias_star(temp_c, T_C))


def volts_to_axes(volts: ArrayLike, sf_star: FloatArray, bias_star: FloatArray) -> FloatArray:
    """``u = V / SF* - B*``: each axis' reading in physical units."""
    return np.asarray(volts, dtype=np.float64) / sf_star - bias_star


def axes_to_volts(u: ArrayLike, sf_star: FloatArray, bias_star: FloatArray) -> FloatArray:
    """``V = SF* (u + B*)``: the exact inverse of :func:`volts_to_axes`."""
    return sf_star * (np.asarray(u, dtype=np.float64) + bias_star)


def axes_to_vector(u: ArrayLike, m: FloatArray, sign: FloatArray) -> FloatArray:
    """Eqs (3)-(8): ``G = D (I - m) u`` over rows of ``u``."""
    return (np.asarray(u, dtype=np.float64) @ (np.eye(3) - m).T) * sign


def vector_to_axes(vectors: ArrayLike, m: FloatArray, sign: FloatArray) -> FloatArray:
    """Inverse of eqs (3)-(8): ``u = (I - m)^{-1} D G`` over rows."""
    rhs = np.asarray(vectors, dtype=np.float64) * sign
    return np.linalg.solve(np.eye(3) - m, rhs.T).T
