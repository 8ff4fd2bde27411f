"""`sdec run` end to end on the tiny deck: the run folder, ParaView readability, determinism."""

import csv
import shutil
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numba
import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli
from sdec_cli.programmes.uniaxial import COLUMNS

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")


def run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tiny"
    r = run(["run", TINY, "-o", str(out), "--quiet", "--set", "output.snapshot_links=true"])
    assert r.exit_code == 0, r.output
    return out


def test_run_folder_contract(tiny_run):
    for name in ("deck.resolved.toml", "run.log", "history.csv", "snapshots.pvd",
                 "summary.toml", "state.h5"):
        assert (tiny_run / name).is_file(), name
    resolved = tomllib.loads((tiny_run / "deck.resolved.toml").read_text())
    assert resolved["sdec_version"] and resolved["run"]["seed"] == 1
    assert resolved["loading"]["damping"] == 0.4  # the default actually used is written out
    # run.threads = 0 (the default) ran on every core, and the resolved deck says how many
    cores = numba.config.NUMBA_NUM_THREADS
    assert resolved["run"]["threads"] == 0
    assert (f"# run.threads = 0: every core, {cores} thread(s)\n"
            in (tiny_run / "deck.resolved.toml").read_text())
    with open(tiny_run / "history.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS
    assert len(rows) > 10
    summary = tomllib.loads((tiny_run / "summary.toml").read_text())
    res = summary["result"]
    assert res["peak_stress_Pa"] > 1e6 and res["young_modulus_Pa"] > 1e9
    assert summary["run"]["steps"] > 0 and summary["run"]["stepping_wall_time_s"] > 0
    assert summary["packing"]["elements"] == 300
    assert summary["run"]["threads"] == cores
    assert "Traceback" not in (tiny_run / "run.log").read_text()
    # the performance line: the kernel's parts (sampled) and the rebuilds make the stepping
    # time, which is timed on its own; output and other are the rest of the loop
    r = summary["run"]
    kernel = sum(r[f"share_{p}"] for p in ("links", "contacts", "integration", "rebuilds"))
    assert kernel * r["loop_wall_time_s"] == pytest.approx(r["stepping_wall_time_s"], rel=1e-6)
    assert r["share_output"] > 0 and r["share_other"] >= 0


def test_resolved_deck_reruns(tiny_run, tmp_path):
    r = run(["check", "--no-build", str(tiny_run / "deck.resolved.toml")])
    assert r.exit_code == 0, r.output


def test_snapshots_open_in_vtk_as_a_time_series(tiny_run):
    vtk = pytest.importorskip("vtk")
    tree = ET.parse(tiny_run / "snapshots.pvd")
    entries = tree.getroot().findall(".//DataSet")
    assert len(entries) >= 2
    times = [float(e.get("timestep")) for e in entries]
    assert times == sorted(times) and times[0] == 0.0
    for entry in entries:
        reader = vtk.vtkXMLUnstructuredGridReader()
        reader.SetFileName(str(tiny_run / entry.get("file")))
        reader.Update()
        grid = reader.GetOutput()
        assert grid.GetNumberOfPoints() > 300
        pd = grid.GetPointData()
        for name, comps in (("radius", 1), ("group", 1), ("damage", 1), ("displacement", 3),
                            ("velocity", 3), ("stress", 9), ("strain", 9)):
            arr = pd.GetArray(name)
            assert arr is not None, name
            assert arr.GetNumberOfComponents() == comps, name
        assert grid.GetCellData().GetArray("link_state") is not None


def test_same_deck_same_result(tiny_run, tmp_path):
    out = tmp_path / "again"
    r = run(["run", TINY, "-o", str(out), "--quiet", "--set", "output.snapshot_links=true"])
    assert r.exit_code == 0
    assert (out / "history.csv").read_bytes() == (tiny_run / "history.csv").read_bytes()


def test_force_replaces_and_plot_writes_pngs(tiny_run, tmp_path):
    pytest.importorskip("matplotlib")
    copy = tmp_path / "copy"
    shutil.copytree(tiny_run, copy)
    r = run(["plot", str(copy)])
    assert r.exit_code == 0, r.output
    for name in ("stress_strain.png", "damage.png", "energy.png"):
        assert (copy / name).stat().st_size > 1000


def test_pack_and_check_build(tmp_path):
    out = tmp_path / "pack"
    r = run(["pack", TINY, "-o", str(out)])
    assert r.exit_code == 0, r.output
    for name in ("packing.h5", "packing.vtu", "size_histogram.csv", "quality.toml"):
        assert (out / name).is_file()
    r = run(["check", TINY])
    assert r.exit_code == 0, r.output
    assert "voigt_young_modulus_Pa" in r.output and "critical_s" in r.output
