"""The exceptions the pipeline layer adds to those of the layers below it."""

from __future__ import annotations

from estimators.errors import InputError


class CsvFormatError(InputError):
    """A bench or survey CSV that cannot be read (missing columns, unreadable header)."""


class OverwriteError(InputError):
    """An output that is one of the command's inputs (or another output): nothing is written."""


__all__ = ["CsvFormatError", "OverwriteError"]
