"""Reading and writing calibration files (cli.md) with messages that name the file and line."""

from __future__ import annotations

import json
from pathlib import Path

from estimators.core.calibration import Calibration
from estimators.errors import CalibrationFileError
from pipeline.files.outputs import write_text


def load_calibration(path: str | Path) -> Calibration:
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CalibrationFileError("no such file", where=where) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationFileError(f"cannot read: {exc}", where=where) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationFileError(
            f"not valid JSON: {exc.msg} (column {exc.colno})", where=where, line=exc.lineno
        ) from None
    return Calibration.from_mapping(data, where=where)


def save_calibration(cal: Calibration, path: str | Path) -> None:
    """The file of cli.md, whole or not at all (:mod:`pipeline.files.outputs`)."""
    write_text(path, json.dumps(cal.to_mapping(), indent=2) + "\n")
