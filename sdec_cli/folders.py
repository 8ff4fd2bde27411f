"""The output folders sdec makes (run, pack, calibration): creation, replacement, locking.

The rules this module owns:

* every folder sdec creates holds a marker file ``.sdec-folder`` (its kind, the sdec version
  and an id); ``--force`` replaces a folder only if it holds a marker of the same kind, and
  never the current directory or a folder above it, the deck's folder or one holding an input
  file of the deck, or the home folder (symlinks resolved);
* an output folder is probed (created and written, then removed) before any long work, so an
  unwritable ``-o`` is reported at once and leaves nothing behind;
* a run holds an exclusive lock (``fcntl.flock`` on ``.sdec-lock``) for its whole duration, so
  a second ``sdec run`` into the same folder stops at once.

Every refusal is a :class:`~sdec_cli.errors.UsageError` (exit 2) naming the folder and why.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import tomllib
import uuid
from collections.abc import Iterable
from pathlib import Path

from sdec_cli import __version__
from sdec_cli.errors import UsageError

MARKER = ".sdec-folder"
LOCK = ".sdec-lock"
MARKER_FORMAT = 1


def _why(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "file name too long; expected a shorter -o name"
    return (exc.strerror or str(exc)).lower()


def read_marker(folder: Path) -> dict:
    """The marker of ``folder`` (empty if it has none or an unreadable one)."""
    try:
        data = tomllib.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}
    return data if isinstance(data.get("kind"), str) else {}


def folder_id(folder: Path) -> str:
    """The id in the marker of ``folder`` ("" without a marker)."""
    return str(read_marker(folder).get("id", ""))


def _inside(inner: Path, outer: Path) -> bool:
    return inner == outer or inner.is_relative_to(outer)


def _protected(folder: Path, deck_path: str | None, inputs: Iterable[str]) -> str:
    """Why ``folder`` (resolved) must never be deleted; empty if it may."""
    if _inside(Path.cwd().resolve(), folder):
        return ("it is the current directory" if folder == Path.cwd().resolve()
                else "it contains the current directory")
    if _inside(Path.home().resolve(), folder):
        return "it is or contains the home folder"
    if deck_path and _inside(Path(deck_path).resolve().parent, folder):
        return f"it holds the deck {deck_path}"
    for f in inputs:
        if f and _inside(Path(f).resolve(), folder):
            return f"it holds the input file {f}"
    return ""


def check_replaceable(out: Path, kind: str, deck_path: str | None = None,
                      inputs: Iterable[str] = ()) -> None:
    """Raise UsageError unless the existing folder ``out`` may be emptied by ``--force``."""
    out = Path(out)
    if not out.is_dir():
        raise UsageError(f"--force: {out} exists and is not a folder; refusing to replace it")
    why = _protected(out.resolve(), deck_path, inputs)
    if not why:
        marker = read_marker(out)
        if not marker:
            why = (f"it was not made by sdec (no {MARKER} marker); remove it yourself or "
                   "choose another -o")
        elif marker["kind"] != kind:
            why = f"it is an sdec {marker['kind']} folder, not a {kind} folder"
    if why:
        raise UsageError(f"--force: refusing to replace the folder {out}: {why}")


def check_marked(out: Path, kind: str) -> None:
    """Raise UsageError unless ``out`` is a folder sdec made for ``kind`` (for --resume)."""
    marker = read_marker(out)
    if marker.get("kind") != kind:
        raise UsageError(f"--resume: {out} is not an sdec {kind} folder (no {MARKER} marker "
                         f"of kind {kind}); start again in a new folder")


def check_writable(out: Path) -> None:
    """Create ``out`` (if missing) and write a small file in it, then remove what was made:
    a UsageError now rather than after a long build."""
    out = Path(out)
    made: list[Path] = []
    probe = out / f".sdec-probe-{os.getpid()}"
    try:
        missing = []
        p = out
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        for d in reversed(missing):
            d.mkdir()
            made.append(d)
        if not out.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, "not a folder", str(out))
        with open(probe, "wb") as f:
            f.write(b"\0" * 4096)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        raise UsageError(f"cannot write the output folder {out}: {_why(exc)}") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass
        for d in reversed(made):
            try:
                d.rmdir()
            except OSError:
                pass


class FolderLock:
    """An exclusive, non-blocking lock on ``folder/.sdec-lock``, held until :meth:`release`."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        try:
            self._fd: int | None = os.open(self.folder / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise UsageError(f"cannot lock the folder {folder}: {_why(exc)}") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._fd)
            self._fd = None
            raise UsageError(f"the folder {folder} is in use by another sdec process (locked); "
                             "wait for it to finish or choose another -o") from None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __del__(self):
        self.release()


def fresh_folder(path, kind: str, deck_path: str | None = None, inputs: Iterable[str] = (),
                 lock: FolderLock | None = None) -> FolderLock:
    """Make ``path`` an empty, marked and locked folder of ``kind``; returns the lock.

    An existing folder must pass :func:`check_replaceable`; its content is removed while its
    lock is held (``lock``: one taken already).  Everything else is a UsageError.
    """
    out = Path(path)
    try:
        if out.exists():
            check_replaceable(out, kind, deck_path, inputs)
            lock = lock or FolderLock(out)
            for child in out.iterdir():
                if child.name == LOCK:
                    continue
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        else:
            out.mkdir(parents=True)
            lock = lock or FolderLock(out)
        text = (f'kind = "{kind}"\nsdec_version = "{__version__}"\nformat = {MARKER_FORMAT}\n'
                f'id = "{uuid.uuid4().hex}"\n')
        (out / MARKER).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot create the folder {out}: {_why(exc)}") from None
    return lock


def discard(out: Path) -> None:
    """Remove a folder this process has just made (after a failed write): nothing is left."""
    shutil.rmtree(out, ignore_errors=True)


def deck_inputs(deck) -> list[str]:
    """The input files a deck names (never to be deleted by --force)."""
    return [f for f in (deck.specimen.packing_file, deck.loading.velocity_file,
                        deck.loading.incident_strain_file) if f]
