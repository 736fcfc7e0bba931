"""The ISCWSA MWD error models, Rev 4 and Rev 5, with their published magnitudes.

Each error source is a weighting function (:mod:`estimators.uncertainty.weighting`), a 1-sigma
magnitude and a propagation mode, as the ISCWSA MWD example workbooks define them (Rev 4 of
2015-03-20; Rev 5 of 2019-10-02 as corrected in revision 5.11 of the workbook, whose ``DEC-OH``
is 0.21 deg). Where a workbook's ``Model`` sheet and its error-source sheet disagree on the
propagation, the sheet that computes it is followed (Rev 5's XYM2 systematic, XYM4E random), as
its published results are. Propagation (SPE 67616, eqs 7-9):

- ``random``: independent from station to station, ``C_K = sum_{k<K} e_k e_k^T + e*_K e*_K^T``;
- ``systematic``: one value over a survey leg, ``C_K = (sum_{k<K} e_k + e*_K)(...)^T``;
- ``global``: one value over every well (systematic within a well; for clearance the ISCWSA
  common practice still adds the two wells' covariances as independent).

A source's magnitude is in the unit its weighting function expects: m/s^2 for accelerometer
biases, nT for magnetometer biases and AMIL, rad for angles, rad nT for DBH, m, 1/m or 1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Literal

from estimators.uncertainty import course_length as xcl
from estimators.uncertainty import weighting as wf
from estimators.uncertainty.weighting import Weighting

Propagation = Literal["random", "systematic", "global"]
ActsOn = Literal["survey", "position"]


@dataclass(frozen=True)
class ErrorSource:
    """One ISCWSA error source.

    Attributes
    ----------
    code : ISCWSA's code (``ABXY-TI1S``, ``DEC-U`` ...)
    weighting : ``(dD, dI, sin(I) dA)`` per unit, or a north-east-vertical vector per unit
        where ``acts_on`` is ``position`` (XCLA, XCLH)
    magnitude : 1 sigma, in the weighting function's unit
    propagation : random, systematic or global
    """

    code: str
    weighting: Weighting
    magnitude: float
    propagation: Propagation
    acts_on: ActsOn = "survey"


@dataclass(frozen=True)
class ErrorModel:
    """A named set of error sources; ``tie_on_doubling`` is Rev 5's surface tie-on rule."""

    name: str
    sources: tuple[ErrorSource, ...]
    tie_on_doubling: bool

    @property
    def codes(self) -> tuple[str, ...]:
        return tuple(s.code for s in self.sources)

    def without(self, codes: Iterable[str], name: str) -> ErrorModel:
        """The model less the named sources (which must all be in it)."""
        drop = set(codes)
        missing = drop - set(self.codes)
        if missing:
            raise KeyError(f"{self.name} has no source {', '.join(sorted(missing))}")
        return replace(
            self, name=name, sources=tuple(s for s in self.sources if s.code not in drop)
        )


def _deg(x: float) -> float:
    return math.radians(x)


# the accelerometer and magnetometer bias and scale-factor terms both revisions share
# (SPE 67616 Table 1, SPE 63275): what the tool's own model replaces
SENSOR_SOURCES: tuple[ErrorSource, ...] = (
    ErrorSource("ABXY-TI1S", wf.abxy_ti1, 0.004, "systematic"),
    ErrorSource("ABXY-TI2S", wf.abxy_ti2, 0.004, "systematic"),
    ErrorSource("ABZ", wf.abz, 0.004, "systematic"),
    ErrorSource("ASXY-TI1S", wf.asxy_ti1, 0.0005, "systematic"),
    ErrorSource("ASXY-TI2S", wf.asxy_ti2, 0.0005, "systematic"),
    ErrorSource("ASXY-TI3S", wf.asxy_ti3, 0.0005, "systematic"),
    ErrorSource("ASZ", wf.asz, 0.0005, "systematic"),
    ErrorSource("MBXY-TI1S", wf.mbxy_ti1, 70.0, "systematic"),
    ErrorSource("MBXY-TI2S", wf.mbxy_ti2, 70.0, "systematic"),
    ErrorSource("MBZ", wf.mbz, 70.0, "systematic"),
    ErrorSource("MSXY-TI1S", wf.msxy_ti1, 0.0016, "systematic"),
    ErrorSource("MSXY-TI2S", wf.msxy_ti2, 0.0016, "systematic"),
    ErrorSource("MSXY-TI3S", wf.msxy_ti3, 0.0016, "systematic"),
    ErrorSource("MSZ", wf.msz, 0.0016, "systematic"),
)
SENSOR_CODES: tuple[str, ...] = tuple(s.code for s in SENSOR_SOURCES)

_DEPTH: tuple[ErrorSource, ...] = (
    ErrorSource("DRFR", wf.dref, 0.35, "random"),
    ErrorSource("DSFS", wf.dsf, 0.00056, "systematic"),
    ErrorSource("DSTG", wf.dst, 2.5e-7, "global"),
)

ISCWSA_MWD_REV4 = ErrorModel(
    "ISCWSA MWD Rev4",
    (
        *_DEPTH,
        *SENSOR_SOURCES,
        ErrorSource("DECG", wf.az, _deg(0.36), "global"),
        ErrorSource("DECR", wf.az, _deg(0.1), "random"),
        ErrorSource("DBHG", wf.dbh, _deg(5000.0), "global"),
        ErrorSource("DBHR", wf.dbh, _deg(3000.0), "random"),
        ErrorSource("AMIL", wf.amil, 220.0, "systematic"),
        ErrorSource("SAG", wf.sag, _deg(0.2), "systematic"),
        ErrorSource("XYM1", wf.xym1, _deg(0.1), "systematic"),
        ErrorSource("XYM2", wf.xym2, _deg(0.1), "systematic"),
        ErrorSource("XYM3", wf.xym3, _deg(0.1), "systematic"),
        ErrorSource("XYM4", wf.xym4, _deg(0.1), "systematic"),
    ),
    tie_on_doubling=False,
)

ISCWSA_MWD_REV5 = ErrorModel(
    "ISCWSA MWD Rev5",
    (
        *_DEPTH,
        *SENSOR_SOURCES,
        ErrorSource("DEC-U", wf.az, _deg(0.16), "global"),
        ErrorSource("DEC-OS", wf.az, _deg(0.24), "global"),
        ErrorSource("DEC-OH", wf.az, _deg(0.21), "global"),
        ErrorSource("DEC-OI", wf.az, _deg(0.05), "global"),
        ErrorSource("DECR", wf.az, _deg(0.1), "random"),
        ErrorSource("DBH-U", wf.dbh, _deg(2350.0), "global"),
        ErrorSource("DBH-OS", wf.dbh, _deg(3359.0), "global"),
        ErrorSource("DBH-OH", wf.dbh, _deg(2840.0), "global"),
        ErrorSource("DBH-OI", wf.dbh, _deg(356.0), "global"),
        ErrorSource("DBHR", wf.dbh, _deg(3000.0), "random"),
        ErrorSource("AMIL", wf.amil, 220.0, "systematic"),
        ErrorSource("SAGE", wf.sage, _deg(0.2), "systematic"),
        ErrorSource("XYM1", wf.xym1, _deg(0.1), "systematic"),
        ErrorSource("XYM2", wf.xym2, _deg(0.1), "systematic"),
        ErrorSource("XYM3E", wf.xym3l, _deg(0.3), "random"),
        ErrorSource("XYM4E", wf.xym4l, _deg(0.3), "random"),
        ErrorSource("XCLA", xcl.xcla, 0.167, "random", acts_on="position"),
        ErrorSource("XCLH", xcl.xclh, 0.167, "random", acts_on="position"),
    ),
    tie_on_doubling=True,
)

# the command line's names for them (cli.md)
ISCWSA_MODELS: dict[str, ErrorModel] = {
    "iscwsa-mwd-rev4": ISCWSA_MWD_REV4,
    "iscwsa-mwd-rev5": ISCWSA_MWD_REV5,
}

# the tool's own model keeps everything of Rev 5 but the sensor terms, which the tool's own
# calibration and drift tracking replace (estimators.uncertainty.tool_sensors)
TOOL_BASE = ISCWSA_MWD_REV5.without(SENSOR_CODES, "tool: ISCWSA MWD Rev5 less its sensor terms")
