"""Outputs written safely: never over one of the command's inputs, never half a file.

Two rules for every file a command writes:

- **No output over an input.** Before it writes anything, a command gives
  :func:`refuse_overwrite` its inputs and its outputs, each with the flag or argument that
  named it; if an output is the same file as an input (or as another output), it raises
  :class:`pipeline.errors.OverwriteError`, one line naming both, and nothing is touched (the CLI
  exits with the command's bad-input code). Same file means: the same resolved path (``./x``
  and ``x``, a symlink and its target), or, where both exist, ``os.path.samefile`` (hard links).
- **Whole or not at all.** An output is written to a temporary file beside it (same folder, so
  same file system: the rename is atomic), flushed to disk, and renamed over the output only
  when it is complete (:func:`replacing`, :func:`replacing_path`, :class:`PendingFile` for a
  sink that writes across a whole run). A crash (an exception, kill -9, a power cut) leaves the
  old file as it was, or no file, never half of one; what it can leave is a hidden temporary
  (``.NAME.XXXXXXXX.tmp...``) beside it. The output keeps the mode an existing file had (else
  the umask's), and a symlinked output replaces its target, as writing through it did.

The one exception is a recording written while it is recorded (``monitor`` and ``record``:
the MCAP file, flushed every 2 s so that a kill -9 loses at most 2 s, and the survey CSV,
appended as surveys come): it must be on disk, readable, while the run goes on, so it cannot
wait for a rename at the end. The crash-safe MCAP recorder (:mod:`transports.mcap.recorder`)
and ``pipeline recover`` keep such a file usable instead; the no-overwrite check applies to it
all the same.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from pipeline.errors import OverwriteError

Named = tuple[str, "str | os.PathLike[str] | None"]  # (the flag or argument, the path)
STDOUT = "-"  # an output that is not a file
_MAX_TRIES = 100


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one file: equal once resolved (``./x`` and ``x``, symlinks), or
    the same inode where both exist (hard links)."""
    pa, pb = Path(a), Path(b)
    if pa.resolve() == pb.resolve():
        return True
    try:
        return os.path.samefile(pa, pb)
    except OSError:  # one of them does not exist (yet): only the resolved paths can say
        return False


def refuse_overwrite(inputs: Iterable[Named], outputs: Iterable[Named]) -> None:
    """Raise :class:`OverwriteError` if an output is one of the inputs, or another output.

    ``inputs`` and ``outputs`` are ``(name, path)`` pairs, ``name`` the flag or argument that
    gave the path (``"--surveys"``, ``"RECORDING"``); a path that is None or ``-`` (stdout) is
    not a file and is left out.
    """
    ins = [(name, Path(p)) for name, p in inputs if p is not None and str(p) != STDOUT]
    outs = [(name, Path(p)) for name, p in outputs if p is not None and str(p) != STDOUT]
    for k, (out_name, out) in enumerate(outs):
        for in_name, inp in ins:
            if same_file(out, inp):
                raise OverwriteError(
                    f"{out_name} {out} is the input {in_name} {inp}: an output never "
                    "overwrites an input (nothing written; choose another output)"
                )
        for other_name, other in outs[:k]:
            if same_file(out, other):
                raise OverwriteError(
                    f"{out_name} {out} is also the output {other_name} {other}: one would "
                    "overwrite the other (nothing written; give each its own file)"
                )


class PendingFile:
    """An output being written: a temporary file beside ``path`` until :meth:`commit` renames
    it into place (:meth:`discard` removes it and leaves ``path`` as it was).

    ``open_file``: open the temporary for writing (``file``; ``binary`` for bytes); else only
    create it, for a library that writes to a path (``temp``: numpy, python-can, matplotlib,
    the MCAP writer). The temporary's name ends with the output's suffix (two where the last is
    ``.gz``), so a writer that goes by the suffix writes the same format.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        open_file: bool = True,
        binary: bool = False,
        encoding: str = "utf-8",
        newline: str | None = None,
    ) -> None:
        self.path = Path(os.path.realpath(path))  # through a symlink, as an open() would write
        self.temp, fd = _create_beside(self.path)
        self.file: IO[Any] | None = None
        if open_file:
            self.file = (
                os.fdopen(fd, "wb")
                if binary
                else os.fdopen(fd, "w", encoding=encoding, newline=newline)
            )
        else:
            os.close(fd)
        self.done = False

    def commit(self) -> Path:
        """The temporary flushed to disk and renamed over ``path``; returns ``path``."""
        if self.done:
            return self.path
        if self.file is not None:
            self.file.flush()
            os.fsync(self.file.fileno())
            self.file.close()
        else:
            with open(self.temp, "rb") as f:  # the library closed it: flush its data to disk
                os.fsync(f.fileno())
        try:
            with contextlib.suppress(FileNotFoundError):  # an existing output keeps its mode
                os.chmod(self.temp, self.path.stat().st_mode & 0o7777)
            os.replace(self.temp, self.path)
        except BaseException:  # a folder in the way, a full disk: no temporary left behind
            self.discard()
            raise
        self.done = True
        _sync_folder(self.path.parent)
        return self.path

    def discard(self) -> None:
        """The temporary removed; ``path`` untouched."""
        if self.done:
            return
        self.done = True
        if self.file is not None:
            self.file.close()
        with contextlib.suppress(FileNotFoundError):
            self.temp.unlink()


@contextlib.contextmanager
def replacing(
    path: str | os.PathLike[str],
    *,
    binary: bool = False,
    encoding: str = "utf-8",
    newline: str | None = None,
) -> Iterator[IO[Any]]:
    """``with replacing(path) as f: f.write(...)``: ``path`` replaced when the block ends
    without an exception, untouched if it raises."""
    pending = PendingFile(path, binary=binary, encoding=encoding, newline=newline)
    try:
        assert pending.file is not None
        yield pending.file
    except BaseException:
        pending.discard()
        raise
    pending.commit()


@contextlib.contextmanager
def replacing_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """``with replacing_path(path) as tmp: np.savez(tmp, ...)``: for writers that take a path;
    ``path`` replaced by what was written to ``tmp`` when the block ends without an exception."""
    pending = PendingFile(path, open_file=False)
    try:
        yield pending.temp
    except BaseException:
        pending.discard()
        raise
    pending.commit()


def write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """``Path.write_text``, whole or not at all."""
    with replacing(path, encoding=encoding) as f:
        f.write(text)


def _create_beside(path: Path) -> tuple[Path, int]:
    """A new, empty temporary file in ``path``'s folder, named for it, and its descriptor.

    Created with mode 0o666 less the umask, as ``open(path, "w")`` would create ``path``.
    """
    suffix = "".join(path.suffixes[-2:]) if path.suffix.lower() == ".gz" else path.suffix
    for _ in range(_MAX_TRIES):
        temp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp{suffix}")
        try:
            return temp, os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:  # named by the output, not by its temporary
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
    raise FileExistsError(f"no free temporary name beside {path}")  # pragma: no cover


def _sync_folder(folder: Path) -> None:
    """The rename itself made durable (where the platform lets a folder be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - not on every platform
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


__all__ = [
    "STDOUT",
    "PendingFile",
    "refuse_overwrite",
    "replacing",
    "replacing_path",
    "same_file",
    "write_text",
]
