"""Error vectors and their propagation along the well (SPE 67616, eqs 5-9), vectorised.

For source ``i`` with 1-sigma magnitude ``sigma_i`` and weights ``w_{i,k} = dp_k/de_i``:

.. math::

    e_{i,k} = \\sigma_i \\Big(\\frac{\\partial \\Delta r_k}{\\partial p_k}
              + \\frac{\\partial \\Delta r_{k+1}}{\\partial p_k}\\Big) w_{i,k},\\qquad
    e^*_{i,K} = \\sigma_i \\frac{\\partial \\Delta r_K}{\\partial p_K} w_{i,K}

(``e`` over the intervals either side of station ``k``, ``e*`` over the one before the station
of interest ``K``). A source acting on the position (XCLA, XCLH) gives ``e = e* = sigma w``.
The covariance at ``K`` is, for a random source,
``sum_{k<K} e_k e_k^T + e*_K e*_K^T``, and for a systematic or global one
``(sum_{k<K} e_k + e*_K)(sum_{k<K} e_k + e*_K)^T``; the well's covariance is the sum over
sources (they are independent).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimators.core.sensor_model import FloatArray
from estimators.uncertainty.derivatives import IntervalDerivatives, interval_derivatives
from estimators.uncertainty.models import ActsOn, ErrorModel, Propagation
from estimators.uncertainty.stations import Stations, SurveyReference

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SourceTerms:
    """Error sources evaluated at stations: ``w`` ``(S, n, 3)``, the weights times each
    source's magnitude (survey terms ``dD, dI, sin(I) dA``, or position vectors)."""

    codes: tuple[str, ...]
    propagation: tuple[Propagation, ...]
    acts_on: tuple[ActsOn, ...]
    w: FloatArray

    @classmethod
    def of_model(cls, model: ErrorModel, st: Stations, ref: SurveyReference) -> SourceTerms:
        n = len(st)
        w = np.empty((len(model.sources), n, 3))
        for j, s in enumerate(model.sources):
            w[j] = s.magnitude * s.weighting(st, ref)
        return cls(
            model.codes,
            tuple(s.propagation for s in model.sources),
            tuple(s.acts_on for s in model.sources),
            w,
        )

    def join(self, other: SourceTerms) -> SourceTerms:
        return SourceTerms(
            self.codes + other.codes,
            self.propagation + other.propagation,
            self.acts_on + other.acts_on,
            np.concatenate([self.w, other.w], axis=0),
        )

    @property
    def random(self) -> BoolArray:
        return np.array([p == "random" for p in self.propagation], dtype=bool)

    @property
    def on_position(self) -> BoolArray:
        return np.array([a == "position" for a in self.acts_on], dtype=bool)


@dataclass(frozen=True)
class ErrorVectors:
    """``e`` and ``e*`` of every source at every station, ``(S, n, 3)`` north-east-vertical."""

    terms: SourceTerms
    e: FloatArray
    e_star: FloatArray


def apply(d: FloatArray, w: FloatArray) -> FloatArray:
    """``d_k w_{s,k}`` for every source and station: ``d`` ``(n, 3, 3)``, ``w`` ``(S, n, 3)``
    (a batched matmul: numpy's einsum is several times slower on these shapes)."""
    out: FloatArray = np.matmul(d, w.transpose(1, 2, 0)).transpose(2, 0, 1)
    return out


def outer_sum(a: FloatArray) -> FloatArray:
    """``sum_s a_s a_s^T`` at every station: ``a`` ``(S, n, 3)`` -> ``(n, 3, 3)``."""
    out: FloatArray = np.matmul(a.transpose(1, 2, 0), a.transpose(1, 0, 2))
    return out


def error_vectors(terms: SourceTerms, d: IntervalDerivatives) -> ErrorVectors:
    """SPE 67616 eqs (5), (6) for every source and station."""
    e = apply(d.own + d.nxt, terms.w)
    e_star = apply(d.own, terms.w)
    pos = terms.on_position
    if pos.any():
        e[pos] = terms.w[pos]
        e_star[pos] = terms.w[pos]
    e[:, 0] = 0.0  # the tie-on is where the well is known
    e_star[:, 0] = 0.0
    return ErrorVectors(terms, e, e_star)


def _before(cumulative: FloatArray) -> FloatArray:
    """Sums over ``k < K`` from sums over ``k <= K`` (axis 1)."""
    out = np.zeros_like(cumulative)
    out[:, 1:] = cumulative[:, :-1]
    return out


def systematic_sums(v: ErrorVectors) -> FloatArray:
    """``sum_{k<K} e_k + e*_K`` of the systematic and global sources ``(S_s, n, 3)``."""
    sys_ = ~v.terms.random
    return _before(np.cumsum(v.e[sys_], axis=1)) + v.e_star[sys_]


def source_covariances(v: ErrorVectors) -> FloatArray:
    """Every source's covariance at every station, ``(S, n, 3, 3)`` in m^2."""
    out = np.empty((*v.e.shape, 3))
    rnd = v.terms.random
    sums = systematic_sums(v)
    out[~rnd] = np.einsum("sni,snj->snij", sums, sums)
    er, es = v.e[rnd], v.e_star[rnd]
    out[rnd] = _before(np.cumsum(np.einsum("sni,snj->snij", er, er), axis=1)) + np.einsum(
        "sni,snj->snij", es, es
    )
    return out


def total_covariance(v: ErrorVectors) -> FloatArray:
    """The well's covariance at every station, ``(n, 3, 3)``: the sum over sources, without
    forming each source's."""
    rnd = v.terms.random
    random_steps = np.cumsum(outer_sum(v.e[rnd]), axis=0)
    total: FloatArray = (
        outer_sum(systematic_sums(v)) + _before(random_steps[None])[0] + outer_sum(v.e_star[rnd])
    )
    return total


def evaluate(
    model: ErrorModel,
    st: Stations,
    ref: SurveyReference,
    extra: Sequence[SourceTerms] = (),
) -> ErrorVectors:
    """The model's error vectors over a whole well, with any tabulated sources added."""
    terms = SourceTerms.of_model(model, st, ref)
    for more in extra:
        terms = terms.join(more)
    return error_vectors(terms, interval_derivatives(st, model.tie_on_doubling))


def position_covariance(
    model: ErrorModel,
    st: Stations,
    ref: SurveyReference,
    extra: Sequence[SourceTerms] = (),
) -> FloatArray:
    """The north-east-vertical covariance ``(n, 3, 3)`` at every station of one well."""
    return total_covariance(evaluate(model, st, ref, extra))
