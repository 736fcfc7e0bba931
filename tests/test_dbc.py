"""The DBC as numpy: the packaged copy is the spec's, and it decodes/encodes as cantools does."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cantools
import numpy as np
import pytest

from estimators.errors import InputError
from tests.conftest import DOCS
from transports.can.dbc import CanDatabase, mwd_database, packaged_dbc_path, words

SPEC_DBC = DOCS / "mwd.dbc"  # the spec's copy (tests/test_shipped_documents.py)


def test_packaged_dbc_is_the_spec() -> None:
    assert packaged_dbc_path().read_bytes() == SPEC_DBC.read_bytes()


def _check_against_cantools(path: Path, n: int = 400) -> None:
    ours = CanDatabase.load(path)
    theirs: Any = cantools.database.load_file(str(path))
    rng = np.random.default_rng(7)
    for name, m in ours.messages.items():
        ref_msg = theirs.get_message_by_name(name)
        data = rng.integers(0, 256, (n, 8), dtype=np.uint8)
        data[:, m.length :] = 0
        le, be = words(data)
        raw, in_range = m.raw_matrix(le, be)
        phys = m.physical_matrix(raw)
        for i in range(n):
            ref: Any = ref_msg.decode(
                bytes(data[i, : m.length]), scaling=True, decode_choices=False
            )
            for j, s in enumerate(m.signals):
                assert phys[j, i] == pytest.approx(ref[s.name], abs=1e-9, rel=1e-12), (name, s.name)
                lo, hi = (
                    ref_msg.get_signal_by_name(s.name).minimum,
                    ref_msg.get_signal_by_name(s.name).maximum,
                )
                inside = lo - 1e-9 <= ref[s.name] <= hi + 1e-9
                assert bool(in_range[j, i]) == inside, (name, s.name, ref[s.name])
        # encoding the decoded values gives them back, and the bytes cantools writes
        values = {s.name: phys[j] for j, s in enumerate(m.signals)}
        enc = m.encode(values)
        le2, be2 = words(np.pad(enc, ((0, 0), (0, 8 - m.length))))
        np.testing.assert_array_equal(m.raw_matrix(le2, be2)[0], raw)
        if m.length == 8 and path == SPEC_DBC:  # the tool's frames use every bit
            np.testing.assert_array_equal(enc, data)
        for i in range(0, n, 37):
            ref_bytes = ref_msg.encode(
                {s.name: float(phys[j, i]) for j, s in enumerate(m.signals)},
                scaling=True,
                strict=False,
            )
            assert bytes(enc[i]) == ref_bytes


def test_vectorised_decode_equals_cantools_on_every_message() -> None:
    _check_against_cantools(SPEC_DBC)


def test_counts_and_values_are_cantools_to_the_bit() -> None:
    """Every signal of every message of the spec's DBC, on random payloads: the counts are
    cantools' unscaled ones exactly, and the values both ways the decoder makes them (every
    signal at once, ``physical_matrix``; a few per frame, ``physical_rows``, the volts) are
    cantools' scaled ones to the bit, sign of zero included: no tolerance."""
    ours = CanDatabase.load(SPEC_DBC)
    theirs: Any = cantools.database.load_file(str(SPEC_DBC))
    rng = np.random.default_rng(11)
    for name, m in ours.messages.items():
        ref_msg = theirs.get_message_by_name(name)
        data = rng.integers(0, 256, (500, 8), dtype=np.uint8)
        data[:5] = 0  # zero counts: +0.0, never -0.0
        data[:, m.length :] = 0
        raw, _ = m.raw_matrix(*words(data))
        every = tuple(range(len(m.signals)))
        by_signal = m.physical_matrix(raw)
        by_frame = m.physical_rows(np.ascontiguousarray(raw.T), every).T
        counts = np.array(
            [list(ref_msg.decode(bytes(d[: m.length]), scaling=False).values()) for d in data]
        ).T
        values = np.array(
            [
                [
                    float(v)
                    for v in ref_msg.decode(bytes(d[: m.length]), decode_choices=False).values()
                ]
                for d in data
            ]
        ).T
        assert [s.name for s in ref_msg.signals] == [s.name for s in m.signals]
        np.testing.assert_array_equal(raw, counts, strict=True)
        for got in (by_signal, by_frame):
            assert got.tobytes() == values.tobytes(), name


MOTOROLA_DBC = """VERSION ""
NS_ :
BS_:
BU_: A B
BO_ 256 BIG: 8 A
 SG_ U12 : 7|12@0+ (0.5,-10) [-10|2037.5] "" B
 SG_ S9 : 11|9@0- (1,0) [-256|255] "" B
 SG_ LE7 : 40|7@1+ (1,0) [0|100] "" B
 SG_ S16 : 55|16@0- (0.01,1) [-300|300] "" B
BO_ 257 SHORT: 5 A
 SG_ X : 0|20@1- (0.001,0) [-524.288|524.287] "" B
 SG_ Y : 20|12@1+ (1,0) [0|4095] "" B
"""


def test_motorola_and_short_frames_decode_as_cantools(tmp_path: Path) -> None:
    path = tmp_path / "big.dbc"
    path.write_text(MOTOROLA_DBC)
    _check_against_cantools(path)


def test_unsupported_databases_are_clear_errors(tmp_path: Path) -> None:
    path = tmp_path / "float.dbc"
    path.write_text(
        MOTOROLA_DBC.replace("SG_ LE7 : 40|7@1+", "SG_ LE7 : 32|32@1-")
        + "SIG_VALTYPE_ 256 LE7 : 1;\n"
    )
    with pytest.raises(InputError, match="LE7"):
        CanDatabase.load(path)
    with pytest.raises(InputError, match="cannot read"):
        CanDatabase.load(tmp_path / "missing.dbc")


def test_tool_messages_and_ranges_come_from_the_file() -> None:
    db = mwd_database()
    assert set(db.messages) == {"ACC_RAW", "MAG_RAW", "AUX", "TOOL_ID"}
    va = db["ACC_RAW"].signal("V_A")
    # the DBC's printed range: the extreme codes are outside it
    assert (va.raw_min, va.raw_max) == (-524287, 524286)
    vx = db["MAG_RAW"].signal("V_X")
    assert (vx.raw_min, vx.raw_max) == (-(1 << 19), (1 << 19) - 1)
    with pytest.raises(InputError, match="no message NOPE"):
        db["NOPE"]
