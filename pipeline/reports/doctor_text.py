"""The doctor's verdict as text a directional driller reads in ten seconds.

Order: the verdict and what to do, the impacts, one line per sensor (status, fault,
confidence, a few words), then the evidence of every flagged sensor and the degraded survey.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence

import numpy as np

from estimators.core.sensor_model import ALL_SENSORS
from estimators.doctor.diagnosis import Diagnosis

_WIDTH = 100
_STEP = {
    "healthy": "CONTINUE",
    "degraded": "CONTINUE WITH THE DEGRADED SOLUTION",
    "failed": "PULL THE TOOL",
}


def _wrap(text: str, indent: str) -> str:
    return textwrap.fill(text, _WIDTH, initial_indent=indent, subsequent_indent=indent)


def render(
    d: Diagnosis,
    recording: str,
    serial: str | None,
    verbose: bool = False,
    station_md_m: Sequence[float] | None = None,
) -> str:
    """The verdict as text; ``station_md_m``: the measured depth of each of the diagnosis's
    stations (``d.station_t_s``), NaN where not known, shown in the station table."""
    md = list(station_md_m) if station_md_m is not None else [math.nan] * len(d.station_t_s)
    lines = []
    lines.append(f"VERDICT: {d.verdict.upper()} - {_STEP[d.verdict]}")
    lines.append(_wrap(d.next_step, "  "))
    lines.append("")
    tool = f"tool {serial}" if serial else "tool serial unknown"
    n_st = len(d.station_t_s)
    lines.append(f"{recording} ({tool}): {n_st} static station{'s' if n_st != 1 else ''}")
    lines += _events(d)
    lines.append("")
    shown_status = {
        s: j.status.upper() if j.status != "ok" else j.shown_status for s, j in d.sensors.items()
    }
    width = max(10, *(len(v) + 1 for v in shown_status.values()))
    lines.append(f"{'sensor':<7}{'status':<{width}}{'fault':<14}{'conf':>5}  summary")
    for s in ALL_SENSORS:
        j = d.sensors[s]
        lines.append(
            f"{s:<7}{shown_status[s]:<{width}}{(j.fault or '-'):<14}{j.confidence:>5.2f}  "
            f"{j.summary}"
        )
    flagged = [s for s in ALL_SENSORS if d.sensors[s].status != "ok"]
    shown = ALL_SENSORS if verbose else flagged
    if shown:
        lines.append("")
        lines.append("evidence:")
        for s in shown:
            lines.append(_wrap(f"{s}: {d.sensors[s].evidence}", "  "))
    if d.degraded is not None:
        g = d.degraded
        lines.append("")
        lines.append(f"degraded survey without {g.sensor}: {g.method}")
        lines.append(_wrap(f"breaks down: {g.breaks_down}", "  "))
        lines.append(
            f"  {'time_s':>9} {'md_m':>8} {'inc':>8} {'+-':>6} {'azi':>8} {'+-':>6} {'gtf':>6}"
            f" {'+-':>5}  holds"
        )
        for n, k in enumerate(d.degraded_stations):
            inc_only = " (inclination holds)" if g.inc_holds[n] else ""
            note = "yes" if g.holds[n] else f"NO{inc_only}"
            if g.reasons[n]:
                note += f": {g.reasons[n]}"
            ks = g.k_sigma
            lines.append(
                f"  {d.station_t_s[k]:9.1f} {_f(md[k], 2):>8} {_f(g.inc_deg[n], 3):>8}"
                f" {_f(ks * g.inc_err_deg[n], 3):>6}"
                f" {_f(g.azi_deg[n], 2):>8} {_f(ks * g.azi_err_deg[n], 2):>6}"
                f" {_f(g.gtf_deg[n], 1):>6} {_f(ks * g.gtf_err_deg[n], 1):>5}  {note}"
            )
        lines.append(f"  (+- are {g.k_sigma:g} sigma; degrees)")
    for note in d.notes:
        lines.append(_wrap(f"note: {note}", ""))
    return "\n".join(lines) + "\n"


def _events(d: Diagnosis) -> list[str]:
    """The gaps, the impacts and the stations each was judged on."""
    lines = []
    for gap in d.gaps:
        lines.append(
            f"gap: no samples for {gap.text()} (lost: counted as missing evidence, never as a "
            "change)"
        )
    if not d.impacts:
        judged = not all(j.inconclusive for j in d.sensors.values())
        lines.append(
            "no shock or jar impact found: "
            + ("sensors judged against the references" if judged else "and no reference given")
        )
    for n, imp in enumerate(d.impacts, 1):
        sat = (
            f", {'/'.join(imp.saturated)} saturated {imp.saturated_s * 1e3:.0f} ms"
            if imp.saturated
            else ""
        )
        lines.append(
            f"impact {n}: {imp.kind} at {imp.time_s:.2f} s, peak {imp.peak_g:.0f} g, "
            f"{imp.duration_s * 1e3:.0f} ms{sat}"
        )
    for ep in d.episodes:
        if ep.impacts:
            lines.append(
                f"  judged on {len(ep.before)} station(s) before and {len(ep.after)} after "
                f"{ep.t_s:.1f} s"
            )
    return lines


def _f(x: float, nd: int) -> str:
    return "-" if not np.isfinite(x) else f"{x:.{nd}f}"
