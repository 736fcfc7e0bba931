"""Measured depth: every survey's ``md_m`` and where it came from (``md_source``).

The tool knows no depth. Without a depth source the course-length estimate of the run's
:class:`~pipeline.runtime.context.WellDepth` stands in, labelled ``estimated``.
"""

from __future__ import annotations

import dataclasses

from pipeline.runtime.records import StreamBatch
from pipeline.runtime.stages.base import Stage


class MeasuredDepth(Stage):
    """Every survey's measured depth: station k at ``md_start_m + k * course_m``
    (``estimated``)."""

    name = "depth"

    def process(self, batch: StreamBatch) -> None:
        depth = self.ctx.depth
        batch.surveys[:] = [
            dataclasses.replace(s, md_m=depth.md_m(s.station), md_source="estimated")
            for s in batch.surveys
        ]
