"""Output writers: files are complete or absent, read back by VTK itself, exact round trips."""

from __future__ import annotations

import csv
import os
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest
import tomllib

from sdec_cli.errors import SdecError, UsageError
from sdec_cli.io.writers import (
    HistoryWriter,
    SnapshotWriter,
    atomic_path,
    read_history,
    read_pvd,
    read_state_h5,
    toml_ready,
    write_state_h5,
    write_text_atomic,
    write_toml_atomic,
)

vtk_xml = pytest.importorskip("vtkmodules.vtkIOXML")
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*.tmp-*"))


def read_vtu_with_vtk(path: Path):
    reader = vtk_xml.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    grid = reader.GetOutput()
    assert grid is not None
    return grid


def vtk_arrays(data) -> dict[str, np.ndarray]:
    out = {}
    for i in range(data.GetNumberOfArrays()):
        arr = data.GetArray(i)
        out[data.GetArrayName(i)] = (vtk_to_numpy(arr), arr.GetNumberOfComponents())
    return out


def sample(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 3))
    a = rng.standard_normal((n, 3, 3))
    data = {
        "radius_m": rng.random(n) * 1e-3,
        "velocity_m_per_s": rng.standard_normal((n, 3)),
        "stress_Pa": a + a.transpose(0, 2, 1),
        "group": rng.integers(0, 3, n).astype(np.int32),
    }
    return pts, data


# --------------------------------------------------------------------------------------------
# atomic files
# --------------------------------------------------------------------------------------------


def test_atomic_failure_keeps_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "summary.toml"
    target.write_text("old = 1\n")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith(".summary.toml.tmp-")
            tmp.write_text("new = 2\n partial")
            raise RuntimeError("crash while writing")
    assert target.read_text() == "old = 1\n"
    assert leftovers(tmp_path) == []


def test_atomic_failure_without_previous_file_creates_nothing(tmp_path):
    target = tmp_path / "deck.resolved.toml"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("x")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_atomic_success_replaces(tmp_path):
    target = tmp_path / "sub" / "out.txt"
    write_text_atomic(target, "one\n")
    write_text_atomic(target, "two\n")
    assert target.read_text() == "two\n"
    assert leftovers(tmp_path) == []


def test_toml_numpy_and_none(tmp_path):
    data = {
        "seed": np.int64(7),
        "young_modulus": np.float64(3.1e10),
        "flag": np.bool_(True),
        "size": np.array([0.1, 0.2, 0.3]),
        "pair": (1, 2),
        "missing": None,
        "material": {"poisson": np.float32(0.25), "note": None, "deep": {"x": None}},
    }
    path = tmp_path / "resolved.toml"
    write_toml_atomic(path, data)
    back = tomllib.loads(path.read_text())
    assert back == {
        "seed": 7,
        "young_modulus": 3.1e10,
        "flag": True,
        "size": [0.1, 0.2, 0.3],
        "pair": [1, 2],
        "material": {"poisson": float(np.float32(0.25)), "deep": {}},
    }
    with pytest.raises(ValueError):
        toml_ready({"a": [1, None]})


# --------------------------------------------------------------------------------------------
# CSV history
# --------------------------------------------------------------------------------------------

COLUMNS = ["step", "time_s", "axial_strain", "axial_stress_Pa"]


def awkward_rows(k: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(k):
        rows.append([i, float(rng.random() * 1e-3), 0.1 * i, float(rng.standard_normal() * 1e7)])
    rows.append([k, np.float64(1 / 3), np.float32(0.1), -0.0])
    rows.append([np.int64(k + 1), 5e-324, 1.7976931348623157e308, float("inf")])
    return rows


def test_history_header_exact_round_trip_and_flush(tmp_path):
    path = tmp_path / "history.csv"
    rows = awkward_rows(20)
    with HistoryWriter(path, COLUMNS) as h:
        assert path.read_text() == "step,time_s,axial_strain,axial_stress_Pa\n"
        for r in rows:
            h.write(r)
        # Read while the writer is still open: every row written so far is there.
        with open(path, newline="") as f:
            seen = list(csv.reader(f))
        assert seen[0] == COLUMNS and len(seen) == 1 + len(rows)
    with open(path, newline="") as f:
        lines = list(csv.reader(f))
    assert lines[0] == COLUMNS
    for written, got in zip(rows, lines[1:]):
        assert got[0] == str(int(written[0]))  # integers stay integers
        for x, s in zip(written[1:], got[1:]):
            back = float(s)
            assert struct.pack("<d", back) == struct.pack("<d", float(x))  # bit-exact, -0.0 too
    assert lines[-2][1] == repr(1 / 3)
    np.testing.assert_array_equal(
        np.loadtxt(path, delimiter=",", skiprows=1), np.array(rows, dtype=float)
    )


def test_history_wrong_row_length(tmp_path):
    with HistoryWriter(tmp_path / "h.csv", COLUMNS) as h:
        with pytest.raises(ValueError):
            h.write([1, 2.0, 3.0])
        with pytest.raises(ValueError):
            h.write([1, 2.0, 3.0, 4.0, 5.0])
        with pytest.raises(ValueError):
            h.write([1, "x", 3.0, 4.0])
        h.write([1, 2.0, 3.0, 4.0])
    # Rejected rows left nothing behind.
    assert (tmp_path / "h.csv").read_text().splitlines()[1:] == ["1,2.0,3.0,4.0"]
    with pytest.raises(ValueError):
        HistoryWriter(tmp_path / "bad.csv", ["a", "a"])
    with pytest.raises(ValueError):
        HistoryWriter(tmp_path / "bad.csv", ["a,b"])


def test_history_resume_truncates_and_continues_exactly(tmp_path):
    rows = awkward_rows(10)
    full = tmp_path / "full.csv"
    with HistoryWriter(full, COLUMNS) as h:
        for r in rows:
            h.write(r)

    part = tmp_path / "part.csv"
    with HistoryWriter(part, COLUMNS) as h:
        for r in rows[:8]:
            h.write(r)
    with open(part, "a") as f:
        f.write("8,0.00012,0.8")  # a row cut by a crash
    # Checkpoint was taken after row 5: rows 6, 7 and the cut row are discarded.
    with HistoryWriter(part, COLUMNS, resume_rows=5) as h:
        assert h.rows == 5
        assert len(part.read_text().splitlines()) == 1 + 5
        for r in rows[5:]:
            h.write(r)
    assert part.read_bytes() == full.read_bytes()


def test_history_resume_errors(tmp_path):
    path = tmp_path / "h.csv"
    with HistoryWriter(path, COLUMNS) as h:
        h.write([0, 0.0, 0.0, 0.0])
    with pytest.raises(SdecError, match="complete rows"):
        HistoryWriter(path, COLUMNS, resume_rows=3)
    with pytest.raises(SdecError, match="header"):
        HistoryWriter(path, ["step", "time_s"], resume_rows=1)
    with pytest.raises(SdecError, match="missing"):
        HistoryWriter(tmp_path / "nope.csv", COLUMNS, resume_rows=1)
    assert path.read_text().count("\n") == 2  # failed resumes did not touch the file


def test_history_reads_back_to_the_bit(tmp_path):
    """read_history (the resumed loop's rows, sdec plot's curves) gives back what was written,
    skips a row cut by a crash, and names the file and line of what is not a number."""
    path = tmp_path / "history.csv"
    rows = awkward_rows(6)
    with HistoryWriter(path, COLUMNS) as h:
        for r in rows:
            h.write(r)
    with open(path, "a") as f:
        f.write("7,0.5")  # cut by a crash
    cols = read_history(path)
    assert list(cols) == COLUMNS and len(cols["step"]) == len(rows)
    for k, r in enumerate(rows):
        for name, x in zip(COLUMNS, r):
            assert struct.pack("<d", cols[name][k]) == struct.pack("<d", float(x))
    path.write_text("step,time_s\n0,0.0\n1,x\n")
    with pytest.raises(UsageError, match=r"history.csv: line 3 holds a value that is not a "
                       "number; expected the history.csv of an sdec run"):
        read_history(path)
    path.write_text("step,time_s\n")
    with pytest.raises(UsageError, match="no complete row under its header"):
        read_history(path)
    with pytest.raises(UsageError, match="does not exist"):
        read_history(tmp_path / "nope.csv")


# --------------------------------------------------------------------------------------------
# VTU snapshots and .pvd
# --------------------------------------------------------------------------------------------


def test_snapshot_points_scalars_vectors_tensors(tmp_path):
    n = 17
    pts, data = sample(n)
    w = SnapshotWriter(tmp_path)
    path = w.write(123, 4.5e-6, pts, data)
    assert path == tmp_path / "snapshots" / "snap_000000123.vtu"
    assert leftovers(tmp_path) == []

    grid = read_vtu_with_vtk(path)
    assert grid.GetNumberOfPoints() == n
    assert grid.GetNumberOfCells() == n
    assert {grid.GetCellType(i) for i in range(n)} == {1}  # VTK_VERTEX
    np.testing.assert_array_equal(vtk_to_numpy(grid.GetPoints().GetData()), pts)
    arrays = vtk_arrays(grid.GetPointData())
    assert set(arrays) == set(data)
    assert arrays["radius_m"][1] == 1
    assert arrays["velocity_m_per_s"][1] == 3
    assert arrays["stress_Pa"][1] == 9
    np.testing.assert_array_equal(arrays["radius_m"][0], data["radius_m"])
    np.testing.assert_array_equal(arrays["velocity_m_per_s"][0], data["velocity_m_per_s"])
    # Row-major XX XY XZ YX YY YZ ZX ZY ZZ; symmetric, as ParaView expects.
    np.testing.assert_array_equal(arrays["stress_Pa"][0], data["stress_Pa"].reshape(n, 9))
    np.testing.assert_array_equal(arrays["group"][0], data["group"])
    assert grid.GetCellData().GetNumberOfArrays() == 0

    mesh = meshio.read(path)
    np.testing.assert_array_equal(mesh.points, pts)
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0]) == n
    np.testing.assert_array_equal(mesh.point_data["stress_Pa"], data["stress_Pa"].reshape(n, 9))


def test_snapshot_with_links(tmp_path):
    n, m = 12, 7
    pts, data = sample(n, seed=2)
    rng = np.random.default_rng(3)
    links = np.stack([rng.integers(0, n, m), rng.integers(0, n, m)], axis=1)
    kn = rng.random(m) * 1e6
    state = rng.integers(0, 3, m).astype(np.int8)
    force = rng.standard_normal((m, 3))
    w = SnapshotWriter(tmp_path, compression=None)
    path = w.write(5, 1e-7, pts, data, links=links,
                   link_data={"kn_N_per_m": kn, "state": state, "force_N": force})

    grid = read_vtu_with_vtk(path)
    assert grid.GetNumberOfPoints() == n
    assert grid.GetNumberOfCells() == n + m
    types = [grid.GetCellType(i) for i in range(n + m)]
    assert types == [1] * n + [3] * m  # VTK_VERTEX then VTK_LINE
    for k in range(m):
        ids = grid.GetCell(n + k).GetPointIds()
        assert [ids.GetId(0), ids.GetId(1)] == list(links[k])
    cells = vtk_arrays(grid.GetCellData())
    assert set(cells) == {"kn_N_per_m", "state", "force_N", "cell_kind"}
    assert cells["force_N"][1] == 3
    np.testing.assert_array_equal(cells["cell_kind"][0], [0] * n + [1] * m)
    assert np.isnan(cells["kn_N_per_m"][0][:n]).all()
    np.testing.assert_array_equal(cells["kn_N_per_m"][0][n:], kn)
    np.testing.assert_array_equal(cells["state"][0], np.r_[np.zeros(n), state])
    assert np.isnan(cells["force_N"][0][:n]).all()
    np.testing.assert_array_equal(cells["force_N"][0][n:], force)
    assert set(vtk_arrays(grid.GetPointData())) == set(data)

    mesh = meshio.read(path)
    assert [c.type for c in mesh.cells] == ["vertex", "line"]
    np.testing.assert_array_equal(mesh.cells[1].data, links)
    np.testing.assert_array_equal(mesh.cell_data["cell_kind"][1], np.ones(m))

    # All links broken: same arrays, vertex cells only.
    path = w.write(6, 2e-7, pts, data, links=np.zeros((0, 2), int),
                   link_data={"kn_N_per_m": np.zeros(0)})
    grid = read_vtu_with_vtk(path)
    assert grid.GetNumberOfCells() == n
    assert set(vtk_arrays(grid.GetCellData())) == {"kn_N_per_m", "cell_kind"}


def test_snapshot_rejects_bad_input(tmp_path):
    w = SnapshotWriter(tmp_path)
    pts, data = sample(4)
    with pytest.raises(ValueError):
        w.write(0, 0.0, pts[:, :2], {})
    with pytest.raises(ValueError):
        w.write(0, 0.0, pts, {"r": np.zeros(3)})
    with pytest.raises(ValueError):
        w.write(0, 0.0, pts, {}, links=np.array([[0, 4]]))
    with pytest.raises(ValueError):
        w.write(0, 0.0, pts, {}, links=np.array([[0, 1]]), link_data={"kn": np.zeros(2)})
    assert list((tmp_path / "snapshots").iterdir()) == []
    w.write(3, 1.0, pts, data)
    with pytest.raises(ValueError):
        w.write(2, 0.5, pts, data)


def _pvd_reader_class():
    """ParaView's vtkPVDReader, when this VTK build has it (plain VTK wheels do not)."""
    for module in ("paraview.modules.vtkPVVTKExtensionsIOCore", "vtkmodules.vtkIOParallelXML"):
        try:
            cls = getattr(__import__(module, fromlist=["vtkPVDReader"]), "vtkPVDReader", None)
        except ImportError:
            continue
        if cls is not None:
            return cls
    return None


def pvd_times_and_grids(pvd: Path):
    """(times, grids): times from the PVD reader if available, else from the XML."""
    root = ET.parse(pvd).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    datasets = root.findall("./Collection/DataSet")
    times = [float(d.get("timestep")) for d in datasets]
    reader_cls = _pvd_reader_class()
    if reader_cls is not None:  # pragma: no cover - ParaView builds only
        from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline

        reader = reader_cls()
        reader.SetFileName(str(pvd))
        reader.UpdateInformation()
        info = reader.GetOutputInformation(0)
        times = list(info.Get(vtkStreamingDemandDrivenPipeline.TIME_STEPS()))
    grids = [read_vtu_with_vtk(pvd.parent / d.get("file")) for d in datasets]
    return times, grids


def test_pvd_collection_and_resume(tmp_path):
    n = 6
    pts, data = sample(n)
    w = SnapshotWriter(tmp_path)
    steps = [0, 100, 200, 300, 400]
    times = [s * 2.5e-9 for s in steps]
    for s, t in zip(steps, times):
        w.write(s, t, pts + s, data)
        # The collection is complete after every snapshot, so ParaView can open it mid-run.
        assert read_pvd(tmp_path / "snapshots.pvd") == w.entries
    assert w.entries == [(t, f"snapshots/snap_{s:09d}.vtu") for s, t in zip(steps, times)]
    got_times, grids = pvd_times_and_grids(tmp_path / "snapshots.pvd")
    assert got_times == times and got_times == sorted(got_times)
    for s, g in zip(steps, grids):
        np.testing.assert_array_equal(vtk_to_numpy(g.GetPoints().GetData()), pts + s)
    assert leftovers(tmp_path) == []

    # A crash after step 400 left a temp and an orphan snapshot not yet in the collection.
    (tmp_path / "snapshots" / f".snap_{500:09d}.vtu.tmp-99999").write_text("partial")
    (tmp_path / "snapshots" / f"snap_{500:09d}.vtu").write_text("orphan")

    r = SnapshotWriter.resume(tmp_path, 200)
    assert r.entries == w.entries[:3]
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == [
        f"snap_{s:09d}.vtu" for s in steps[:3]
    ]
    assert read_pvd(tmp_path / "snapshots.pvd") == w.entries[:3]
    r.write(300, times[3], pts, data)
    assert [t for t, _ in read_pvd(tmp_path / "snapshots.pvd")] == times[:4]

    # The constructor argument does the same.
    again = SnapshotWriter(tmp_path, resume_step=250)
    assert again.entries == w.entries[:3]


def test_pvd_same_step_replaces_entry(tmp_path):
    pts, data = sample(3)
    w = SnapshotWriter(tmp_path, prefix="final")
    w.write(10, 1.0, pts, data)
    w.write(10, 1.0, pts * 2, data)
    assert w.entries == [(1.0, "snapshots/final_000000010.vtu")]
    assert (tmp_path / "final.pvd").exists()


# --------------------------------------------------------------------------------------------
# HDF5 state
# --------------------------------------------------------------------------------------------


def test_state_h5_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    arrays = {
        "pos": rng.random((50, 3)),
        "vel": rng.standard_normal((50, 3)).astype(np.float32),
        "group": rng.integers(0, 4, 50).astype(np.int8),
        "links/i": rng.integers(0, 50, 30),
        "links/broken": rng.random(30) < 0.3,
        "platen_force": np.float64(12.5),
    }
    attrs = {"step": np.int64(1200), "time_s": 3.5e-6, "seed": 42, "version": "0.1.0",
             "resumed": False, "skip": None}
    path = tmp_path / "state.h5"
    write_state_h5(path, arrays, attrs)
    assert leftovers(tmp_path) == []
    back, back_attrs = read_state_h5(path)
    assert set(back) == set(arrays)
    for k, a in arrays.items():
        assert back[k].dtype == np.asarray(a).dtype and back[k].shape == np.shape(a)
        np.testing.assert_array_equal(back[k], a)
    assert back_attrs == {"step": 1200, "time_s": 3.5e-6, "seed": 42, "version": "0.1.0",
                          "resumed": False}
    assert type(back_attrs["step"]) is int and type(back_attrs["resumed"]) is bool
    tomllib.loads(__import__("tomli_w").dumps(back_attrs))  # attrs are TOML-able


def test_state_h5_rejects_objects_and_keeps_old_file(tmp_path):
    path = tmp_path / "state.h5"
    write_state_h5(path, {"a": np.arange(3)}, {"step": 1})
    with pytest.raises(ValueError):
        write_state_h5(path, {"a": np.array([{"x": 1}], dtype=object)}, {})
    with pytest.raises(ValueError):
        write_state_h5(path, {"a": np.arange(3)}, {"bad": [1, 2]})
    arrays, attrs = read_state_h5(path)
    np.testing.assert_array_equal(arrays["a"], np.arange(3))
    assert attrs == {"step": 1}
    assert leftovers(tmp_path) == []
    with pytest.raises(SdecError):
        read_state_h5(tmp_path / "missing.h5")


def test_no_temp_names_visible_to_globs(tmp_path):
    # ParaView "snap_*.vtu" / Make "*.csv" globs never see a temporary.
    with atomic_path(tmp_path / "snap_000000001.vtu") as tmp:
        assert not tmp.match("snap_*.vtu") and tmp.name.startswith(".")
        assert str(os.getpid()) in tmp.name
        tmp.write_text("x")
