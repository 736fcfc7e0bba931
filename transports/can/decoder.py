"""CAN frames of the tool (can.md, mwd.dbc) to samples, a whole block of frames at a time.

Assembly by SEQ, as can.md says: one sample is ACC_RAW, MAG_RAW and AUX carrying the same SEQ;
AUX closes it. The frames between two AUX frames form a *segment*; the AUX that ends a segment
takes, from its segment only, the latest ACC_RAW and MAG_RAW with its own SEQ. So a sample is
never assembled from two different samples: a frame left over from an earlier sample sits in an
earlier segment, or carries another SEQ (aliasing would need 16 consecutive AUX frames lost),
or arrived more than ``guard_s`` before the AUX on a live bus. Frames not used are counted
(``orphan``), an AUX that finds no partner is counted (``incomplete``), SEQ jumps between AUX
frames count the samples that never arrived (``seq_gap``; the tool clock says how many times
the 4-bit SEQ went round in a long gap, and a gap of more than ``GAP_REPORT_S`` is reported
with its length, ``gap``). A frame equal to the one of its kind before it is a repeat of the
bus or the log (``duplicate``), left out: its sample did arrive. Frames with unknown ids, wrong
lengths or values outside the DBC ranges are counted and left out; they are already in the raw
recording.

Sample time comes from the tool clock: TICK (ms modulo 65536) is unwrapped from AUX to AUX,
with the receive times deciding how many wraps a long gap holds, and anchored to the receive
time of the first complete sample's ACC_RAW frame. A memory dump, whose receive times are the
minutes of the download rather than the hours of the run, so still gets the tool's timing.
Frames are on the source's clock; what the decoder makes (samples, events, problems) is in
seconds since the run's first message: the source-clock time less the run's ``t0_s``
(:mod:`transports.decode`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from estimators.core.samples import Samples
from transports.base import (
    CAN_EFF_FLAG,
    CAN_ERR_FLAG,
    CAN_ID_MASK,
    CAN_RTR_FLAG,
    FLAG_FD,
    FrameBlock,
    RawFrame,
)
from transports.can.dbc import CanDatabase, MessageLayout, mwd_database, words_le
from transports.decode import Decoded, Event, EventKind, FrameProblem, ToolIdentity

ACC, MAG, AUX, TOOL = 0, 1, 2, 3
_NAMES = ("ACC_RAW", "MAG_RAW", "AUX", "TOOL_ID")
_VOLTS = (("V_A", "V_B", "V_C"), ("V_X", "V_Y", "V_Z"))
_AUX_SIGNALS = ("STATUS", "TEMP", "SHOCK", "TICK")
_TICK_WRAP_MS = 65536
_SEQ_MOD = 16
_MAX_CARRY = 48  # pending frames kept across blocks: 16 samples' worth
GAP_REPORT_S = 1.0  # a silence of the tool clock longer than this is a gap, told with its length


@dataclass
class _Pending:
    """ACC_RAW / MAG_RAW frames after the last AUX, carried into the next block."""

    kind: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, np.int8))
    seq: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    t_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    volts: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    index: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    def __len__(self) -> int:
        return len(self.kind)


class _Merged(NamedTuple):
    """The carried frames then a block's ACC_RAW, MAG_RAW and AUX frames, in arrival order."""

    rows: NDArray[np.intp]  # the block's rows of them
    n_pend: int  # carried frames first
    kinds: NDArray[np.int8]
    seqs: NDArray[np.int64]
    t: NDArray[np.float64]
    volts: NDArray[np.float64]  # (N, 3) of the ACC_RAW and MAG_RAW frames
    aux_vals: NDArray[np.float64]  # (4, N_AUX): STATUS, TEMP, SHOCK, TICK (TICK in counts)


# the frames of one sample on a healthy bus, in the order the tool sends them (can.md), and
# the tool's TOOL_ID after them where it sends one (once a second)
_ONE_KINDS = (ACC, MAG, AUX, TOOL)


class _OneSample(NamedTuple):
    """What the one-sample path needs of the layouts of ACC_RAW, MAG_RAW, AUX and TOOL_ID, as
    Python numbers: each frame's id and length, each signal's (shift, mask, sign half,
    little-endian, lowest and highest count), the SEQ rows, the scale and offset of the values
    read, and the rows of the tool's identity."""

    ids: list[int]
    lengths: list[int]
    signals: tuple[tuple[tuple[int, int, int, bool, int, int], ...], ...]
    seq_rows: tuple[int, ...]
    aux_rows: tuple[int, ...]  # STATUS, TEMP, SHOCK, TICK
    aux_physical: tuple[tuple[int, float, float], ...]  # STATUS, TEMP, SHOCK: row, scale, offset
    # per volts frame: (row, scale, offset) of its three volts, and whether the offsets are
    # added (the block path adds them only where one of the three is not 0: -0.0 stays -0.0)
    volts: tuple[tuple[tuple[tuple[int, float, float], ...], bool], ...]
    tool_rows: tuple[int, ...]  # SERIAL, FW_VERSION, RATE_HZ

    @classmethod
    def of(cls, layouts: Sequence[MessageLayout]) -> _OneSample | None:
        """The table for the layouts of ``_ONE_KINDS``; None where one is an extended frame
        (its id carries a flag bit: the block path takes those)."""
        if any(m.extended for m in layouts):
            return None
        rows = [{s.name: r for r, s in enumerate(m.signals)} for m in layouts]

        def physical(k: int, names: Sequence[str]) -> tuple[tuple[int, float, float], ...]:
            sig = layouts[k].signals
            return tuple((rows[k][n], sig[rows[k][n]].scale, sig[rows[k][n]].offset) for n in names)

        volts = tuple(physical(k, _VOLTS[k]) for k in (ACC, MAG))
        return cls(
            ids=[m.frame_id for m in layouts],
            lengths=[m.length for m in layouts],
            signals=tuple(
                tuple(
                    (
                        s.shift,
                        (1 << s.length) - 1,
                        1 << (s.length - 1) if s.signed else 0,
                        s.little_endian,
                        s.raw_min,
                        s.raw_max,
                    )
                    for s in m.signals
                )
                for m in layouts
            ),
            seq_rows=tuple(r["SEQ"] for r in rows[:TOOL]),
            aux_rows=tuple(rows[AUX][n] for n in _AUX_SIGNALS),
            aux_physical=physical(AUX, _AUX_SIGNALS[:3]),
            volts=tuple((v, any(offset for _, _, offset in v)) for v in volts),
            tool_rows=tuple(rows[TOOL][n] for n in ("SERIAL", "FW_VERSION", "RATE_HZ")),
        )


class CanDecoder:
    """The decoder of one CAN stream (one tool): stateful across blocks, never raises.

    ``decode_block`` is the fast path; ``decode`` takes ``RawFrame`` objects (contract of
    :mod:`transports.decode`). The result does not depend on where blocks are cut. ``t0_s``:
    the run's first message on the source's clock; every time out is seconds since it.
    """

    def __init__(
        self,
        stream: str = "",
        db: CanDatabase | None = None,
        *,
        t0_s: float,
        guard_s: float = 0.5,
        max_problems_per_kind: int = 50,
    ) -> None:
        self.stream = stream
        self.t0_s = t0_s
        self.db = db or mwd_database()
        self.guard_s = guard_s
        self.max_problems = max_problems_per_kind
        self.layouts: tuple[MessageLayout, ...] = tuple(self.db[n] for n in _NAMES)
        self._std_lut = np.full(1 << 11, -1, dtype=np.int8)
        self._ext_ids: dict[int, int] = {}
        for k, m in enumerate(self.layouts):
            if m.extended:
                self._ext_ids[m.frame_id] = k
            else:
                self._std_lut[m.frame_id] = k
        self._lengths = np.array([m.length for m in self.layouts])
        # per kind: the SEQ row and the rows of its values (volts; AUX's signals), looked up once
        self._seq_row = tuple(m.row("SEQ") if k != TOOL else -1 for k, m in enumerate(self.layouts))
        self._value_rows = tuple(
            tuple(m.row(name) for name in (_VOLTS[k] if k != AUX else _AUX_SIGNALS))
            for k, m in enumerate(self.layouts[:TOOL])
        )
        self.tool: ToolIdentity | None = None
        self._pending = _Pending()
        self._frames_seen = 0
        self._prev_aux: tuple[int, int, float] | None = None  # seq, tick, receive time
        self._cum_ms = 0  # tool clock of the last AUX, unwrapped
        self._anchor: tuple[float, int] | None = None  # receive time, tool ms
        self._problem_counts: Counter[str] = Counter()
        self._last_raw: dict[int, tuple[int, ...]] = {}  # last frame's signal counts, by kind
        self._one = _OneSample.of(self.layouts)

    # --- public -----------------------------------------------------------------------------
    def decode(self, frames: Sequence[RawFrame]) -> Decoded:
        return self.decode_block(FrameBlock.from_frames(frames)) if frames else Decoded()

    def flush(self) -> Decoded:
        out = Decoded()
        if len(self._pending):
            out.counters["orphan"] = len(self._pending)
            t = float(self._pending.t_s[0])
            at = int(self._pending.index[0])
            self._problem(
                out, t, "orphan", f"{len(self._pending)} frames with no AUX at the end", at
            )
            self._pending = _Pending()
        return out

    def decode_block(self, block: FrameBlock) -> Decoded:
        n = len(block)
        # one sample's frames, with or without the tool's TOOL_ID
        if n in (3, 4) and not len(self._pending) and self._one is not None:
            one = self._one_sample(block, self._one)
            if one is not None:
                return one
        return self._decode_frames(block)

    def _decode_frames(self, block: FrameBlock) -> Decoded:
        """The block path: any block, whatever it holds."""
        out = Decoded()
        n = len(block)
        if n == 0:
            return out
        index = (
            block.index
            if block.index is not None
            else np.arange(self._frames_seen, self._frames_seen + n, dtype=np.int64)
        )
        self._frames_seen += n
        counters: dict[str, int] = {"frames": n}
        kind = self._classify(block, index, counters, out)
        word_le = words_le(block.data)

        decoded: dict[int, tuple[NDArray[np.intp], NDArray[np.int64]]] = {}
        for k, m in enumerate(self.layouts):
            rows = np.flatnonzero(kind == k)
            if rows.size == 0:
                continue
            raw, in_range = m.raw_matrix(word_le[rows])
            ok = in_range.all(axis=0)
            if not ok.all():
                bad = np.flatnonzero(~ok)
                _add(counters, "range", bad.size)
                for r in bad[: self.max_problems]:
                    j = int(np.argmin(in_range[:, r]))
                    sig = m.signals[j]
                    value = sig.physical(raw[j, r : r + 1])[0]
                    self._problem(
                        out,
                        float(block.t_s[rows[r]]),
                        "range",
                        f"{m.name} {sig.name} = {value:g} {sig.unit} outside the DBC range",
                        int(index[rows[r]]),
                    )
                kind[rows[bad]] = -1
                rows = rows[ok]
                raw = raw[:, ok]
            decoded[k] = (rows, raw)

        self._drop_duplicates(block, index, kind, decoded, out, counters)
        if TOOL in decoded:
            self._tool_frames(block, *decoded[TOOL], out, counters)
        out.samples = self._assemble(block, index, kind, decoded, out, counters)
        _add(counters, "samples", len(out.samples))
        out.counters = {k: v for k, v in counters.items() if v}
        return out

    def _one_sample(self, block: FrameBlock, one: _OneSample) -> Decoded | None:
        """A block of one healthy sample, what a live bus hands over at every sample: ACC_RAW,
        MAG_RAW and AUX of one SEQ, in that order (and the tool's TOOL_ID after them, its
        identity unchanged), nothing carried from the block before, every signal in range,
        none a repeat, the tool clock a short step on. Decoded in plain Python to the bits the
        block path gives (the same operations on the same doubles: counts times scale plus
        offset, the tool clock's step), without its arrays. Anything else returns None before
        any state has changed, and the block path takes the block.
        """
        raws = self._one_counts(block, one)
        if raws is None:
            return None
        acc, mag, aux = raws[:TOOL]
        seq = aux[one.seq_rows[AUX]]
        if acc[one.seq_rows[ACC]] != seq or mag[one.seq_rows[MAG]] != seq:
            return None
        t_acc, t_mag, t_aux = block.t_s[:TOOL].tolist()
        if t_aux - t_acc > self.guard_s or t_aux - t_mag > self.guard_s:
            return None
        tick = aux[one.aux_rows[3]]
        if self._prev_aux is None:
            prev_seq, prev_tick, prev_t = seq - 1, tick, t_aux
        else:
            prev_seq, prev_tick, prev_t = self._prev_aux
        step = (tick - prev_tick) % _TICK_WRAP_MS
        if (t_aux - prev_t) * 1000.0 > _TICK_WRAP_MS / 2 or step > GAP_REPORT_S * 1000.0:
            return None  # a gap: the block path counts the wraps and reports it
        gaps = (seq - prev_seq - 1) % _SEQ_MOD

        self._frames_seen += len(raws)
        for k, counts in enumerate(raws[:TOOL]):
            self._last_raw[k] = counts
        cum = self._cum_ms + step
        self._cum_ms = cum
        self._prev_aux = (seq, tick, t_aux)
        if self._anchor is None:
            self._anchor = (t_acc, cum)
        t_anchor, ms0 = self._anchor
        status, temp, shock = (aux[r] * scale + offset for r, scale, offset in one.aux_physical)
        v = [
            [c[r] * scale + offset for r, scale, offset in physical]
            if add_offset
            else [c[r] * scale for r, scale, _ in physical]
            for c, (physical, add_offset) in ((acc, one.volts[ACC]), (mag, one.volts[MAG]))
        ]
        counters = {"frames": len(raws)}
        _add(counters, "tool_id", len(raws) - TOOL)
        _add(counters, "seq_gap", gaps)
        counters["samples"] = 1
        return Decoded(
            samples=Samples(
                np.array([(t_anchor + (cum - ms0) / 1000.0) - self.t0_s]),
                np.array([v[0] + v[1]]),
                np.array([temp]),
                np.array([shock]),
                np.array([status]).astype(np.uint16),
            ),
            counters=counters,
        )

    def _one_counts(self, block: FrameBlock, one: _OneSample) -> list[tuple[int, ...]] | None:
        """The signal counts of the frames of a one-sample block, each frame's as ``raw_matrix``
        makes them; None unless the frames are ACC_RAW, MAG_RAW, AUX (and TOOL_ID) with their
        lengths and no flags, every count in range, none a repeat of its kind's last, and the
        TOOL_ID the identity the tool last sent (a new one is an event of the block path)."""
        n = len(block)
        if block.can_id.tolist() != one.ids[:n] or block.dlc.tolist() != one.lengths[:n]:
            return None
        if block.flags.any():
            return None
        payload = block.data[:, :8].tobytes()
        raws = []
        for k, signals in enumerate(one.signals[:n]):
            word_le = int.from_bytes(payload[8 * k : 8 * k + 8], "little")
            word_be = int.from_bytes(payload[8 * k : 8 * k + 8], "big")
            raw = []
            for shift, mask, half, little, lo, hi in signals:
                r = ((((word_le if little else word_be) >> shift) & mask) ^ half) - half
                if not lo <= r <= hi:
                    return None  # out of range: counted and reported by the block path
                raw.append(r)
            counts = tuple(raw)
            if k != TOOL and counts == self._last_raw.get(k):
                return None  # a repeat: counted and reported by the block path
            raws.append(counts)
        if n > TOOL:
            tool, said = raws[TOOL], self.tool
            if said is None or tuple(tool[r] for r in one.tool_rows) != (
                said.serial,
                said.fw_version,
                said.rate_hz,
            ):
                return None
        return raws

    # --- steps ------------------------------------------------------------------------------
    def _problem(self, out: Decoded, t_src_s: float, what: str, detail: str, index: int) -> None:
        """A problem at a frame's source-clock time (``t_src_s``), kept on the run's time base."""
        self._problem_counts[what] += 1
        if self._problem_counts[what] <= self.max_problems:
            out.problems.append(FrameProblem(t_src_s - self.t0_s, what, detail, index))

    def _classify(
        self,
        block: FrameBlock,
        index: NDArray[np.int64],
        counters: dict[str, int],
        out: Decoded,
    ) -> NDArray[np.int8]:
        """Message kind of every frame (-1: not usable), with the unusable ones counted."""
        cid = block.can_id
        if int(cid.max()) <= 0x7FF:  # the common case: standard data frames only
            kind = self._std_lut[cid]  # a fresh array (fancy indexing copies)
        else:
            kind = self._classify_special(block, index, counters, out)
        unknown = kind < 0
        if unknown.any():
            unknown &= (cid & np.uint32(CAN_RTR_FLAG | CAN_ERR_FLAG)) == 0
            ident = cid[unknown] & np.uint32(CAN_ID_MASK | CAN_EFF_FLAG)
            _add(counters, "unknown_id", int(unknown.sum()))
            ids, counts = np.unique(ident, return_counts=True)
            for i, c in zip(ids, counts, strict=True):
                _add(counters, f"unknown_id[{_id_text(int(i))}]", int(c))
            for r in np.flatnonzero(unknown)[: self.max_problems]:
                self._problem(
                    out,
                    float(block.t_s[r]),
                    "unknown_id",
                    f"id {_id_text(int(cid[r] & np.uint32(CAN_ID_MASK | CAN_EFF_FLAG)))}",
                    int(index[r]),
                )
        known = kind >= 0
        fd = (block.flags & FLAG_FD) != 0
        wrong = known & ((block.dlc != self._lengths[np.maximum(kind, 0)]) | fd)
        if wrong.any():
            _add(counters, "dlc", int(wrong.sum()))
            for r in np.flatnonzero(wrong)[: self.max_problems]:
                m = self.layouts[kind[r]]
                self._problem(
                    out,
                    float(block.t_s[r]),
                    "dlc",
                    f"{m.name} with {block.dlc[r]} bytes{' (CAN FD)' if fd[r] else ''}, "
                    f"the DBC says {m.length}",
                    int(index[r]),
                )
            kind[wrong] = -1
        return kind

    def _classify_special(
        self,
        block: FrameBlock,
        index: NDArray[np.int64],
        counters: dict[str, int],
        out: Decoded,
    ) -> NDArray[np.int8]:
        """Kinds when the block holds extended, remote or error frames."""
        cid = block.can_id
        special = (cid & np.uint32(CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0
        ext = (cid & np.uint32(CAN_EFF_FLAG)) != 0
        ident = cid & np.uint32(CAN_ID_MASK)
        plain = ~ext & ~special & (ident <= 0x7FF)
        kind = np.where(plain, self._std_lut[np.minimum(ident, 0x7FF)], -1).astype(np.int8)
        for fid, k in self._ext_ids.items():
            kind[ext & ~special & (ident == fid)] = k
        error = (cid & np.uint32(CAN_ERR_FLAG)) != 0
        remote = ((cid & np.uint32(CAN_RTR_FLAG)) != 0) & ~error
        for what, mask, label in (
            ("error_frame", error, "error frame"),
            ("remote", remote, "remote frame"),
        ):
            if mask.any():
                _add(counters, what, int(mask.sum()))
                for r in np.flatnonzero(mask)[: self.max_problems]:
                    self._problem(out, float(block.t_s[r]), what, label, int(index[r]))
        return kind

    def _drop_duplicates(
        self,
        block: FrameBlock,
        index: NDArray[np.int64],
        kind: NDArray[np.int8],
        decoded: dict[int, tuple[NDArray[np.intp], NDArray[np.int64]]],
        out: Decoded,
        counters: dict[str, int],
    ) -> None:
        """ACC_RAW, MAG_RAW and AUX frames equal to the one of their kind before them, counted
        as ``duplicate`` and left out: a tool never sends one twice (SEQ and TICK move on), so
        it is the bus or the log that repeated it, and the sample it belongs to did arrive."""
        for k in (ACC, MAG, AUX):
            if k not in decoded or not decoded[k][0].size:  # none, or each out of range
                continue
            rows, raw = decoded[k]
            same = np.zeros(rows.size, dtype=bool)
            same[1:] = np.all(raw[:, 1:] == raw[:, :-1], axis=0)
            prev = self._last_raw.get(k)
            if prev is not None:
                same[0] = tuple(raw[:, 0].tolist()) == prev
            self._last_raw[k] = tuple(raw[:, -1].tolist())
            if not same.any():
                continue
            _add(counters, "duplicate", int(same.sum()))
            for r in np.flatnonzero(same)[: self.max_problems]:
                self._problem(
                    out,
                    float(block.t_s[rows[r]]),
                    "duplicate",
                    f"{_NAMES[k]} repeated (left out)",
                    int(index[rows[r]]),
                )
            kind[rows[same]] = -1
            decoded[k] = (rows[~same], raw[:, ~same])

    def _tool_frames(
        self,
        block: FrameBlock,
        rows: NDArray[np.intp],
        raw: NDArray[np.int64],
        out: Decoded,
        counters: dict[str, int],
    ) -> None:
        _add(counters, "tool_id", rows.size)
        m = self.layouts[TOOL]
        ident = raw[[m.row("SERIAL"), m.row("FW_VERSION"), m.row("RATE_HZ")]].T
        prev = self.tool
        prev_row = None if prev is None else np.array([prev.serial, prev.fw_version, prev.rate_hz])
        changed = np.ones(rows.size, dtype=bool)
        changed[1:] = np.any(ident[1:] != ident[:-1], axis=1)
        if prev_row is not None:
            changed[0] = bool(np.any(ident[0] != prev_row))
        for r in np.flatnonzero(changed):
            new = ToolIdentity(int(ident[r, 0]), int(ident[r, 1]), int(ident[r, 2]))
            t = float(block.t_s[rows[r]]) - self.t0_s
            old = self.tool
            data = {"serial": new.serial, "fw_version": new.fw_version, "rate_hz": new.rate_hz}
            if old is not None and (old.serial, old.fw_version) == (new.serial, new.fw_version):
                out.events.append(
                    Event(
                        t,
                        EventKind.RATE,
                        f"sample rate {old.rate_hz} -> {new.rate_hz} Hz",
                        self.stream,
                        data,
                    )
                )
            else:
                out.events.append(
                    Event(
                        t,
                        EventKind.TOOL,
                        f"tool serial {new.serial}, firmware {new.fw_version}, {new.rate_hz} Hz",
                        self.stream,
                        data,
                    )
                )
            self.tool = out.tool = new

    def _assemble(
        self,
        block: FrameBlock,
        index: NDArray[np.int64],
        kind: NDArray[np.int8],
        decoded: dict[int, tuple[NDArray[np.intp], NDArray[np.int64]]],
        out: Decoded,
        counters: dict[str, int],
    ) -> Samples:
        """Samples from this block's ACC_RAW, MAG_RAW, AUX frames and the carried ones.

        The carried frames come first, then this block's in arrival order ("merged" order).
        """
        merged = self._merge(block, kind, decoded)
        rows, n_pend, kinds, seqs, t, volts, aux_vals = merged

        is_aux = kinds == AUX
        aux = np.flatnonzero(is_aux)
        n_aux = aux.size
        last_aux = int(aux[-1]) if n_aux else -1
        keep = np.arange(last_aux + 1, kinds.size)
        self._carry(
            kinds[keep],
            seqs[keep],
            t[keep],
            volts[keep],
            self._merged_index(index, rows, keep, n_pend),
            counters,
            out,
        )
        if n_aux == 0:
            return Samples.empty()

        acc, mag = self._partners(kinds, seqs, aux)
        t_aux = t[aux]
        complete = self._complete(merged, aux, acc, mag, index, out, counters)
        n_done = int(np.count_nonzero(complete))

        cum = self._tool_clock(seqs[aux], aux_vals[3].astype(np.int64), t_aux, counters, out)
        if n_done == 0:
            return Samples.empty()
        done: NDArray[np.intp] | slice = np.flatnonzero(complete) if n_done < n_aux else slice(None)
        if self._anchor is None:
            first = int(np.argmax(complete))
            self._anchor = (float(t[acc[first]]), int(cum[first]))
        t_anchor, ms0 = self._anchor
        v = np.empty((n_done, 6))
        v[:, :3] = volts[acc[done]]
        v[:, 3:] = volts[mag[done]]
        return Samples(
            # on the source's clock first, then the run's: both as a live run always did
            (t_anchor + (cum[done] - ms0) / 1000.0) - self.t0_s,
            v,
            aux_vals[1, done],
            aux_vals[2, done],
            aux_vals[0, done].astype(np.uint16),
        )

    def _merge(
        self,
        block: FrameBlock,
        kind: NDArray[np.int8],
        decoded: dict[int, tuple[NDArray[np.intp], NDArray[np.int64]]],
    ) -> _Merged:
        """The carried frames, then this block's ACC_RAW, MAG_RAW and AUX frames."""
        pend = self._pending
        n_pend = len(pend)
        rows = np.flatnonzero(kind.view(np.uint8) <= AUX)  # -1 (not usable) reads as 255
        kinds = np.concatenate([pend.kind, kind[rows]])
        seqs = np.empty(kinds.size, dtype=np.int64)
        seqs[:n_pend] = pend.seq
        t = np.concatenate([pend.t_s, block.t_s[rows]])
        # volts of ACC_RAW / MAG_RAW frames by merged position; AUX signals per AUX
        volts = np.zeros((kinds.size, 3))
        volts[:n_pend] = pend.volts
        pos = np.full(len(kind), -1, dtype=np.intp)
        pos[rows] = np.arange(n_pend, kinds.size)
        aux_vals = np.zeros((4, 0))
        for k in (ACC, MAG, AUX):
            if k not in decoded:
                continue
            r, raw = decoded[k]
            p = pos[r]
            layout = self.layouts[k]
            seqs[p] = raw[self._seq_row[k]]
            sel = self._value_rows[k]
            if k == AUX:
                aux_vals = layout.physical_matrix(raw[list(sel)], sel)
                aux_vals[3] = raw[sel[3]]  # TICK stays in counts
            else:
                volts[p] = layout.physical_rows(raw[list(sel)].T, sel)
        return _Merged(rows, n_pend, kinds, seqs, t, volts, aux_vals)

    def _complete(
        self,
        m: _Merged,
        aux: NDArray[np.intp],
        acc: NDArray[np.intp],
        mag: NDArray[np.intp],
        index: NDArray[np.int64],
        out: Decoded,
        counters: dict[str, int],
    ) -> NDArray[np.bool_]:
        """Which AUX frames close a sample (both partners found, neither older than
        ``guard_s``); the frames left over and the samples dropped counted and reported."""
        t_aux = m.t[aux]
        complete = (acc >= 0) & (mag >= 0)
        complete &= (t_aux - m.t[np.maximum(acc, 0)] <= self.guard_s) & (
            t_aux - m.t[np.maximum(mag, 0)] <= self.guard_s
        )
        n_aux = aux.size
        n_done = int(np.count_nonzero(complete))
        _add(counters, "orphan", (int(aux[-1]) + 1 - n_aux) - 2 * n_done)
        if n_aux - n_done:
            _add(counters, "incomplete", n_aux - n_done)
            for j in np.flatnonzero(~complete)[: self.max_problems]:
                missing = [name for name, p in (("ACC_RAW", acc[j]), ("MAG_RAW", mag[j])) if p < 0]
                why = (
                    f"no {' or '.join(missing)} with SEQ {m.seqs[aux[j]]} since the previous AUX"
                    if missing
                    else "partner frames too old"
                )
                at = int(self._merged_index(index, m.rows, aux[j : j + 1], m.n_pend)[0])
                self._problem(out, float(t_aux[j]), "incomplete", f"sample dropped: {why}", at)
        return complete

    def _merged_index(
        self,
        index: NDArray[np.int64],
        rows: NDArray[np.intp],
        merged: NDArray[np.intp],
        n_pend: int,
    ) -> NDArray[np.int64]:
        """Source positions of merged rows (the carried ones' from the earlier block)."""
        out = np.empty(merged.size, dtype=np.int64)
        mine = merged >= n_pend
        out[mine] = index[rows[merged[mine] - n_pend]]
        out[~mine] = self._pending.index[merged[~mine]]
        return out

    @staticmethod
    def _partners(
        kinds: NDArray[np.int8], seqs: NDArray[np.int64], aux: NDArray[np.intp]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """For each AUX, the latest ACC_RAW and MAG_RAW of its segment with its SEQ (or -1)."""
        n_aux = aux.size
        start = np.concatenate([[0], aux[:-1] + 1])  # first merged row of each segment
        # fast path: the segment ends ... ACC_RAW, MAG_RAW, AUX of one SEQ (a healthy bus)
        a2, a1 = aux - 2, aux - 1
        regular = (
            (a2 >= start) & (kinds[np.maximum(a2, 0)] == ACC) & (kinds[np.maximum(a1, 0)] == MAG)
        )
        regular &= (seqs[np.maximum(a2, 0)] == seqs[aux]) & (seqs[np.maximum(a1, 0)] == seqs[aux])
        acc = np.where(regular, a2, -1)
        mag = np.where(regular, a1, -1)
        odd = np.flatnonzero(~regular)
        if odd.size:  # general case for the rest: latest frame of the kind and SEQ in the segment
            seg = np.cumsum(kinds == AUX) - (kinds == AUX)
            for k, found in ((ACC, acc), (MAG, mag)):
                sel = np.flatnonzero((kinds == k) & (seg < n_aux))
                best = np.full(n_aux * _SEQ_MOD, -1, dtype=np.intp)
                np.maximum.at(best, seg[sel] * _SEQ_MOD + seqs[sel], sel)
                found[odd] = best[odd * _SEQ_MOD + seqs[aux[odd]]]
        return acc, mag

    def _tool_clock(
        self,
        aux_seq: NDArray[np.int64],
        tick: NDArray[np.int64],
        t_aux: NDArray[np.float64],
        counters: dict[str, int],
        out: Decoded,
    ) -> NDArray[np.int64]:
        """Unwrapped tool time (ms) of every AUX; the samples never received counted by SEQ
        and, where the gap is longer than 16 samples (SEQ wraps), by the tool clock."""
        if self._prev_aux is None:
            prev_seq, prev_tick, prev_t = int(aux_seq[0]) - 1, int(tick[0]), float(t_aux[0])
        else:
            prev_seq, prev_tick, prev_t = self._prev_aux
        gaps = (_diff(aux_seq, prev_seq) - 1) % _SEQ_MOD
        step = _diff(tick, prev_tick) % _TICK_WRAP_MS
        dr_ms = _diff(t_aux, prev_t) * 1000.0
        long_gaps = np.flatnonzero(dr_ms > _TICK_WRAP_MS / 2)  # only there can ticks have wrapped
        if long_gaps.size:
            wraps = np.rint((dr_ms[long_gaps] - step[long_gaps]) / _TICK_WRAP_MS)
            step[long_gaps] += np.maximum(0, wraps).astype(np.int64) * _TICK_WRAP_MS
        long = step > GAP_REPORT_S * 1000.0
        period_ms = self._period_ms(step, gaps) if long.any() else None
        if period_ms is not None:
            # SEQ gives the count modulo 16, the clock how many times 16 went by; only in a
            # gap, so that a change of rate (10 Hz to a 1 kHz burst) is never taken for one
            by_time = step[long] / period_ms - 1.0
            turns = np.maximum(0, np.rint((by_time - gaps[long]) / _SEQ_MOD)).astype(np.int64)
            gaps[long] += _SEQ_MOD * turns
        _add(counters, "seq_gap", int(gaps.sum()))
        self._report_gaps(step, gaps, t_aux, counters, out)
        cum = self._cum_ms + np.cumsum(step)
        self._cum_ms = int(cum[-1])
        self._prev_aux = (int(aux_seq[-1]), int(tick[-1]), float(t_aux[-1]))
        return cum

    def _period_ms(self, step: NDArray[np.int64], gaps: NDArray[np.int64]) -> float | None:
        """The tool's sample period: its TOOL_ID rate, else the usual step between AUX."""
        if self.tool is not None and self.tool.rate_hz > 0:
            return 1000.0 / self.tool.rate_hz
        steady = step[(gaps == 0) & (step > 0)]
        return float(np.median(steady)) if steady.size else None

    def _report_gaps(
        self,
        step: NDArray[np.int64],
        gaps: NDArray[np.int64],
        t_aux: NDArray[np.float64],
        counters: dict[str, int],
        out: Decoded,
    ) -> None:
        """Every silence of the tool clock longer than ``GAP_REPORT_S``, with its length."""
        long = np.flatnonzero(step > GAP_REPORT_S * 1000.0)
        _add(counters, "gap", long.size)
        for j in long[: self.max_problems]:
            self._problem(
                out,
                float(t_aux[j]),
                "gap",
                f"no samples for {step[j] / 1000.0:.1f} s before this one "
                f"({gaps[j]} samples never received)",
                -1,
            )

    def _carry(
        self,
        kinds: NDArray[np.int8],
        seqs: NDArray[np.int64],
        t: NDArray[np.float64],
        volts: NDArray[np.float64],
        idx: NDArray[np.int64],
        counters: dict[str, int],
        out: Decoded,
    ) -> None:
        if kinds.size > _MAX_CARRY:
            dropped = kinds.size - _MAX_CARRY
            _add(counters, "orphan", dropped)
            self._problem(out, float(t[0]), "orphan", f"{dropped} frames with no AUX", int(idx[0]))
            kinds, seqs, t = kinds[-_MAX_CARRY:], seqs[-_MAX_CARRY:], t[-_MAX_CARRY:]
            volts, idx = volts[-_MAX_CARRY:], idx[-_MAX_CARRY:]
        self._pending = _Pending(kinds, seqs, t, volts, idx)


def _diff(x: NDArray[Any], before: float) -> NDArray[Any]:
    """``np.diff(x, prepend=before)``, without the copy."""
    out = np.empty_like(x)
    out[0] = x[0] - before
    np.subtract(x[1:], x[:-1], out=out[1:])
    return out


def _add(counters: dict[str, int], key: str, n: int) -> None:
    if n:
        counters[key] = counters.get(key, 0) + n


def _id_text(ident: int) -> str:
    if ident & CAN_EFF_FLAG:
        return f"0x{ident & CAN_ID_MASK:08X}"
    return f"0x{ident:03X}"
