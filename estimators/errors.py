"""The exceptions of the estimators layer, and the base every layer's exceptions derive from.

Every error a user can cause (a bad file, a bad frame, too little data) is an ``MwdError`` whose
string is one line naming where the problem is and what is wrong. The CLI prints that line and
exits with the command's bad-input code; it never shows a traceback for these. The transports
and the pipeline add their own (``transports.errors``, ``pipeline.errors``), each derived from
these.
"""

from __future__ import annotations


class MwdError(Exception):
    """Base of every error the project raises on purpose."""

    def __init__(self, message: str, *, where: str | None = None, line: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.where = where
        self.line = line

    def __str__(self) -> str:
        place = self.where or ""
        if self.line is not None:
            place = f"{place}:{self.line}" if place else f"line {self.line}"
        return f"{place}: {self.message}" if place else self.message


class InputError(MwdError):
    """Input that cannot be used as given (file, row, frame, argument)."""


class CalibrationFileError(InputError):
    """A calibration file that does not follow the `mwd-calibration/1` format or is implausible."""


class ReferenceValueError(InputError):
    """Reference values (gravity, field, dip, declination, site, date) that are missing or bad."""


class InsufficientDataError(MwdError):
    """Too little usable data to determine what was asked; the message says how much is needed."""


class NotConvergedError(MwdError):
    """An iterative solver stopped without meeting its convergence criterion."""


__all__ = [
    "CalibrationFileError",
    "InputError",
    "InsufficientDataError",
    "MwdError",
    "NotConvergedError",
    "ReferenceValueError",
]
