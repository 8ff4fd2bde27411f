"""`sdec batch`: a 2x2 grid on the tiny deck run serially, reruns that skip or redo, validation
before anything runs, a job failing at run time, folder names, a table, a Dask LocalCluster,
the scheduler and no-Dask paths, and `sdec plot` on the batch folder."""

import csv
import re
import shutil
import socket
import sys
import time
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.commands import batch as bt
from sdec_cli.commands import runner
from sdec_cli.cli import cli
from sdec_cli.deck import load_deck
from sdec_cli.errors import UnstableError

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
SHORT = ["--set", "run.max_steps=300", "--set", "output.snapshot_every=0"]
GRID = ["--grid", "material.tensile_strength=4e6,6e6", "--grid", "run.seed=1,2"]
FOLDERS = ["tensile_strength-4e6_seed-1", "tensile_strength-4e6_seed-2",
           "tensile_strength-6e6_seed-1", "tensile_strength-6e6_seed-2"]


def run(args):
    return CliRunner().invoke(cli, args)


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def grid_batch(tmp_path_factory):
    out = tmp_path_factory.mktemp("batch") / "grid"
    r = run(["batch", TINY, *GRID, *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    return out, r


def test_grid_runs_every_combination(grid_batch):
    out, r = grid_batch
    res = rows(out / "results.csv")
    assert [x["folder"] for x in res] == FOLDERS
    assert [x["job"] for x in res] == ["1", "2", "3", "4"]
    assert [(x["material.tensile_strength"], x["run.seed"]) for x in res] == [
        ("4e6", "1"), ("4e6", "2"), ("6e6", "1"), ("6e6", "2")]
    for x in res:
        assert x["status"] == "done" and x["message"] == ""
        assert float(x["result.peak_stress_Pa"]) > 1e5
        assert x["run.steps"] == "300"
        assert float(x["run.stepping_wall_time_s"]) > 0
        summary = tomllib.loads((out / x["folder"] / "summary.toml").read_text())
        assert float(x["result.peak_stress_Pa"]) == summary["result"]["peak_stress_Pa"]
        deck = tomllib.loads((out / x["folder"] / "deck.resolved.toml").read_text())
        assert deck["material"]["tensile_strength"] == float(x["material.tensile_strength"])
        assert deck["run"]["seed"] == int(x["run.seed"])
        assert deck["run"]["threads"] == 1 and deck["run"]["max_steps"] == 300
    # the seeds make different packings, hence different peaks
    assert res[0]["result.peak_stress_Pa"] != res[1]["result.peak_stress_Pa"]
    jobs = rows(out / "jobs.csv")
    assert jobs[3] == {"job": "4", "folder": FOLDERS[3],
                       "overrides": "material.tensile_strength=6e6 run.seed=2"}
    # progress: one line per job, with its folder and the jobs left
    done = [line for line in r.stderr.splitlines() if line.startswith("batch: done")]
    assert len(done) == 4 and all(f in line for f, line in zip(FOLDERS, done))
    assert "(0 left)" in done[-1] and re.search(r"\d+\.\d s", done[0])
    assert "4 of 4 jobs done" in r.stdout
    assert (out / "batch.log").read_text().count("batch: done") == 4


def test_rerun_skips_finished_jobs_and_redoes_interrupted_or_changed(grid_batch, tmp_path):
    src, _ = grid_batch
    out = tmp_path / "again"
    shutil.copytree(src, out)
    stamp = {f: (out / f / "summary.toml").stat().st_mtime_ns for f in FOLDERS}
    r = run(["batch", TINY, *GRID, *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert r.stderr.count("skipped") == 4 and "batch: done" not in r.stderr
    assert all((out / f / "summary.toml").stat().st_mtime_ns == stamp[f] for f in FOLDERS)
    assert [x["status"] for x in rows(out / "results.csv")] == ["done"] * 4
    # an interrupted job (no summary.toml) is run again, the others are kept
    (out / FOLDERS[2] / "summary.toml").unlink()
    (out / FOLDERS[2] / "history.csv").write_text("damaged")
    r = run(["batch", TINY, *GRID, *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert r.stderr.count("skipped") == 3 and f"batch: done   {FOLDERS[2]}" in r.stderr
    assert (out / FOLDERS[2] / "summary.toml").is_file()
    assert (out / FOLDERS[0] / "summary.toml").stat().st_mtime_ns == stamp[FOLDERS[0]]
    # a job whose resolved deck changed is not finished
    r = run(["batch", TINY, *GRID, "--set", "run.max_steps=200", "--set",
             "output.snapshot_every=0", "-o", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert "skipped" not in r.stderr and r.stderr.count("batch: done") == 4
    assert {x["run.steps"] for x in rows(out / "results.csv")} == {"200"}


def test_an_invalid_override_fails_the_batch_up_front(tmp_path):
    out = tmp_path / "never"
    r = run(["batch", TINY, "--grid", "material.tensile_strength=4e6,-1,abc", "--grid",
             "run.seed=1,2", *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    # every bad job is named: tensile strength -1 (jobs 3, 4), "abc" (jobs 5, 6)
    for n in (3, 4, 5, 6):
        assert re.search(rf"job {n} \(material\.tensile_strength=[^)]*\): "
                         r"material\.tensile_strength:", r.output), n
    assert "job 1" not in r.output and "job 2" not in r.output
    assert not out.exists()
    for args in (["--grid", "run.seed=1,1"],  # the same job twice
                 ["--grid", "run.seed"],  # no values
                 ["--grid", "run.seed=1,,2"],
                 ["--grid", "run.max_steps=100,200"],  # also given by --set
                 ["--grid", "run.seed=1", "--table", TINY],  # both
                 []):  # neither
        r = run(["batch", TINY, *args, *SHORT, "-o", str(out), "--workers", "1"])
        assert r.exit_code == 2, (args, r.output)
        assert not out.exists()
    # 5e6 and 5000000.0 are one value: the same job
    r = run(["batch", TINY, "--grid", "material.tensile_strength=5e6,5000000.0", "-o",
             str(out)])
    assert r.exit_code == 2 and "the same overrides as job 1" in r.output
    assert not out.exists()


def test_a_job_failing_at_run_time_is_reported_and_the_others_finish(monkeypatch, tmp_path):
    real = runner.run_deck

    def flaky(deck_path, outdir, overrides, **kw):
        if "material.tensile_strength=6e6" in overrides and "run.seed=1" in overrides:
            raise UnstableError("energy blow-up at step 12 (made up by the test)")
        return real(deck_path, outdir, overrides, **kw)

    monkeypatch.setattr(runner, "run_deck", flaky)
    out = tmp_path / "flaky"
    r = run(["batch", TINY, *GRID, *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 1, r.output
    assert f"batch: failed {FOLDERS[2]}" in r.stderr and "energy blow-up" in r.stderr
    assert "3 of 4 jobs done, 1 failed" in r.output and FOLDERS[2] in r.output.splitlines()[-1]
    res = rows(out / "results.csv")
    assert [x["status"] for x in res] == ["done", "done", "failed", "done"]
    assert res[2]["message"].startswith("exit 1: energy blow-up")
    assert res[2]["result.peak_stress_Pa"] == "" and float(res[3]["result.peak_stress_Pa"]) > 0
    # the rerun runs only the failed job
    monkeypatch.setattr(runner, "run_deck", real)
    r = run(["batch", TINY, *GRID, *SHORT, "-o", str(out), "--workers", "1", "--quiet"])
    assert r.exit_code == 0, r.output
    assert [x["status"] for x in rows(out / "results.csv")] == ["done"] * 4
    assert "skipped" not in r.stderr  # --quiet
    assert "skipped" in (out / "batch.log").read_text()


def test_folder_names_are_readable_safe_and_unique():
    names = bt.folder_names([[("material.tensile_strength", "5e6"), ("run.seed", "2")]])
    assert names == ["tensile_strength-5e6_seed-2"]
    jobs = [[("title", '"a b"')], [("title", '"a_b"')], [("title", '"A_B"')],
            [("title", '"x/../y"')], [("title", '"' + "z" * 200 + '"')], [],
            [("loading.programme", "tension")], [("specimen.elements", "300")],
            [("run.seed", "3")]]
    names = bt.folder_names(jobs)
    assert len({n.lower() for n in names}) == len(names)
    for n in names:
        assert re.fullmatch(r"[A-Za-z0-9._+-]+", n) and len(n) <= bt.MAX_NAME
        assert not n.startswith(".")
    assert names[0] != names[1] and names[0].startswith("title-a_b-")  # ambiguous: hashed
    assert names[3] == "title-x_.._y" and names[5].startswith("job-")
    assert names[6:] == ["programme-tension", "elements-300", "seed-3"]
    # two keys that end alike keep their whole key
    assert bt.folder_names([[("loading.damping", "0.1"), ("material.damping", "0.2")]]) == [
        "loading.damping-0.1_material.damping-0.2"]
    # the hash is a function of the job: the same on every rerun
    assert bt.folder_names(jobs) == names


def test_table_of_jobs(tmp_path):
    table = tmp_path / "jobs.csv"
    table.write_text("run.seed, material.tensile_strength\n1,5e6\n2,\n")
    out = tmp_path / "table"
    r = run(["batch", TINY, "--table", str(table), *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    res = rows(out / "results.csv")
    assert [x["folder"] for x in res] == ["seed-1_tensile_strength-5e6", "seed-2"]
    assert res[1]["material.tensile_strength"] == ""
    resolved = [tomllib.loads((out / x["folder"] / "deck.resolved.toml").read_text())
                for x in res]
    assert resolved[0]["material"]["tensile_strength"] == 5e6
    assert resolved[1]["material"]["tensile_strength"] == \
        load_deck(TINY).material.tensile_strength  # an empty cell: the deck's value
    assert [d["run"]["seed"] for d in resolved] == [1, 2]
    bad = tmp_path / "bad.csv"
    bad.write_text("run.seed,run.seed\n1,2\n3\n")
    r = run(["batch", TINY, "--table", str(bad), "-o", str(tmp_path / "no"), "--workers", "1"])
    assert r.exit_code == 2 and "line 3" in r.output and "own deck key" in r.output
    assert not (tmp_path / "no").exists()


def test_an_existing_folder_that_is_not_a_batch_is_refused(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run(["batch", TINY, "--grid", "run.seed=1", *SHORT, "-o", str(out), "--workers", "1"])
    assert r.exit_code == 2 and "not a batch folder" in r.output
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_plot_of_a_batch_folder(grid_batch):
    out, _ = grid_batch
    pytest.importorskip("matplotlib")
    png = out / "result.peak_stress_Pa_vs_material.tensile_strength.png"
    png.unlink(missing_ok=True)
    r = run(["plot", str(out)])
    assert r.exit_code == 0, r.output
    assert r.output.strip() == str(png) and png.stat().st_size > 5000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run(["plot", str(out), "--x", "run.seed", "--y", "result.strain_at_peak"])
    assert r.exit_code == 0, r.output
    assert (out / "result.strain_at_peak_vs_run.seed.png").is_file()
    r = run(["plot", str(out), "--y", "result.no_such_value"])
    assert r.exit_code == 2 and "result.peak_stress_Pa" in r.output
    r = run(["plot", str(out), "--x", "material.cohesion"])
    assert r.exit_code == 2 and "not an override key" in r.output
    r = run(["plot", str(out / FOLDERS[0]), "--x", "run.seed"])
    assert r.exit_code == 2 and "batch folder" in r.output


# --------------------------------------------------------------------------------------------
# Dask

@pytest.mark.slow
@pytest.mark.dask
def test_local_cluster_gives_the_serial_results(grid_batch, tmp_path):
    pytest.importorskip("distributed")
    serial, _ = grid_batch
    out = tmp_path / "dask"
    r = run(["batch", TINY, "--grid", "material.tensile_strength=4e6", "--grid",
             "run.seed=1,2", *SHORT, "-o", str(out), "--workers", "2"])
    assert r.exit_code == 0, r.output
    assert "Dask LocalCluster (2 processes" in r.stderr
    want = {x["folder"]: x for x in rows(serial / "results.csv")}
    res = rows(out / "results.csv")
    assert [x["folder"] for x in res] == FOLDERS[:2]
    for x in res:
        assert x["status"] == "done"
        assert x["result.peak_stress_Pa"] == want[x["folder"]]["result.peak_stress_Pa"]


@pytest.mark.dask
@pytest.mark.parametrize("address, said", [("closed port", "no Dask scheduler answers"),
                                           ("tcp://nowhere", "not an address")])
@pytest.mark.slow
def test_a_bad_scheduler_is_a_clear_error(tmp_path, address, said):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    if address == "closed port":  # nobody listens there once the socket is closed
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            address = "127.0.0.1:%d" % s.getsockname()[1]
    out = tmp_path / "never"
    t0 = time.monotonic()
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        r = run(["batch", TINY, "--grid", "run.seed=1,2", "--scheduler", address,
                 "-o", str(out)])
    assert (r.exit_code, said in r.output, "Traceback" in r.output) == (2, True, False), r.output
    assert time.monotonic() - t0 < 15 and not out.exists()


def test_without_dask_the_jobs_run_serially(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "nodask"
    r = run(["batch", TINY, "--grid", "run.seed=1,2", *SHORT, "-o", str(out), "--workers", "2"])
    assert r.exit_code == 0, r.output
    assert "Dask is not installed" in r.stderr and "serial, in this process" in r.stderr
    r = run(["batch", TINY, "--grid", "run.seed=3,4", *SHORT, "-o", str(tmp_path / "x"),
             "--scheduler", "tcp://127.0.0.1:1"])
    assert r.exit_code == 2 and "sdec[cluster]" in r.output
    assert not (tmp_path / "x").exists()


def test_the_batch_page_documents_the_command():
    doc = (ROOT / "docs" / "batch.md").read_text()
    for option in ("--grid", "--table", "--set", "-o OUTDIR", "--workers", "--scheduler",
                   "--quiet", "results.csv", "jobs.csv", "--x", "--y"):
        assert option in doc, option
    assert "docs/batch.md" in (ROOT / "README.md").read_text()
    assert "`commands/batch.py`" in (ROOT / "docs" / "architecture.md").read_text()
