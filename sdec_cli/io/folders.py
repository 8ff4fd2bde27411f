"""The output folders sdec makes (run, pack, calibration): creation, replacement, locking.

The rules this module owns:

* every folder sdec creates holds a marker file ``.sdec-folder`` (its kind, the sdec version
  and an id); ``--force`` replaces a folder only if it holds a marker of the same kind, and
  never the current directory or a folder above it, the deck's folder or one holding an input
  file of the deck, or the home folder (symlinks resolved);
* an output folder is probed (created and written, then removed) before any long work, so an
  unwritable ``-o`` is reported at once and leaves nothing behind;
* a run (and a batch) holds an exclusive lock (``fcntl.flock`` on ``.sdec-lock``) for its
  whole duration, so a second ``sdec run`` (``sdec batch``) into the same folder stops at once;
* the manifest ``.sdec-manifest`` lists the files sdec wrote in the folder (recorded after the
  folder is made, at every checkpoint and when the command ends); ``--force`` removes only
  those (and sdec's own temporary files), and names what it leaves.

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
MANIFEST = ".sdec-manifest"
MARKER_FORMAT = 1
# what each kind of folder holds of sdec's writing (glob patterns, relative to the folder); the
# manifest records the files that match when sdec writes, so a user's own file is never in it
OUTPUTS = {
    "run": ("deck.resolved.toml", "run.log", "history.csv", "summary.toml", "state.h5",
            "cracks.csv", "*.pvd", "snapshots/*.vtu", "snapshots/*.vtp"),
    "pack": ("packing.h5", "packing.vtu", "size_histogram.csv", "quality.toml"),
    "calibration": ("calibration.toml", "samples.csv", "calibrated.toml", "calibration.log"),
    "batch": ("batch.toml", "jobs.csv", "results.csv", "batch.log"),
}
# the figures `sdec plot` writes into a folder after its command ended (so never in the
# manifest): removed by --force by their names
FIGURES = {
    "run": ("stress_strain.png", "damage.png", "energy.png", "forces.png", "waves.png",
            "cracks.png"),
    "calibration": ("calibration_*.png",),
    "batch": ("*_vs_*.png",),
}
# writers.atomic_path's temporary files (".<name>.tmp-<pid>"), left only by a killed process
TEMPORARY = (".*.tmp-[0-9]*", "snapshots/.*.tmp-[0-9]*")


def _why(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "file name too long; expected a shorter -o name"
    return (exc.strerror or str(exc)).lower()


def check_name(path: str, what: str = "folder") -> None:
    """A UsageError for a path no file system can hold: empty, a name over the 255-byte
    limit, or a whole path over PATH_MAX (4096 bytes on Linux); ``what`` it names."""
    if not path.strip():
        raise UsageError(f"an empty {what} name; expected a {what}"
                         + (" (or leave -o out for the default)" if what == "folder" else ""))
    name_max, path_max = 255, 4096
    if hasattr(os, "pathconf"):
        try:
            name_max, path_max = os.pathconf("/", "PC_NAME_MAX"), os.pathconf("/", "PC_PATH_MAX")
        except (OSError, ValueError):
            pass
    for part in path.split(os.sep):
        if len(part.encode()) > name_max:
            raise UsageError(f"the {what} name {part[:40]}... is {len(part.encode())} bytes "
                             f"long; expected at most {name_max} bytes per name")
    whole = len(os.fsencode(os.path.abspath(path)))
    if whole >= path_max:
        raise UsageError(f"the path {path[:40]}... is {whole} bytes long; expected at most "
                         f"{path_max - 1} bytes in all")


def read_marker(folder: Path) -> dict:
    """The marker of ``folder`` (empty if it has none or an unreadable one)."""
    try:
        data = tomllib.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}
    return data if isinstance(data.get("kind"), str) else {}


def _matching(folder: Path, patterns) -> set[str]:
    return {p.relative_to(folder).as_posix() for pat in patterns for p in folder.glob(pat)
            if p.is_file() and not p.is_symlink()}


def read_manifest(folder: Path) -> set[str] | None:
    """The files sdec recorded as written in ``folder`` (None: no manifest, an older folder)."""
    try:
        text = (Path(folder) / MANIFEST).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    return {line for line in text.splitlines() if line and not line.startswith("#")}


def record(folder: Path, kind: str, extra: Iterable[Path] = ()) -> None:
    """Add to the manifest of ``folder`` the files of ``kind`` it holds now (and ``extra``:
    other files this process just wrote there).  A folder without sdec's marker is left alone;
    a failure to write the manifest is not an error of the run (only --force reads it)."""
    folder = Path(folder)
    if read_marker(folder).get("kind") != kind:
        return
    names = (read_manifest(folder) or set()) | _matching(folder, OUTPUTS.get(kind, ()))
    for p in extra:
        try:
            names.add(Path(p).resolve().relative_to(folder.resolve()).as_posix())
        except ValueError:
            pass
    tmp = folder / f".{MANIFEST}.tmp-{os.getpid()}"
    try:
        tmp.write_text("# the files sdec wrote in this folder (--force removes only these)\n"
                       + "".join(f"{n}\n" for n in sorted(names)), encoding="utf-8")
        os.replace(tmp, folder / MANIFEST)
    except OSError:
        tmp.unlink(missing_ok=True)


def _remove_written(out: Path, kind: str) -> list[str]:
    """Remove what sdec wrote in ``out`` (the manifest's files, else - an older folder - the
    files of ``kind`` by name), its temporary files, and the folders left empty; returns the
    top-level names of what is left (the user's)."""
    written = read_manifest(out)
    if written is None:
        written = _matching(out, OUTPUTS.get(kind, ()))
    written |= (_matching(out, FIGURES.get(kind, ())) | _matching(out, TEMPORARY)
                | {MARKER, MANIFEST})
    root = out.resolve()
    emptied: set[Path] = set()
    for name in sorted(written):
        p = out / name
        if (Path(name).is_absolute() or ".." in Path(name).parts or p.is_symlink()
                or not p.is_file() or p.resolve().parent.is_symlink()
                or not p.resolve().is_relative_to(root)):
            continue  # only plain files inside the folder
        p.unlink()
        emptied.add(p.parent)
    for d in sorted(emptied - {out}, key=lambda p: len(p.parts), reverse=True):
        try:
            d.rmdir()  # only when empty: sdec's snapshots/ once its files are gone
        except OSError:
            pass
    return sorted(p.relative_to(out).as_posix() + ("/" if p.is_dir() else "")
                  for p in out.rglob("*") if p.name != LOCK
                  and not (p.is_dir() and not p.is_symlink() and any(p.iterdir())))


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


def kept_message(out: Path, kept: list[str]) -> str:
    """The line that names what ``--force`` left in ``out`` (empty if nothing)."""
    if not kept:
        return ""
    names = ", ".join(kept[:8]) + (f" and {len(kept) - 8} more" if len(kept) > 8 else "")
    return (f"--force: kept {len(kept)} entr{'y' if len(kept) == 1 else 'ies'} in {out} that "
            f"sdec did not write: {names}")


def _mark(out: Path, kind: str) -> None:
    text = (f'kind = "{kind}"\nsdec_version = "{__version__}"\nformat = {MARKER_FORMAT}\n'
            f'id = "{uuid.uuid4().hex}"\n')
    (out / MARKER).write_text(text, encoding="utf-8")
    record(out, kind)


def fresh_folder(path, kind: str, deck_path: str | None = None, inputs: Iterable[str] = (),
                 lock: FolderLock | None = None, say=None, replace: bool = False) -> FolderLock:
    """Make ``path`` a marked and locked folder of ``kind`` with none of sdec's files of an
    earlier command; returns the lock.

    An existing folder must pass :func:`check_replaceable`; what sdec wrote in it (its
    manifest) is removed while its lock is held (``lock``: one taken already), what it did not
    write is kept and named through ``say`` (a line).  Everything else is a UsageError.  An
    existing folder is replaced only with ``replace`` (``--force``): one that appeared while
    the command was building (another sdec into the same new -o) is refused, not emptied.
    """
    out = Path(path)
    kept: list[str] = []
    if out.exists() and not replace:
        raise UsageError(f"output folder {out} appeared while this command was building "
                         "(another sdec writing there?); nothing was written; use --force to "
                         "replace it or choose another -o")
    try:
        if out.exists():
            check_replaceable(out, kind, deck_path, inputs)
            lock = lock or FolderLock(out)
            kept = _remove_written(out, kind)
        else:
            out.mkdir(parents=True)
            lock = lock or FolderLock(out)
        _mark(out, kind)
    except OSError as exc:
        raise UsageError(f"cannot create the folder {out}: {_why(exc)}") from None
    if kept and say is not None:
        say(kept_message(out, kept))
    return lock


def batch_folder(out: Path, table: str | None = None) -> None:
    """Raise UsageError unless ``out`` may hold a batch: missing, empty, or a folder with sdec's
    batch marker; and the ``--table`` is not a file the batch writes there."""
    out = Path(out)
    if table is not None:
        t = Path(table).resolve()
        if t.parent == out.resolve() and any(t.match(pat) for pat in OUTPUTS["batch"]):
            raise UsageError(f"--table {table}: it is the file {t.name} that sdec batch writes "
                             f"in -o {out}; expected a table outside the batch folder (copy it "
                             "elsewhere or choose another -o)")
    if not out.exists():
        return
    if not out.is_dir():
        raise UsageError(f"-o {out}: it exists and is not a folder; expected a batch folder")
    marker = read_marker(out)
    if marker.get("kind") == "batch":
        return
    if marker:
        raise UsageError(f"-o {out}: it is an sdec {marker['kind']} folder, not a batch folder; "
                         "choose another -o")
    if any(p.name != LOCK for p in out.iterdir()):
        raise UsageError(f"-o {out}: it exists and is not a batch folder (no {MARKER} "
                         "marker of kind batch); nothing in it is touched: choose another -o")


def open_batch_folder(out: Path) -> FolderLock:
    """Create (or reuse) the batch folder ``out``, checked by :func:`batch_folder`, and lock
    it for the whole batch."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = FolderLock(out)
        if read_marker(out).get("kind") != "batch":
            _mark(out, "batch")
    except OSError as exc:
        raise UsageError(f"cannot create the folder {out}: {_why(exc)}") from None
    return lock


def discard(out: Path) -> None:
    """Remove a folder this process has just made (after a failed write): nothing is left."""
    shutil.rmtree(out, ignore_errors=True)


def remove_files(out: Path, names: Iterable[str]) -> None:
    """Remove the named regular files of ``out`` that exist (what a failed command wrote in a
    folder it did not make); anything else, a folder or a link among them, stays."""
    for name in names:
        p = Path(out) / name
        try:
            if p.is_file() and not p.is_symlink():
                p.unlink()
        except OSError:
            pass


def deck_inputs(deck) -> list[str]:
    """The input files a deck names (never to be deleted by --force)."""
    return [f for f in (deck.specimen.packing_file, deck.loading.velocity_file,
                        deck.loading.incident_strain_file) if f]
