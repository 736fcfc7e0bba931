"""The covariance at each new station from running sums, without recomputing the well.

The same propagation as :mod:`estimators.uncertainty.propagation`, one station at a time: when
station ``K`` arrives, the error vector ``e_{K-1}`` of the station before it is complete (its
"next" interval is now known) and joins the running sums (one 3-vector per systematic source,
one 3x3 sum for all random sources); the covariance at ``K`` adds ``e*_K``. Each station costs
the same whatever the well's length, and the result equals the batch one (a test holds them
together).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.core.sensor_model import FloatArray
from estimators.uncertainty.derivatives import interval_derivatives
from estimators.uncertainty.models import ErrorModel
from estimators.uncertainty.propagation import SourceTerms
from estimators.uncertainty.stations import Stations, SurveyReference


@dataclass(frozen=True)
class _Station:
    md_m: float
    inc_deg: float
    azi_true_deg: float
    tvd_m: float
    terms: SourceTerms  # its weights, one station
    own: FloatArray  # d(its interval)/d(its survey), (3, 3)
    is_tie_on: bool


def _project(d: FloatArray, terms: SourceTerms) -> FloatArray:
    """``d w`` for survey sources, ``w`` for position sources: ``(S, 3)``."""
    out: FloatArray = terms.w[:, 0] @ d.T
    pos = terms.on_position
    out[pos] = terms.w[pos, 0]
    return out


class IncrementalCovariance:
    """Station-by-station north-east-vertical covariance of one well under ``model``.

    ``add`` the stations in order (the first is the tie-on, where the covariance is zero);
    ``extra`` are the tabulated sources of that station (the tool's own sensor terms), the
    same codes at every station.
    """

    def __init__(self, model: ErrorModel, reference: SurveyReference) -> None:
        self.model = model
        self.reference = reference
        self._prev: _Station | None = None
        self._count = 0
        self._sums: FloatArray | None = None  # (S_systematic, 3)
        self._random = np.zeros((3, 3))

    @property
    def count(self) -> int:
        return self._count

    def add(
        self,
        md_m: float,
        inc_deg: float,
        azi_true_deg: float,
        tvd_m: float,
        extra: SourceTerms | None = None,
    ) -> FloatArray:
        """The covariance ``(3, 3)`` at this station, m^2."""
        prev = self._prev
        values = (md_m, inc_deg, azi_true_deg, tvd_m)
        if prev is None:
            arrays = [np.array([v]) for v in values]
        else:
            before = (prev.md_m, prev.inc_deg, prev.azi_true_deg, prev.tvd_m)
            arrays = [np.array([p, v]) for p, v in zip(before, values, strict=True)]
        st = Stations.build(arrays[0], arrays[1], arrays[2], arrays[3], self.reference)
        here = _one(SourceTerms.of_model(self.model, st, self.reference), len(st) - 1)
        if extra is not None:
            here = here.join(extra)
        if prev is None:
            cur = _Station(*values, here, np.zeros((3, 3)), True)
            self._sums = np.zeros((int((~here.random).sum()), 3))
        else:
            d = interval_derivatives(st, self.model.tie_on_doubling, from_tie_on=prev.is_tie_on)
            self._close(prev, d.nxt[0])
            cur = _Station(*values, here, d.own[1], False)
        self._prev = cur
        self._count += 1
        return self._covariance(cur)

    def _close(self, prev: _Station, nxt: FloatArray) -> None:
        """``e`` of the previous station, now that its next interval is known."""
        if prev.is_tie_on:
            return  # the tie-on is where the well is known: e_0 = 0
        e = _project(prev.own + nxt, prev.terms)
        rnd = prev.terms.random
        assert self._sums is not None
        self._sums += e[~rnd]
        self._random += e[rnd].T @ e[rnd]

    def _covariance(self, cur: _Station) -> FloatArray:
        assert self._sums is not None
        if cur.is_tie_on:
            return np.zeros((3, 3))
        e_star = _project(cur.own, cur.terms)
        rnd = cur.terms.random
        s = self._sums + e_star[~rnd]
        cov: FloatArray = s.T @ s + self._random + e_star[rnd].T @ e_star[rnd]
        return cov


def _one(terms: SourceTerms, k: int) -> SourceTerms:
    return SourceTerms(terms.codes, terms.propagation, terms.acts_on, terms.w[:, k : k + 1])
