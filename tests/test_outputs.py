"""Outputs written safely (pipeline.files.outputs): never over an input, never half a file."""

from __future__ import annotations

import gzip
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import OverwriteError
from pipeline.files.outputs import (
    PendingFile,
    refuse_overwrite,
    replacing,
    replacing_path,
    same_file,
    write_text,
)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def test_same_file_sees_through_relative_paths_symlinks_and_hard_links(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    x = tmp_path / "x.mcap"
    x.write_bytes(b"recording")
    (tmp_path / "link.mcap").symlink_to(x)
    os.link(x, tmp_path / "hard.mcap")
    (tmp_path / "sub").mkdir()
    assert same_file("./x.mcap", "x.mcap")
    assert same_file("sub/../x.mcap", x)
    assert same_file("link.mcap", "x.mcap")
    assert same_file("hard.mcap", "x.mcap")  # only the inode can say so
    assert same_file("new.csv", "./new.csv")  # neither exists yet
    assert not same_file("x.mcap", "y.mcap")
    (tmp_path / "y.mcap").write_bytes(b"recording")  # same bytes, another file
    assert not same_file("x.mcap", "y.mcap")


def test_refuse_overwrite_names_both_and_leaves_out_stdout(tmp_path: Path) -> None:
    rec = tmp_path / "x.mcap"
    rec.write_bytes(b"recording")
    (tmp_path / "alias.mcap").symlink_to(rec)
    with pytest.raises(OverwriteError) as err:
        refuse_overwrite(
            [("RECORDING", rec), ("--cal", tmp_path / "c.json")],
            [("--surveys", tmp_path / "alias.mcap"), ("--record", None)],
        )
    text = str(err.value)
    assert "--surveys" in text
    assert "alias.mcap" in text
    assert "RECORDING" in text
    assert str(rec) in text
    assert "\n" not in text
    assert rec.read_bytes() == b"recording"
    refuse_overwrite([("RECORDING", rec)], [("--surveys", "-"), ("--record", tmp_path / "o")])
    with pytest.raises(OverwriteError, match=r"--record .* also the output --surveys"):
        refuse_overwrite([], [("--surveys", tmp_path / "o"), ("--record", tmp_path / "./o")])


def test_replacing_writes_whole_or_not_at_all(tmp_path: Path) -> None:
    out = tmp_path / "surveys.csv"
    out.write_text("old\n")
    out.chmod(0o640)

    def fail_half_way() -> None:
        with replacing(out) as f:
            f.write("half of the new")
            raise RuntimeError("the command fails half way")

    with pytest.raises(RuntimeError):
        fail_half_way()
    assert out.read_text() == "old\n"
    assert _leftovers(tmp_path) == []
    with replacing(out) as f:
        f.write("new\n")
        assert out.read_text() == "old\n"  # nothing visible before the end
    assert out.read_text() == "new\n"
    assert out.stat().st_mode & 0o777 == 0o640  # an existing output keeps its mode
    assert _leftovers(tmp_path) == []


def test_a_new_output_gets_the_mode_open_would_give_it(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.json", "{}\n")
        (tmp_path / "b.json").write_text("{}\n")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "b.json").stat().st_mode & 0o777 == 0o644


def test_a_symlinked_output_replaces_its_target(tmp_path: Path) -> None:
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink()
    assert target.read_text() == "new"


def test_replacing_path_keeps_the_suffix_writers_go_by(tmp_path: Path) -> None:
    out = tmp_path / "run.asc.gz"
    with replacing_path(out) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.suffixes[-2:] == [".asc", ".gz"]
        with gzip.open(tmp, "wt") as f:
            f.write("date Thu Dec 17 2026\n")
    with gzip.open(out, "rt") as f:
        assert f.read().startswith("date")
    npz = tmp_path / "samples.npz"
    with replacing_path(npz) as tmp:
        assert tmp.suffix == ".npz"  # numpy would add one otherwise, and write elsewhere
        np.savez_compressed(tmp, t_s=np.arange(3.0))
    np.testing.assert_array_equal(np.load(npz)["t_s"], np.arange(3.0))
    assert _leftovers(tmp_path) == []


def test_a_pending_file_discarded_leaves_the_output_as_it_was(tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    out.write_bytes(b"before")
    pending = PendingFile(out, binary=True)
    assert pending.file is not None
    pending.file.write(b"partial")
    pending.discard()
    assert out.read_bytes() == b"before"
    assert _leftovers(tmp_path) == []


def test_a_folder_in_the_way_leaves_no_temporary(tmp_path: Path) -> None:
    (tmp_path / "surveys.csv").mkdir()
    with pytest.raises(IsADirectoryError):
        write_text(tmp_path / "surveys.csv", "x")
    assert _leftovers(tmp_path) == []


def test_a_missing_folder_is_named_by_the_output(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError) as err:
        write_text(tmp_path / "no" / "such.json", "{}")
    assert err.value.filename == str(tmp_path / "no" / "such.json")


_KILLED_HALF_WAY = """
import os, signal, sys
from pipeline.files.outputs import replacing
with replacing(sys.argv[1]) as f:
    f.write("x" * 100000)
    f.flush()
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_kill_9_half_way_leaves_the_old_file_whole(tmp_path: Path) -> None:
    out = tmp_path / "surveys.csv"
    out.write_text("the old surveys\n")
    proc = subprocess.run([sys.executable, "-c", _KILLED_HALF_WAY, str(out)], check=False)
    assert proc.returncode == -signal.SIGKILL
    assert out.read_text() == "the old surveys\n"
