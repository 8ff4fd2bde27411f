"""Cracks as output: every broken link in cracks.csv, the VTP snapshots ParaView reads and
their VTU twins meshio reads, the counts in summary.toml, and a crack map from `sdec plot`."""

import csv
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cr") / "run"
    r = CliRunner().invoke(cli, ["run", TINY, "-o", str(out), "-q", "--set",
                                 "output.snapshot_every=3000"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return out


def test_every_broken_link_is_a_crack(run_dir):
    with h5py.File(run_dir / "state.h5") as f:
        state = f["links/state"][...]
        breakable = f["links/breakable"][...]
        step = f["links/broken_step"][...]
        mode = f["links/rupture_mode"][...]
    broken = (state == 2) & breakable
    rows = list(csv.DictReader(open(run_dir / "cracks.csv")))
    assert len(rows) == int(broken.sum()) > 0
    assert np.all(step[broken] > 0) and np.all(step[~broken] == -1)
    assert set(np.unique(mode[broken])) <= {1, 2} and np.all(mode[~broken] == 0)
    steps = [int(r["step"]) for r in rows]
    assert steps == sorted(steps)  # in the order they broke
    summary = tomllib.loads((run_dir / "summary.toml").read_text())["cracks"]
    assert summary["cracks"] == len(rows)
    assert summary["cracks_tension"] + summary["cracks_shear"] == len(rows)
    assert sum(summary["normal_angle_counts"]) == len(rows)
    # uniaxial compression splits along the axis: most crack normals far from it
    counts = summary["normal_angle_counts"]
    assert sum(counts[3:]) > 2 * sum(counts[:3])


def test_paraview_reads_the_crack_snapshots(run_dir):
    import vtk

    import xml.etree.ElementTree as ET

    sets = list(ET.parse(run_dir / "cracks.pvd").getroot().iter("DataSet"))
    assert len(sets) >= 3
    last = run_dir / sets[-1].get("file")
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(str(last))
    r.Update()
    out = r.GetOutput()
    n = sum(1 for _ in open(run_dir / "cracks.csv")) - 1
    assert out.GetNumberOfPoints() == n and out.GetNumberOfVerts() == n
    normals = out.GetPointData().GetArray("normal")
    assert normals.GetNumberOfComponents() == 3
    norm = np.linalg.norm([normals.GetTuple3(k) for k in range(n)], axis=1)
    np.testing.assert_allclose(norm, 1.0, rtol=1e-9)
    times = [float(s.get("timestep")) for s in sets]
    assert times == sorted(times)


def test_meshio_reads_the_twins_of_the_crack_snapshots(run_dir):
    import meshio
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    vtps = sorted((run_dir / "snapshots").glob("cracks_*.vtp"))
    twins = sorted((run_dir / "snapshots").glob("cracks_*.vtu"))
    # the step-0 snapshot has no crack, hence no twin (meshio reads no empty grid)
    assert [p.with_suffix(".vtp") for p in twins] == vtps[1:] and len(twins) >= 2
    n = sum(1 for _ in open(run_dir / "cracks.csv")) - 1
    for twin in twins:
        mesh = meshio.read(twin)
        poly = vtk.vtkXMLPolyDataReader()
        poly.SetFileName(str(twin.with_suffix(".vtp")))
        poly.Update()
        grid = vtk.vtkXMLUnstructuredGridReader()  # the twin opens in VTK as well
        grid.SetFileName(str(twin))
        grid.Update()
        ref = poly.GetOutput()
        m = ref.GetNumberOfPoints()
        assert len(mesh.points) == m == grid.GetOutput().GetNumberOfCells() > 0
        assert [(c.type, len(c.data)) for c in mesh.cells] == [("vertex", m)]
        np.testing.assert_array_equal(mesh.points, vtk_to_numpy(ref.GetPoints().GetData()))
        names = {"normal", "disc_radius", "time", "step", "mode", "element_a", "element_b",
                 "angle_to_axis"}
        assert set(mesh.point_data) == names
        for name in names:
            np.testing.assert_array_equal(
                mesh.point_data[name], vtk_to_numpy(ref.GetPointData().GetArray(name)))
    assert len(mesh.points) == n  # the last one holds every crack
    assert mesh.point_data["disc_radius"].shape == (n,)
    np.testing.assert_allclose(np.linalg.norm(mesh.point_data["normal"], axis=1), 1.0, rtol=1e-9)


def test_a_resume_drops_the_crack_files_after_the_checkpoint(tmp_path):
    from sdec_cli.io.cracks import CrackWriter

    snaps = tmp_path / "snapshots"
    snaps.mkdir()
    for step in (0, 3000, 6000):
        for ext in (".vtp", ".vtu"):
            (snaps / f"cracks_{step:08d}{ext}").write_text("x")
    (snaps / "cracks_00000000.vtu").unlink()
    (snaps / "snap_000006000.vtu").write_text("x")  # not a crack file: the snapshots' writer's
    (tmp_path / "cracks.pvd").write_text(
        '<VTKFile type="Collection"><Collection>'
        '<DataSet timestep="0.0" file="snapshots/cracks_00000000.vtp"/>'
        '<DataSet timestep="0.1" file="snapshots/cracks_00003000.vtp"/>'
        "</Collection></VTKFile>")  # 6000 written, the collection not yet: a crash
    w = CrackWriter(tmp_path, resume_step=3000)
    assert w.entries == [(0.0, "snapshots/cracks_00000000.vtp"),
                         (0.1, "snapshots/cracks_00003000.vtp")]
    assert sorted(p.name for p in snaps.iterdir()) == [
        "cracks_00000000.vtp", "cracks_00003000.vtp", "cracks_00003000.vtu",
        "snap_000006000.vtu"]


def test_plot_draws_the_crack_map(run_dir):
    pytest.importorskip("matplotlib")
    r = CliRunner().invoke(cli, ["plot", str(run_dir)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert (run_dir / "cracks.png").is_file()
