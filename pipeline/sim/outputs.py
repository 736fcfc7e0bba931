"""Writers that turn a simulated run into files, by name.

Each writer takes the run and an output folder and returns the paths it wrote. Transports add
their own (CAN logs, MCAP, mud-pulse) with :func:`register`, so ``pipeline simulate --outputs``
offers whatever is installed. Every file is written whole or not at all, through a temporary
renamed into place (:mod:`pipeline.files.outputs`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from estimators.core.calibration import Calibration
from estimators.core.sensor_model import FloatArray
from pipeline.files.bench_csv import write_columns
from pipeline.files.calibration_file import save_calibration
from pipeline.files.outputs import replacing_path, write_text
from pipeline.sim import mudpulse
from pipeline.sim.run import SimulatedRun

Writer = Callable[[SimulatedRun, Path], list[Path]]
WRITERS: dict[str, Writer] = {}
DEFAULT_OUTPUTS = ("stations", "truth", "cal")


def register(name: str) -> Callable[[Writer], Writer]:
    def deco(fn: Writer) -> Writer:
        WRITERS[name] = fn
        return fn

    return deco


@register("stations")
def write_stations(run: SimulatedRun, folder: Path) -> list[Path]:
    """``stations.csv``: each static station averaged over its dwell, bench-csv columns."""
    v, temp = run.station_means()
    cols: dict[str, FloatArray | Sequence[object]] = {
        "station": [s.station for s in run.stations],
        "time_s": np.array([s.t_mid_s for s in run.stations]),
        "md_m": np.array([s.md_m for s in run.stations]),
        "temp_c": temp,
    }
    for j, name in enumerate(("v_a", "v_b", "v_c", "v_x", "v_y", "v_z")):
        cols[name] = v[:, j]
    path = folder / "stations.csv"
    with replacing_path(path) as tmp:
        write_columns(tmp, cols)
    return [path]


@register("truth")
def write_truth(run: SimulatedRun, folder: Path) -> list[Path]:
    """``truth.json``: scenario, reference, attitude and coefficients per station, events."""
    path = folder / "truth.json"
    write_text(path, json.dumps(run.truth_mapping(), indent=1) + "\n")
    return [path]


@register("cal")
def write_cals(run: SimulatedRun, folder: Path) -> list[Path]:
    """``cal_true.json`` (the tool at the start of the run) and ``cal_nominal.json``."""
    true_path, nominal_path = folder / "cal_true.json", folder / "cal_nominal.json"
    save_calibration(run.tool.calibration(), true_path)
    nominal = replace(
        Calibration.nominal(), extra={"serial": str(run.tool.serial), "source": "nominal"}
    )
    save_calibration(nominal, nominal_path)
    return [true_path, nominal_path]


@register("raw")
def write_raw(run: SimulatedRun, folder: Path) -> list[Path]:
    """``samples.npz``: every raw sample (t_s, v, temp_c, shock_g, status), and the tool's
    serial (what CAN TOOL_ID frames carry) so a reader can check the calibration against it."""
    path = folder / "samples.npz"
    s = run.samples
    with replacing_path(path) as tmp:
        np.savez_compressed(
            tmp,
            t_s=s.t_s,
            v=s.v,
            temp_c=s.temp_c,
            shock_g=s.shock_g,
            status=s.status,
            serial=np.array(str(run.tool.serial)),
            format=np.array("mwd-samples/1"),
        )
    return [path]


def write_outputs(
    run: SimulatedRun, folder: Path, names: tuple[str, ...] = DEFAULT_OUTPUTS
) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name in names:
        written += WRITERS[name](run, folder)
    return written


@register("mudpulse")
def write_mudpulse(run: SimulatedRun, folder: Path) -> list[Path]:
    """``mudpulse.npz``: standpipe pressure of the mud-pulse telemetry; ``mudpulse_truth.json``."""
    return mudpulse.write_mudpulse(run, folder)


# writers of the transports (CAN logs, MCAP): imported here so that they register
