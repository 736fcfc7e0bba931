"""Position uncertainty and clearance in the monitor's rerun recording (``--offsets``).

Per survey, three log calls, each a batch (called by :mod:`pipeline.runtime.sinks.rerun_log`
at the survey's time):

- ``/well/uncertainty/iscwsa`` and ``/well/uncertainty/tool``: the ellipsoid of every station
  so far (``Ellipsoids3D``), the generic ISCWSA model's and the tool's own, told apart by colour
  and labelled, at ``k`` sigma (the separation rule's 3.5): two wells' ellipsoids touch where
  the separation factor is about 1. In the well frame of the path (north, east, down from the
  first station);
- ``/clearance/sf``: the separation factor to each offset well, then the warning and critical
  lines (1.5, 1.0), one series each, on the ``md`` timeline (whole metres) as well as on time:
  choose ``md`` in the time panel to see them against measured depth.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
from scipy.spatial.transform import Rotation

from estimators.core.sensor_model import FloatArray
from pipeline.runtime.context import ClearanceSettings, RunContext
from pipeline.runtime.records import ClearanceRow
from pipeline.runtime.sinks import rerun_blueprint as bp
from pipeline.runtime.stages.clearance import CRITICAL_SF, WARNING_SF

ISCWSA_RGBA = (120, 170, 255, 110)
TOOL_RGBA = (255, 170, 50, 170)
WARNING_RGB = (240, 150, 40)
CRITICAL_RGB = (225, 65, 60)
OFFSET_RGB = [(90, 200, 90), (180, 100, 220), (60, 200, 200), (230, 90, 90), (200, 200, 90)]


def ellipsoid_axes(cov_nev: FloatArray, scale: float) -> tuple[FloatArray, FloatArray]:
    """Half sizes ``(3,)`` (``scale`` sigma, m) and the quaternion ``(x, y, z, w)`` turning the
    ellipsoid's axes onto the eigenvectors of ``cov_nev``."""
    var, V = np.linalg.eigh(cov_nev)
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]  # a rotation, not a reflection
    quat: FloatArray = Rotation.from_matrix(V).as_quat()
    return scale * np.sqrt(np.maximum(var, 0.0)), quat


class ClearanceView:
    """One tool's ellipsoids and separation factors (see the module docstring)."""

    def __init__(self, rec: rr.RecordingStream, ctx: RunContext, cs: ClearanceSettings) -> None:
        self.rec = rec
        self.settings = cs
        self.origin_tvd_m = ctx.depth.md_start_m  # the path's frame starts at the first station
        self.ellipsoids: dict[str, list[tuple[FloatArray, FloatArray, FloatArray, str]]] = {
            "iscwsa": [],
            "tool": [],
        }

    def start(self) -> None:
        wells = list(self.settings.offsets)
        colors = [OFFSET_RGB[k % len(OFFSET_RGB)] for k in range(len(wells))]
        self.rec.log(
            bp.SF,
            rr.SeriesLines(
                colors=[*colors, WARNING_RGB, CRITICAL_RGB],
                names=[*wells, f"warning {WARNING_SF:g}", f"critical {CRITICAL_SF:g}"],
                widths=[2.0] * len(wells) + [1.0, 1.0],
            ),
            static=True,
        )

    def survey(self, station: int, row: ClearanceRow) -> None:
        """The new station's ellipsoids and separation factors (the survey's time is set)."""
        k = self.settings.rule.k
        centre = row.position_m - np.array([0.0, 0.0, self.origin_tvd_m])
        generic = row.model if row.model != "tool" else "iscwsa-mwd-rev5"
        for name, cov, label in (
            ("iscwsa", row.iscwsa_cov_nev, f"{generic}, {k:g} sigma"),
            ("tool", row.tool_cov_nev, f"the tool's own, {k:g} sigma"),
        ):
            if cov is not None:
                half, quat = ellipsoid_axes(cov, k)
                self.ellipsoids[name].append((centre, half, quat, f"{station}: {label}"))
        for name, rgba in (("iscwsa", ISCWSA_RGBA), ("tool", TOOL_RGBA)):
            shown = self.ellipsoids[name]
            if not shown:
                continue
            self.rec.log(
                f"{bp.UNCERTAINTY}/{name}",
                rr.Ellipsoids3D(
                    centers=np.array([e[0] for e in shown]),
                    half_sizes=np.array([e[1] for e in shown]),
                    quaternions=np.array([e[2] for e in shown]),
                    colors=[rgba] * len(shown),
                    labels=[e[3] for e in shown],
                    show_labels=False,
                ),
            )
        if row.offsets:
            self.rec.set_time(bp.MD, sequence=round(row.md_m))
            sf = [o.sf for o in row.offsets]
            self.rec.log(bp.SF, rr.Scalars([*sf, WARNING_SF, CRITICAL_SF]))
            self.rec.disable_timeline(bp.MD)  # the rest of the recording is on time
