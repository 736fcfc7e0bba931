"""The run recorded to MCAP: raw frames first (as a raw tap), derived channels beside them.

Derived channels (JSON schema, JSON messages; Foxglove plots any numeric field):

- ``/samples/<stream>``: one message per ``samples_period_s`` (10 s) of samples: their means
  (volts, temperature), the largest shock and the OR of the status words: a plot-ready view of
  a long run; the exact samples are always recomputable from the raw channels.
- ``/surveys/<stream>``: every survey (and every revision of one), all its fields.
- ``/drift/<stream>``: where drift tracking ran, per survey (and revision): the state (bias
  mG / nT, scale factor ppm per sensor), its 1-sigma, NIS, and accepted / rejected / frozen.
- ``/events``: tool identity and rate changes, surveys, warnings (one line of text each).
- ``/wits/<stream>`` (a raw channel, recorded first like the others): the rig's WITS lines
  exactly as received, where the run had a depth feed; ``mwd.depth`` metadata says how to read
  them (sensor offset, UTC offset, units).
- ``/problems/<stream>``: per decoding step that had bad frames, the counts and the first
  few descriptions.

The file's metadata records the command, the source and the calibration, and the BHA changes
the run was told of (``mwd.bha``: a replay takes them again, :func:`recorded_bha_changes`); its
summary carries the run's totals (``mwd.summary`` metadata at the end).

A live run's file (``live``: monitor, record) is written in place while the run goes on,
flushed every ``flush_interval_s`` (a kill -9 loses at most that much, and ``pipeline recover``
saves the rest): at the live source's quiet moment before the flush is due, not on a frame, and
on a frame only where no quiet moment came in time (:mod:`pipeline.runtime.sinks.quiet`); a
replay's is written to a temporary beside it and renamed into place when it is closed
(:mod:`pipeline.files.outputs`): whole, or the old file left as it was.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from estimators.core.samples import FLOW, Samples
from estimators.drift.tracker import tracked_columns
from pipeline import __version__
from pipeline.files.outputs import PendingFile
from pipeline.runtime.context import BhaChange, RunContext
from pipeline.runtime.records import CLEARANCE_COLUMNS, RunSummary, StreamBatch
from pipeline.runtime.sinks.base import Sink
from pipeline.runtime.sinks.quiet import Periodic
from transports.base import Item
from transports.errors import RecordingError
from transports.mcap.recorder import McapRecorder

_NUM = {"type": ["number", "null"]}

SAMPLES_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.SamplePeriod",
    "description": "A period of raw samples of one stream, averaged (volts, degC, g).",
    "type": "object",
    "properties": {
        "stream": {"type": "string"},
        "time_s": {
            "type": "number",
            "description": "start of the period, s since the first message",
        },
        "n": {"type": "integer", "description": "samples in the period"},
        **{f"v_{c}": {**_NUM, "description": f"mean V_{c.upper()}, V"} for c in "abcxyz"},
        "temp_c": {**_NUM, "description": "mean temperature, degC"},
        "shock_max_g": {**_NUM, "description": "largest shock peak, g"},
        "status": {"type": "integer", "description": "OR of the status words"},
        "flow": {"type": "boolean", "description": "pumps on during the period"},
    },
    "required": ["stream", "time_s", "n"],
}

_SURVEY_NUMBERS = (
    "inc_deg",
    "azi_deg",
    "gtf_deg",
    "mtf_deg",
    "gl_g",
    "hl_nt",
    "dip_deg",
    "temp_c",
    "inc_bench_deg",
    "azi_bench_deg",
    "azi_true_deg",
    "t_start_s",
    "t_end_s",
    "shock_max_g",
    "md_m",
)

SURVEY_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.Survey",
    "description": "One surveyed station (bench-csv.md columns, vectors, QC). Angles deg, "
    "G in g, H in nT, times s since the first message. A higher `revision` supersedes.",
    "type": "object",
    "properties": {
        "station": {"type": "integer"},
        "stream": {"type": "string"},
        "time_s": {"type": "number"},
        **dict.fromkeys(_SURVEY_NUMBERS, _NUM),
        **{
            k: {"type": "array", "items": _NUM}
            for k in ("G", "H", "G_bench", "H_bench", "v", "v_std")
        },
        "n_samples": {"type": "integer"},
        "status": {"type": "integer"},
        "qc": {"type": "string"},
        "qc_flags": {"type": "object"},
        "source": {"type": "string"},
        "md_source": {
            "type": "string",
            "enum": ["wits", "input", "estimated", ""],
            "description": "where md_m (the sensor's measured depth, m) came from",
        },
        "note": {"type": "string"},
        "solution": {
            "type": "string",
            "description": "the solution the survey is (the doctor's verdict after an impact): "
            "full, without X, corrected B +4.1 mg",
        },
        "revision": {"type": "integer"},
        "shot": {
            "type": "integer",
            "description": "with --second-shots: which shot at its depth the station is (1, 2)",
        },
        "pair": {
            "type": "string",
            "enum": ["accepted", "rejected", "frozen", ""],
            "description": "a second shot's pair with the shot before it, as the tracker took it",
        },
        "pair_nis": _NUM,
    },
    "required": ["station", "stream", "time_s", "qc"],
}

DRIFT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.DriftState",
    "description": "The drift tracker after one station: deviations from the bench calibration "
    "(b_* in mG or nT, sf_*_ppm), with --soft-iron the BHA's soft iron (si_axial_ppm, "
    "si_cross_ppm), with --reference-offsets the references' offsets (ref_g_mg, ref_field_nt, "
    "ref_dip_deg), their 1-sigma (*_sigma), NIS; revision 1 is RTS-smoothed.",
    "type": "object",
    "properties": {
        "station": {"type": "integer"},
        "stream": {"type": "string"},
        "time_s": {"type": "number"},
        "drift": {"type": "string", "enum": ["accepted", "rejected", "frozen"]},
        "drift_reason": {"type": "string"},
        "nis": _NUM,
        "revision": {"type": "integer"},
    },
    "additionalProperties": _NUM,
    "required": ["station", "stream", "time_s", "drift"],
}

CLEARANCE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.Clearance",
    "description": "Position uncertainty and clearance at one station (--offsets): north, east, "
    "TVD (m), the north-east-vertical covariance (m^2, row-major 3x3) of the generic ISCWSA model "
    "and of the tool's own, and the ISCWSA separation factor to each offset well with its closest "
    "point; a higher `revision` supersedes.",
    "type": "object",
    "properties": {
        "station": {"type": "integer"},
        "stream": {"type": "string"},
        "time_s": {"type": "number"},
        "revision": {"type": "integer"},
        "md_m": _NUM,
        "model": {"type": "string"},
        "sf_well": {"type": ["string", "null"]},
        "iscwsa_cov_nev": {"type": "array", "items": _NUM},
        "tool_cov_nev": {"type": ["array", "null"], "items": _NUM},
        "offsets": {"type": "array", "items": {"type": "object"}},
    },
    "additionalProperties": _NUM,
    "required": ["station", "stream", "time_s", "md_m", "offsets"],
}

EVENT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.Event",
    "description": "Something that happened: tool identity, rate change, survey, warning.",
    "type": "object",
    "properties": {
        "time_s": {"type": "number"},
        "stream": {"type": "string"},
        "kind": {"type": "string"},
        "text": {"type": "string"},
        "data": {"type": "object"},
    },
    "required": ["time_s", "kind", "text"],
}

PROBLEMS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mwd.FrameProblems",
    "description": "Frames of one decoding step that could not be used (they are in /raw).",
    "type": "object",
    "properties": {
        "time_s": {"type": "number"},
        "stream": {"type": "string"},
        "counts": {"type": "object", "additionalProperties": {"type": "integer"}},
        "first": {"type": "array", "items": {"type": "string"}},
    },
    "required": ["time_s", "stream", "counts"],
}

_PROBLEM_KEYS = (
    "unknown_id",
    "dlc",
    "range",
    "incomplete",
    "orphan",
    "seq_gap",
    "garbage",
    "truncated",
    "damaged",
    "unreadable",
    "error_frame",
    "remote",
    "crc",
    "timing",
    "invalid",
)


# the pieces of an open sample period joined into one every so many (a live run's 10 s at
# 100 Hz come as 1,000 one-sample batches: joined all at once when the period ends, 1 to 5 ms
# on one frame; joined at every batch, the period so far copied each time)
_JOIN_PIECES = 64


def _topic(base: str, stream: str) -> str:
    return f"{base}/{stream}" if stream else base


BHA_METADATA = "mwd.bha"


def _bha_mapping(changes: tuple[BhaChange, ...]) -> dict[str, str]:
    """``mwd.bha``: each change as ``--bha-change`` takes it (``at`` exactly, then its unit)."""
    return {"changes": " ".join(f"{c.at!r}{c.unit}" for c in changes)}


def recorded_bha_changes(path: Path) -> tuple[BhaChange, ...]:
    """The BHA changes an MCAP recording's run was told of (its ``mwd.bha``); none for another
    file, or one that cannot be read (the replay says what is wrong with it)."""
    if path.suffix.lower() != ".mcap":
        return ()
    from mcap.exceptions import McapError  # noqa: PLC0415
    from mcap.reader import make_reader  # noqa: PLC0415

    try:
        with path.open("rb") as f:
            meta = next(
                (m.metadata for m in make_reader(f).iter_metadata() if m.name == BHA_METADATA),
                {},
            )
    except (McapError, OSError, ValueError):
        return ()
    words = meta.get("changes", "").split()
    return tuple(BhaChange(float(w[:-1]), "s" if w.endswith("s") else "m") for w in words)


def told_bha_changes(
    given: list[tuple[float, str]], recording: Path
) -> tuple[tuple[BhaChange, ...], str | None]:
    """The BHA changes a replayed run is told of: those given (``--bha-change``), else those the
    recorded run was told of; and, for the latter, a line saying so (None: nothing to say)."""
    if given:
        return tuple(BhaChange(at, "s" if unit == "s" else "m") for at, unit in given), None
    recorded = recorded_bha_changes(recording)
    if not recorded:
        return (), None
    told = ", ".join(c.text for c in recorded)
    return recorded, f"{recording}: the recorded run's {told} (--bha-change overrides)"


class McapSink(Sink):
    """Records a run: ``record`` (raw tap) first, then the derived channels as batches pass."""

    def __init__(
        self,
        path: str | Path,
        *,
        live: bool = True,
        flush_interval_s: float = 2.0,
        samples_period_s: float = 10.0,
    ) -> None:
        self.samples_period_s = samples_period_s
        self.path = Path(path)
        self._pending: PendingFile | None = None
        if live:
            self.recorder = McapRecorder(path, flush_interval_s=flush_interval_s)
        else:  # flushed only when closed: a replay's file is the same bytes each time
            try:
                self._pending = PendingFile(path, open_file=False)
            except OSError as exc:
                raise RecordingError(
                    f"cannot write the recording: {exc.strerror}", where=str(path)
                ) from None
            self.recorder = McapRecorder(self._pending.temp, flush_interval_s=None)
        self._flush = Periodic(flush_interval_s)
        # per stream, the samples of the period still open, in the pieces they came in, and
        # that period where they all lie in one (a live run's sample a batch is only appended)
        self._carry: dict[str, list[Samples]] = {}
        self._carry_period: dict[str, int] = {}

    # raw tap
    def record(self, items: list[Item]) -> None:
        self.recorder.record(items)

    def open(self, ctx: RunContext) -> None:
        meta = {
            "command": ctx.command,
            "source": ctx.source,
            "pipeline_version": __version__,
            "live": str(ctx.live).lower(),
        }
        self.recorder.add_metadata("mwd.run", meta)
        if ctx.depth.feed is not None:  # how to read the /wits/ lines again (a replay's defaults)
            self.recorder.add_metadata("mwd.depth", ctx.depth.feed_settings())
        if ctx.drift.bha_changes:  # facts of the run, as its depths: a replay takes them again
            self.recorder.add_metadata(BHA_METADATA, _bha_mapping(ctx.drift.bha_changes))
        if ctx.calibration is not None:
            self.recorder.add_metadata(
                "mwd.calibration",
                {"json": json.dumps(ctx.calibration.to_mapping(), sort_keys=True)},
            )
        self._ctx = ctx

    def _abs(self, time_s: float) -> float:
        return (self._ctx.t0_s or 0.0) + time_s

    def _periods(self, stream: str, samples: Samples, final: bool) -> None:
        period = self._carry_period.get(stream)
        if period is not None and len(samples) and not final:
            t_s = samples.t_s
            first = math.floor(float(t_s.min()) / self.samples_period_s)
            last = math.floor(float(t_s.max()) / self.samples_period_s)
            if first == last == period:  # the open period goes on: nothing to join yet
                pieces = self._carry[stream]
                pieces.append(samples)
                if len(pieces) >= _JOIN_PIECES:  # so that closing the period joins few
                    self._carry[stream] = [Samples.concatenate(pieces)]
                return
        pieces = self._carry.pop(stream, [])
        self._carry_period.pop(stream, None)
        s = Samples.concatenate([*pieces, samples]) if pieces else samples
        if len(s) == 0:
            return
        sec = np.floor(s.t_s / self.samples_period_s).astype(np.int64)
        done = len(s) if final else int(np.searchsorted(sec, sec[-1], side="left"))
        if done < len(s):
            self._carry[stream] = [s.select(slice(done, None))]
            rest = sec[done:]
            if rest.min() == rest.max():
                self._carry_period[stream] = int(rest[0])
        if done == 0:
            return
        sec, s = sec[:done], s.select(slice(0, done))
        starts = np.flatnonzero(np.concatenate([[True], sec[1:] != sec[:-1]]))
        counts = np.diff(np.append(starts, done))
        v = np.add.reduceat(s.v, starts, axis=0) / counts[:, None]
        temp = np.add.reduceat(s.temp_c, starts) / counts
        shock = np.maximum.reduceat(s.shock_g, starts)
        status = np.bitwise_or.reduceat(s.status, starts).tolist()
        name = json.dumps(stream)
        rows = zip(
            sec[starts].tolist(),
            counts.tolist(),
            v.tolist(),
            temp.tolist(),
            shock.tolist(),
            status,
            strict=True,
        )
        for t_int, n, vk, tk, sk, st in rows:
            t = float(t_int) * self.samples_period_s
            msg = (
                f'{{"stream":{name},"time_s":{t!r},"n":{n},'
                f'"v_a":{vk[0]!r},"v_b":{vk[1]!r},"v_c":{vk[2]!r},'
                f'"v_x":{vk[3]!r},"v_y":{vk[4]!r},"v_z":{vk[5]!r},'
                f'"temp_c":{tk!r},"shock_max_g":{sk!r},'
                f'"status":{st},"flow":{"true" if st & FLOW else "false"}}}'
            )
            self.recorder.write_json(
                _topic("/samples", stream), SAMPLES_SCHEMA, self._abs(t), msg.encode()
            )

    def write(self, batch: StreamBatch) -> None:
        if len(batch.samples) or batch.final:
            self._periods(batch.stream, batch.samples, batch.final)
        for s in batch.surveys:
            doc = s.to_json()
            self.recorder.write_json(
                _topic("/surveys", s.stream), SURVEY_SCHEMA, self._abs(s.time_s), doc
            )
            if s.drift is not None:
                states = tracked_columns(s.drift.x.size)
                keys = ("station", "stream", "time_s", "revision", *states)
                self.recorder.write_json(
                    _topic("/drift", s.stream),
                    DRIFT_SCHEMA,
                    self._abs(s.time_s),
                    {k: doc[k] for k in keys},
                )
            if s.clearance is not None:
                keys = ("station", "stream", "time_s", "revision", *CLEARANCE_COLUMNS)
                self.recorder.write_json(
                    _topic("/clearance", s.stream),
                    CLEARANCE_SCHEMA,
                    self._abs(s.time_s),
                    {**{k: doc[k] for k in keys}, **s.clearance.to_json()},
                )
        for e in batch.events:
            self.recorder.write_json(
                "/events",
                EVENT_SCHEMA,
                self._abs(e.t_s),
                {
                    "time_s": e.t_s,
                    "stream": e.stream,
                    "kind": str(e.kind),
                    "text": e.text,
                    "data": dict(e.data),
                },
            )
        counts = {k: v for k, v in batch.counters.items() if k.split("[")[0] in _PROBLEM_KEYS}
        if counts:
            t = batch.problems[0].t_s if batch.problems else 0.0
            self.recorder.write_json(
                _topic("/problems", batch.stream),
                PROBLEMS_SCHEMA,
                self._abs(t),
                {
                    "time_s": t,
                    "stream": batch.stream,
                    "counts": counts,
                    "first": [f"{p.what}: {p.detail}" for p in batch.problems[:10]],
                },
            )
        self.recorder.maybe_flush()  # overdue: no quiet moment came in time

    def tick(self) -> None:
        """A quiet moment: a live file's flush, where waiting for the next quiet moment would
        take it past ``flush_interval_s`` (:class:`Periodic`)."""
        if self.recorder.flush_interval_s is not None and self._flush.at_quiet(
            self.recorder.since_flush_s
        ):
            self.recorder.flush()

    def close(self, summary: RunSummary) -> None:
        for stream in list(self._carry):
            self._periods(stream, Samples.concatenate(self._carry.pop(stream)), True)
        totals = {k: str(v) for k, v in sorted(summary.totals.items())}
        self.recorder.add_metadata(
            "mwd.summary",
            {"frames": str(summary.frames), "surveys": str(len(summary.surveys)), **totals},
        )
        self.recorder.close()
        if self._pending is not None:
            if summary.failed:
                self._pending.discard()
            else:
                self._pending.commit()
