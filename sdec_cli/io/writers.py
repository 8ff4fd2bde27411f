"""Output files of a run folder: CSV history, VTU snapshots with their ParaView ``.pvd``
collection, HDF5 state files, and the TOML/text files a run leaves behind.

The rule this module owns: an output file is either absent, the previous complete version, or
the new complete version -- never half-written.  Users open the output in ParaView while a run
is going and drive runs from Makefiles, which trust a file that exists.  Every whole-file
output therefore goes through :func:`atomic_path` (write a temporary sibling, then
``os.replace``).  The history CSV is the one file that grows in place; it is written a whole
row at a time and flushed after every row, so a reader sees complete rows only (a crash can
leave at most one partial last line, which resuming discards).

Must not import numba, click or the deck: writers receive plain numpy arrays and numbers.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import meshio
import numpy as np
import tomli_w

from sdec_cli.errors import DeckError, Problem, SdecError, UsageError
from sdec_cli.io.integrity import CHECKSUM_ATTR, content_digest, oversized_dataset, plain

__all__ = [
    "atomic_path",
    "write_text_atomic",
    "write_toml_atomic",
    "toml_ready",
    "HistoryWriter",
    "read_history",
    "read_csv_rows",
    "read_text",
    "SnapshotWriter",
    "read_pvd",
    "write_state_h5",
    "read_state_h5",
]

PathLike = str | os.PathLike


# --------------------------------------------------------------------------------------------
# atomic whole-file writes
# --------------------------------------------------------------------------------------------


def _temp_name(path: Path) -> Path:
    # Same folder, so os.replace is a rename on one file system (atomic on POSIX and Windows).
    # Hidden and pid-tagged, so ParaView/Make globs never pick it up and two processes never
    # share one.
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextmanager
def atomic_path(path: PathLike, *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success rename it onto ``path``.

    The body writes the complete file at the yielded path (by any means: ``open``, meshio,
    h5py).  If the body raises (including KeyboardInterrupt), the temporary file is removed and
    ``path`` is left exactly as it was.  ``fsync=True`` forces the data to disk before the
    rename (survives a power cut, costs time).  The parent folder is created if missing.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(final)
    try:
        yield tmp
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, final)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text_atomic(path: PathLike, text: str, *, fsync: bool = False) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            if fsync:
                f.flush()
                os.fsync(f.fileno())


def toml_ready(obj: Any) -> Any:
    """Return ``obj`` with numpy scalars/arrays turned into Python types and ``None`` dropped.

    Dict entries whose value is ``None`` are removed at every depth (TOML has no null).
    Tuples and numpy arrays become lists, paths become strings.  ``None`` inside a list
    cannot be dropped without shifting positions, so it is an error (ValueError).
    """
    if isinstance(obj, Mapping):
        out = {}
        for key, value in obj.items():
            if value is None:
                continue
            out[str(key)] = toml_ready(value)
        return out
    if isinstance(obj, np.ndarray):
        return toml_ready(obj.tolist())
    if isinstance(obj, (list, tuple)):
        if any(v is None for v in obj):
            raise ValueError("None inside a list cannot be written to TOML")
        return [toml_ready(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def write_toml_atomic(path: PathLike, data: Mapping[str, Any], *, fsync: bool = False) -> None:
    """Write ``data`` as TOML (tomli-w) to ``path`` atomically, after :func:`toml_ready`."""
    write_text_atomic(path, tomli_w.dumps(toml_ready(data)), fsync=fsync)


# --------------------------------------------------------------------------------------------
# CSV history
# --------------------------------------------------------------------------------------------


def _format_number(x: Any) -> str:
    # bool before int: bool is an int subclass but True must not read as a float.
    if isinstance(x, (bool, np.bool_)):
        return "1" if x else "0"
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, numbers.Real):
        # repr of a float is the shortest string that reads back to the same double, so a CSV
        # round trip is bit-exact (and 0.1 stays "0.1", not "0.10000000000000001").
        return repr(float(x))
    raise ValueError(f"history value must be a number, got {x!r} ({type(x).__name__})")


class HistoryWriter:
    """CSV time history: one header row of column names, then one row per :meth:`write`.

    Column names carry their units (``axial_stress_Pa``).  Floats are written exactly
    (shortest round-trip ``repr``), integers as integers.  Every row is flushed as it is
    written, so the file can be read (plotted, tailed) while the run goes on.

    ``resume_rows``: continue an existing file.  It must have the same header; it is
    truncated to the header plus its first ``resume_rows`` data rows (the rows written up to
    the checkpoint being resumed), then appended to, so a resumed run produces the same file
    as an uninterrupted one.  Missing rows or a different header raise :class:`SdecError`.
    """

    def __init__(
        self,
        path: PathLike,
        columns: Sequence[str],
        resume_rows: int | None = None,
        *,
        fsync_on_close: bool = True,
    ) -> None:
        self.path = Path(path)
        self.columns = [str(c) for c in columns]
        self._fsync_on_close = fsync_on_close
        if not self.columns:
            raise ValueError("a history needs at least one column")
        for c in self.columns:
            if not c or any(ch in c for ch in ',"\r\n'):
                raise ValueError(f"invalid history column name {c!r}")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"duplicate history column names in {self.columns}")
        header = ",".join(self.columns) + "\n"

        self.rows = 0
        if resume_rows is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "w", encoding="utf-8", newline="")
            self._f.write(header)
            self._f.flush()
        else:
            if resume_rows < 0:
                raise ValueError(f"resume_rows must be >= 0, got {resume_rows}")
            self._f = self._open_for_resume(header, int(resume_rows))
            self.rows = int(resume_rows)

    def _open_for_resume(self, header: str, keep: int):
        if not self.path.exists():
            if keep == 0:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                f = open(self.path, "w", encoding="utf-8", newline="")
                f.write(header)
                f.flush()
                return f
            raise SdecError(f"cannot resume history {self.path}: file is missing")
        f = open(self.path, "r+b")
        try:
            first = f.readline().decode("utf-8")
            if first != header:
                raise SdecError(
                    f"cannot resume history {self.path}: its header "
                    f"{first.rstrip()!r} differs from {header.rstrip()!r}"
                )
            for n in range(keep):
                line = f.readline()
                # A line without its newline is a row cut by a crash: not a complete row.
                if not line.endswith(b"\n"):
                    raise SdecError(
                        f"cannot resume history {self.path}: it has {n} complete rows, "
                        f"the checkpoint needs {keep}"
                    )
            f.truncate(f.tell())
            f.close()
        except BaseException:
            f.close()
            raise
        return open(self.path, "a", encoding="utf-8", newline="")

    def write(self, values: Sequence[Any]) -> None:
        """Append one row; ``len(values)`` must equal the number of columns (ValueError)."""
        if self._f is None:
            raise ValueError(f"history {self.path} is closed")
        values = list(np.ravel(values)) if isinstance(values, np.ndarray) else list(values)
        if len(values) != len(self.columns):
            raise ValueError(
                f"history row has {len(values)} values for {len(self.columns)} columns"
            )
        # Format the whole row before writing anything: a bad value never leaves half a row.
        line = ",".join(_format_number(v) for v in values) + "\n"
        self._f.write(line)
        self._f.flush()
        self.rows += 1

    def close(self) -> None:
        """Flush, optionally fsync, and close (idempotent)."""
        if self._f is None:
            return
        f, self._f = self._f, None
        try:
            f.flush()
            if self._fsync_on_close:
                os.fsync(f.fileno())
        finally:
            f.close()

    @property
    def closed(self) -> bool:
        return self._f is None

    def __enter__(self) -> HistoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        f = getattr(self, "_f", None)
        if f is not None:
            f.close()


# --------------------------------------------------------------------------------------------
# reading back: the CSV files a run wrote (sdec plot, a resumed history)
# --------------------------------------------------------------------------------------------

HISTORY = "the history.csv of an sdec run"


def read_text(path: Path, what: str) -> str:
    """The UTF-8 text of a file sdec wrote (``what`` names it in messages), or a UsageError
    that says what is wrong with it (missing, not a file, unreadable, not UTF-8 text)."""
    if not path.exists():
        raise UsageError(f"{path} does not exist; expected {what}")
    if not path.is_file():
        raise UsageError(f"{path} is not a regular file; expected {what}")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            return f.read()
    except UnicodeDecodeError:
        raise UsageError(f"{path} is not text (not UTF-8): expected {what}") from None
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror or exc}") from None


def read_csv_rows(path: Path, what: str) -> list[list[str]]:
    """The rows of a CSV file sdec wrote, or a UsageError that says what is wrong with it
    (as :func:`read_text`, and binary, not CSV, empty)."""
    text = read_text(path, what)
    if "\0" in text:
        raise UsageError(f"{path} holds NUL bytes: binary, not {what}")
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise UsageError(f"{path} is not a CSV table ({exc}): expected {what}") from None
    if not rows:
        raise UsageError(f"{path} is empty: expected {what}")
    return rows


def read_history(path: Path) -> dict[str, list[float]]:
    """history.csv as columns of numbers: every complete row must be numbers (a row cut short
    by a killed run is skipped) and there must be one."""
    rows = read_csv_rows(path, HISTORY)
    cols = {name: [] for name in rows[0]}
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(rows[0]):
            continue
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise UsageError(f"{path}: line {k} holds a value that is not a number; expected "
                             f"{HISTORY}") from None
        for name, value in zip(rows[0], values):
            cols[name].append(value)
    if not any(cols.values()):
        raise UsageError(f"{path} has no complete row under its header: nothing to plot yet")
    return cols


# --------------------------------------------------------------------------------------------
# VTU snapshots and the .pvd collection
# --------------------------------------------------------------------------------------------


def _as_vtk_array(name: str, data: Any, n: int, what: str) -> np.ndarray:
    """Check one data array of length ``n`` and shape it the way VTK expects.

    (n,) scalars and (n, k) vectors pass; (n, 3, 3) tensors become (n, 9) in row-major order
    XX XY XZ YX YY YZ ZX ZY ZZ, which is ParaView's 9-component tensor convention.
    """
    a = np.asarray(data)
    if a.ndim == 0 or a.shape[0] != n:
        raise ValueError(f"{what} {name!r} has shape {a.shape}, expected first dimension {n}")
    if a.ndim == 3:
        if a.shape[1:] != (3, 3):
            raise ValueError(f"{what} {name!r} has shape {a.shape}; tensors must be (n, 3, 3)")
        a = a.reshape(n, 9)
    elif a.ndim > 3:
        raise ValueError(f"{what} {name!r} has shape {a.shape}; expected (n,), (n,k), (n,3,3)")
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    elif a.dtype.kind not in "iuf":
        raise ValueError(f"{what} {name!r} has dtype {a.dtype}; expected numbers")
    elif a.dtype.kind == "f" and a.dtype.itemsize not in (4, 8):
        a = a.astype(np.float64)
    return np.ascontiguousarray(a)


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    """Values for the vertex cells of a link-only array: NaN for floats, 0 for integers."""
    fill = np.nan if a.dtype.kind == "f" else 0
    return np.full((n,) + a.shape[1:], fill, dtype=a.dtype)


_STEP_RE_CACHE: dict[str, re.Pattern] = {}


def _step_re(prefix: str) -> re.Pattern:
    if prefix not in _STEP_RE_CACHE:
        _STEP_RE_CACHE[prefix] = re.compile(rf"^{re.escape(prefix)}_(\d+)\.vtu$")
    return _STEP_RE_CACHE[prefix]


def read_pvd(path: PathLike) -> list[tuple[float, str]]:
    """Entries ``(time, file)`` of a ParaView collection, in file order (file as written)."""
    root = ET.parse(path).getroot()
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        raise SdecError(f"{path} is not a ParaView collection (.pvd) file")
    out = []
    for ds in root.iter("DataSet"):
        out.append((float(ds.get("timestep", "0")), ds.get("file", "")))
    return out


class Collection:
    """A ParaView time series (``.pvd``): entries ``(step, time, file)`` with the file relative
    to the collection's folder, rewritten atomically after every change (it can be opened
    mid-run), a provenance comment on top.  The one collection writer of the run folder
    (``snapshots.pvd``, ``cut.pvd``, ``cracks.pvd``)."""

    def __init__(self, path: PathLike, provenance: str = "") -> None:
        self.path = Path(path)
        self.provenance = provenance
        self.entries: list[tuple[int, float, str]] = []

    def reopen(self, step: int, step_of) -> None:
        """Keep the entries up to ``step`` whose files exist (``step_of(file)``: the step in a
        file's name, None for a foreign entry), and rewrite the collection."""
        kept: list[tuple[int, float, str]] = []
        if self.path.exists():
            for t, rel in read_pvd(self.path):
                s = step_of(rel)
                if s is not None and s <= step and (self.path.parent / rel).exists():
                    kept.append((s, t, rel))
        kept.sort(key=lambda e: e[0])
        self.entries = kept
        self.write()

    def put(self, step: int, time: float, rel: str) -> None:
        """Add (or, at the same step as the last, replace) an entry and rewrite; on a failed
        write the entries stay as they were."""
        previous = list(self.entries)
        if self.entries and self.entries[-1][0] == step:
            self.entries[-1] = (step, time, rel)
        else:
            self.entries.append((step, time, rel))
        try:
            self.write()
        except BaseException:
            self.entries = previous
            raise

    def write(self) -> None:
        root = ET.Element(
            "VTKFile", type="Collection", version="0.1", byte_order="LittleEndian"
        )
        coll = ET.SubElement(root, "Collection")
        for _, t, rel in self.entries:
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part="0", file=rel)
        ET.indent(root, space="  ")
        note = f"<!-- {self.provenance.replace('--', '- -')} -->\n" if self.provenance else ""
        text = ('<?xml version="1.0"?>\n' + note + ET.tostring(root, encoding="unicode")
                + "\n")
        write_text_atomic(self.path, text)


class SnapshotWriter:
    """VTU snapshots ``run_dir/snapshots/<prefix>_<step:09d>.vtu`` plus ``run_dir/<pvd>``.

    Each snapshot is one VTK XML UnstructuredGrid (meshio, binary, zlib by default) holding
    one vertex cell per particle, so ParaView shows the points and cell filters work.  With
    ``links`` (m, 2), m line cells follow the n vertex cells (link k is cell n + k); every link
    array is then padded over the vertex cells (NaN for floats, 0 for integers) and an integer
    cell array ``cell_kind`` (0 = element, 1 = link) lets users threshold one or the other.

    After every snapshot the collection (default ``snapshots.pvd``) is rewritten atomically,
    listing all snapshots so far with their physical times, so it can be opened mid-run.

    ``resume_step``: continue a run from a checkpoint at that step.  The existing collection
    is read, entries with step <= ``resume_step`` are kept, later snapshot files (listed or
    orphaned by a crash) and stale temporary files are deleted, and the collection is
    rewritten at once.
    """

    def __init__(
        self,
        run_dir: PathLike,
        prefix: str = "snap",
        *,
        compression: str | None = "zlib",
        pvd_name: str | None = None,
        resume_step: int | None = None,
        provenance: str = "",
    ) -> None:
        self.provenance = provenance  # a comment line in the .pvd (versions, seed)
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", prefix):
            raise ValueError(f"invalid snapshot prefix {prefix!r}")
        if compression not in (None, "zlib"):
            raise ValueError(f"compression must be 'zlib' or None, got {compression!r}")
        self.run_dir = Path(run_dir)
        self.prefix = prefix
        self.compression = compression
        self.snapshot_dir = self.run_dir / "snapshots"
        self.pvd_path = self.run_dir / (
            pvd_name or ("snapshots.pvd" if prefix == "snap" else f"{prefix}.pvd")
        )
        self._pvd = Collection(self.pvd_path, provenance)
        self.snapshot_dir.mkdir(parents=True, exist_ok=True)
        if resume_step is not None:
            self._resume(int(resume_step))

    @property
    def _entries(self) -> list[tuple[int, float, str]]:
        """(step, time, file relative to run_dir) of every snapshot so far."""
        return self._pvd.entries

    @classmethod
    def resume(cls, run_dir: PathLike, step: int, prefix: str = "snap", **kwargs) -> SnapshotWriter:
        """Reopen the collection of ``run_dir`` to continue after ``step`` (see class doc)."""
        return cls(run_dir, prefix, resume_step=step, **kwargs)

    # -- public -------------------------------------------------------------------------------

    @property
    def entries(self) -> list[tuple[float, str]]:
        """``(time, file)`` of every snapshot in the collection, file relative to run_dir."""
        return [(t, f) for _, t, f in self._entries]

    def path_for(self, step: int) -> Path:
        return self.snapshot_dir / f"{self.prefix}_{int(step):09d}.vtu"

    def write(
        self,
        step: int,
        time: float,
        points: Any,
        point_data: Mapping[str, Any] | None = None,
        links: Any | None = None,
        link_data: Mapping[str, Any] | None = None,
    ) -> Path:
        """Write the snapshot of ``step`` at physical ``time`` [s]; return its path.

        ``points`` (n, 3) [m]; ``point_data`` arrays (n,), (n, k) or (n, 3, 3); ``links``
        (m, 2) integer particle indices; ``link_data`` arrays (m,), (m, k) or (m, 3, 3).
        Writing a step already in the collection replaces it; an earlier step is an error.
        """
        step = int(step)
        time = float(time)
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        if not math.isfinite(time):
            raise ValueError(f"snapshot time must be finite, got {time}")
        if self._entries and step < self._entries[-1][0]:
            raise ValueError(
                f"snapshot step {step} is before the last one written ({self._entries[-1][0]})"
            )
        mesh = self._mesh(points, point_data or {}, links, link_data)

        final = self.path_for(step)
        with atomic_path(final) as tmp:
            # Explicit format: the temporary name does not end in .vtu.
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=self.compression)

        self._pvd.put(step, time, final.relative_to(self.run_dir).as_posix())
        return final

    def close(self) -> None:
        """Nothing is held open; present so all writers close the same way."""

    def __enter__(self) -> SnapshotWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------------------

    def _mesh(self, points, point_data, links, link_data) -> meshio.Mesh:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must have shape (n, 3), got {pts.shape}")
        n = pts.shape[0]
        pdata = {name: _as_vtk_array(name, a, n, "point array") for name, a in point_data.items()}
        cells = [("vertex", np.arange(n, dtype=np.int64).reshape(n, 1))]
        cell_data: dict[str, list[np.ndarray]] = {}

        if links is None:
            if link_data:
                raise ValueError("link_data given without links")
        else:
            lk = np.asarray(links)
            if lk.size == 0:
                lk = lk.reshape(0, 2)
            if lk.ndim != 2 or lk.shape[1] != 2 or lk.dtype.kind not in "iu":
                raise ValueError(f"links must be an (m, 2) integer array, got {lk.shape} {lk.dtype}")
            lk = lk.astype(np.int64)
            m = lk.shape[0]
            if m and (lk.min() < 0 or lk.max() >= n):
                raise ValueError(f"links refer to particles outside 0..{n - 1}")
            link_data = dict(link_data or {})
            if "cell_kind" in link_data:
                raise ValueError("'cell_kind' is reserved for the element/link marker")
            if m:
                # An empty line block trips meshio's offset bookkeeping; the arrays below
                # still cover the vertex cells, so files keep the same arrays when m = 0.
                cells.append(("line", lk))
            for name, a in link_data.items():
                a = _as_vtk_array(name, a, m, "link array")
                cell_data[name] = [_pad(a, n)] + ([a] if m else [])
            cell_data["cell_kind"] = [np.zeros(n, dtype=np.int32)] + (
                [np.ones(m, dtype=np.int32)] if m else []
            )
        return meshio.Mesh(pts, cells, point_data=pdata, cell_data=cell_data)

    def _step_of(self, filename: str) -> int | None:
        match = _step_re(self.prefix).match(Path(filename).name)
        return int(match.group(1)) if match else None

    def _resume(self, step: int) -> None:
        self._pvd.reopen(step, self._step_of)
        # Later snapshots belong to the abandoned future of the run; temporaries to a crash.
        tmp_re = re.compile(rf"^\.{re.escape(self.prefix)}_\d+\.vtu\.tmp-\d+$")
        for p in self.snapshot_dir.iterdir():
            s = self._step_of(p.name)
            if (s is not None and s > step) or tmp_re.match(p.name):
                p.unlink()


# --------------------------------------------------------------------------------------------
# HDF5 state
# --------------------------------------------------------------------------------------------


def _check_attr(key: str, value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (bool, int, float, str)):
        return value
    raise ValueError(
        f"state attribute {key!r} must be a bool, int, float or str, got {type(value).__name__}"
    )


def write_state_h5(
    path: PathLike,
    arrays: Mapping[str, Any],
    attrs: Mapping[str, Any] | None = None,
    *,
    compression: str | None = None,
) -> None:
    """Write numeric arrays as plain HDF5 datasets and scalar attributes, atomically.

    Names may contain ``/`` to make groups (``links/kn``).  Arrays must be numeric or
    boolean (no object or string arrays: nothing is pickled).  ``attrs`` values are bool,
    int, float or str (numpy scalars accepted); ``None`` values are skipped.
    """
    prepared = {}
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.dtype.kind not in "biuf":
            raise ValueError(f"state array {name!r} has dtype {a.dtype}; expected numbers")
        prepared[str(name).strip("/")] = a
    attrs_ok = {str(k): _check_attr(k, v) for k, v in (attrs or {}).items() if v is not None}
    attrs_ok[CHECKSUM_ATTR] = content_digest(prepared, attrs_ok)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for name, a in prepared.items():
                kwargs = dict(compression=compression) if compression and a.ndim else {}
                f.create_dataset(name, data=a, **kwargs)
            for k, v in attrs_ok.items():
                f.attrs[k] = v


def read_state_h5(path: PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a file of :func:`write_state_h5`: ``(arrays by name, root attributes)``.

    Attribute values come back as Python bool/int/float/str.  The file must carry the checksum
    :func:`write_state_h5` stores and match it; arrays declared larger than the file can hold
    are refused before they are read.  Any failure is a DeckError naming the file.
    """

    def bad(msg: str) -> DeckError:
        return DeckError(Problem("", f"{msg}; expected a state.h5 written by this sdec",
                                 str(path)))

    arrays: dict[str, np.ndarray] = {}
    attrs: dict[str, Any] = {}
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise bad(f"cannot read the state file ({exc})") from None
    try:
        with f:
            oversized = oversized_dataset(f, path)
            if oversized:
                raise bad(oversized)

            def visit(name: str, obj) -> None:
                if isinstance(obj, h5py.Dataset):
                    arrays[name] = np.asarray(obj[()])

            f.visititems(visit)
            attrs = {k: plain(v) for k, v in f.attrs.items()}
    except (OSError, ValueError, TypeError, RuntimeError) as exc:
        raise bad(f"is damaged ({exc})") from None
    stored = attrs.pop(CHECKSUM_ATTR, None)
    if stored is None:
        raise bad(f"has no checksum (state format {attrs.get('state_format', 1)}, sdec "
                  f"{attrs.get('sdec_version', '?')}: written by an older sdec or not by sdec)")
    if stored != content_digest(arrays, attrs):
        raise bad("is corrupt: its checksum does not match its content")
    return arrays, attrs
