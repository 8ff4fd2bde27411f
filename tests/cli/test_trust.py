"""Issue 22, items 3, 6 and 7: nothing a user wrote is lost (batch folders known by their
marker and locked, ``--force`` removes only the files of the folder's manifest and names what
it keeps, a ``--table`` inside its batch folder refused), sizes bounded before anything is
allocated, no traceback for absurd paths, signals end every command with one message and exit
1 within 2 s (a Dask batch too), no silence (compile line, validation progress, progress lines
when the strain does not move), resume hints that work for batch jobs, ``calibrate``'s exit 3
and ``sdec new cyclic``."""

import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.commands import batch as bt
from sdec_cli.io import folders, runlog
from sdec_cli.cli import cli
from sdec_cli.io.folders import LOCK, MANIFEST, MARKER, FolderLock

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
SHORT = ["--set", "run.max_steps=300", "--set", "output.snapshot_every=0"]
LONG = ["--set", "loading.stop_strain=0.05", "--set", "loading.stop_post_peak=0"]


def sdec(args):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert "Traceback" not in r.output, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    return r


def listing(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.stat().st_mtime_ns
            for p in sorted(folder.rglob("*"))}


def start(args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "sdec_cli"] + [str(a) for a in args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=cwd or str(ROOT))


def wait_for(path: Path, text: str, proc, timeout=180.0) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout and proc.poll() is None:
        try:
            if text in path.read_text():
                return True
        except OSError:
            pass
        time.sleep(0.1)
    return False


def stop(proc, sig=signal.SIGTERM):
    """Send ``sig``; (exit code, stderr, seconds until the process ended)."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err, time.monotonic() - t0


# --------------------------------------------------------------------------------------------
# 3. nothing a user wrote is lost

def test_a_table_named_like_a_batch_file_in_the_batch_folder_is_refused(tmp_path):
    study = tmp_path / "study"
    study.mkdir()
    table = study / "jobs.csv"
    table.write_text("run.seed\n1\n2\n")
    before = listing(tmp_path)
    r = sdec(["batch", TINY, "--table", table, "-o", study])
    assert r.exit_code == 2 and f"--table {table}" in r.output and "jobs.csv" in r.output
    assert listing(tmp_path) == before and table.read_text() == "run.seed\n1\n2\n"


def test_a_folder_holding_a_jobs_csv_is_not_taken_for_a_batch(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "jobs.csv").write_text("my own data\n")
    (mine / "results.csv").write_text("precious\n")
    before = listing(tmp_path)
    r = sdec(["batch", TINY, "--grid", "run.seed=1,2", *SHORT, "-o", mine, "--workers", "1"])
    assert r.exit_code == 2 and str(mine) in r.output and MARKER in r.output
    assert listing(tmp_path) == before


@pytest.mark.parametrize("kind", ["run", "calibration"])
def test_a_folder_of_another_kind_is_not_a_batch(tmp_path, kind):
    out = tmp_path / "x"
    folders.fresh_folder(out, kind).release()
    r = sdec(["batch", TINY, "--grid", "run.seed=1", *SHORT, "-o", out, "--workers", "1"])
    assert r.exit_code == 2 and f"sdec {kind} folder, not a batch folder" in r.output


def test_a_batch_holds_a_lock_and_is_marked(tmp_path):
    out = tmp_path / "b"
    r = sdec(["batch", TINY, "--grid", "run.seed=1", *SHORT, "-o", out, "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert 'kind = "batch"' in (out / MARKER).read_text()
    assert {"batch.toml", "jobs.csv", "results.csv", "batch.log"} <= folders.read_manifest(out)
    lock = FolderLock(out)  # as a running batch holds it
    try:
        before = listing(out)
        r = sdec(["batch", TINY, "--grid", "run.seed=1,2", *SHORT, "-o", out, "--workers", "1"])
        assert r.exit_code == 2 and "in use by another sdec process" in r.output
        assert listing(out) == before
    finally:
        lock.release()


def test_force_keeps_and_names_what_sdec_did_not_write(tmp_path):
    out = tmp_path / "run"
    assert sdec(["run", TINY, "-o", out, "--quiet", *SHORT]).exit_code == 0
    written = folders.read_manifest(out)
    assert {"deck.resolved.toml", "run.log", "history.csv", "summary.toml",
            "state.h5"} <= written
    assert all((out / name).is_file() for name in written)
    (out / "notes.txt").write_text("mine")
    (out / "snapshots").mkdir(exist_ok=True)
    (out / "snapshots" / "mine.vtu").write_text("mine")
    (out / "stress_strain.png").write_bytes(b"an sdec plot")  # sdec plot's figure: sdec's
    (out / ".state.h5.tmp-1234").write_bytes(b"a killed write")  # sdec's temporary file
    r = sdec(["run", TINY, "-o", out, "--force", *SHORT])
    assert r.exit_code == 0, r.output
    said = "--force: kept 2 entries in %s that sdec did not write: notes.txt, snapshots/mine.vtu"
    assert said % out in r.output
    assert said % out in (out / "run.log").read_text()
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "snapshots" / "mine.vtu").read_text() == "mine"
    assert not (out / "stress_strain.png").exists() and not (out / ".state.h5.tmp-1234").exists()


def test_force_of_an_older_folder_without_manifest_removes_only_sdec_names(tmp_path):
    out = tmp_path / "p"
    folders.fresh_folder(out, "pack").release()
    (out / MANIFEST).unlink()
    for name in ("packing.h5", "quality.toml", "my.h5"):
        (out / name).write_text("x")
    lock = folders.fresh_folder(out, "pack", say=(said := []).append, replace=True)
    lock.release()
    assert sorted(p.name for p in out.iterdir()) == [MARKER, LOCK, MANIFEST, "my.h5"]
    assert said == [f"--force: kept 1 entry in {out} that sdec did not write: my.h5"]


def test_force_never_follows_a_manifest_out_of_its_folder(tmp_path):
    out, outside = tmp_path / "r", tmp_path / "outside"
    outside.mkdir()
    (outside / "x.vtu").write_text("keep")
    folders.fresh_folder(out, "run").release()
    (out / "empty-of-mine").mkdir()
    (out / "snapshots").symlink_to(outside)
    (out / MANIFEST).write_text(f"{outside / 'x.vtu'}\n../outside/x.vtu\nsnapshots/x.vtu\n")
    folders.fresh_folder(out, "run", say=(said := []).append, replace=True).release()
    assert (outside / "x.vtu").read_text() == "keep"
    assert (out / "empty-of-mine").is_dir() and (out / "snapshots").is_symlink()
    assert said and "empty-of-mine/" in said[0]


def test_the_manifest_records_only_sdec_names_of_the_folder_kind(tmp_path):
    out = tmp_path / "c"
    folders.fresh_folder(out, "calibration").release()
    for name in ("calibration.toml", "samples.csv", "mine.csv"):
        (out / name).write_text("x")
    folders.record(out, "calibration")
    assert folders.read_manifest(out) == {"calibration.toml", "samples.csv"}
    folders.record(tmp_path, "calibration")  # no marker: nothing written
    assert not (tmp_path / MANIFEST).exists()


# --------------------------------------------------------------------------------------------
# sizes bounded before anything is allocated; no traceback for absurd paths

@pytest.mark.parametrize("command", ["run", "pack", "calibrate", "batch"])
def test_an_empty_or_overlong_output_path_is_refused(command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    extra = ["--grid", "run.seed=1"] if command == "batch" else []
    long = "/".join(["d" * 200] * 25)  # 25 names under the 255-byte limit, 5000 bytes in all
    for outdir, said in (("", "an empty folder name"), (long, "bytes long; expected at most")):
        r = sdec([command, TINY, "-o", outdir] + extra)
        assert r.exit_code == 2 and said in r.output, r.output
        r = sdec([command, outdir or "", "-o", tmp_path / "x"] + extra)  # the deck's path
        assert r.exit_code == 2 and "DECK" in r.output and said.replace(
            "folder", "file") in r.output, r.output
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_batch_folder_is_told_before_the_validation(tmp_path):
    r = sdec(["batch", TINY, "--grid", "run.seed=1,2", "-o", "/proc/sdec-no/b"])
    assert r.exit_code == 2 and "cannot write the output folder /proc/sdec-no/b" in r.output


def test_absurd_sizes_are_refused_at_once(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    cases = [
        (["calibrate", TINY, "--samples", "99999999999999999999"],
         "--samples 99999999999999999999: expected at most 10000"),
        (["calibrate", TINY, "--iterations", "1000000"], "--iterations 1000000"),
        (["calibrate", TINY, "--workers", "1000000"], "--workers 1e+06"),
        (["batch", TINY, "--grid", "run.seed=" + ",".join(map(str, range(1, 1001))), "--grid",
          "material.poisson_ratio=" + ",".join(f"0.{k}" for k in range(1, 1001))],
         "1000 x 1000 values make 1e+06 jobs; expected at most 100000"),
        (["batch", TINY, "--grid", "run.seed=1,2", "--workers", "1000000"], "--workers 1e+06"),
    ]
    for args, said in cases:
        r = sdec(args)
        assert r.exit_code == 2 and said in r.output, (args[:3], r.output)
    assert time.monotonic() - t0 < 10
    table = tmp_path / "big.csv"
    table.write_text("run.seed\n" + "".join(f"{k}\n" for k in range(1, bt.MAX_JOBS + 2)))
    r = sdec(["batch", TINY, "--table", table, "-o", tmp_path / "b"])
    assert r.exit_code == 2 and "1e+05 rows (jobs); expected at most 100000" in r.output
    monkeypatch.setattr(bt, "MAX_TABLE_BYTES", 100)
    r = sdec(["batch", TINY, "--table", table, "-o", tmp_path / "b"])
    assert r.exit_code == 2 and f"--table {table}" in r.output and "MiB; expected" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.csv"]


def test_a_batch_whose_checkpoints_cannot_fit_on_the_disk_is_refused(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(1 << 30, 1 << 30, 1000))
    r = sdec(["batch", TINY, "--grid", "run.seed=1,2", "-o", tmp_path / "b"])
    assert r.exit_code == 2 and "2 jobs need ~" in r.output and "MiB free" in r.output
    assert not (tmp_path / "b").exists()


# --------------------------------------------------------------------------------------------
# 7. no silence

def test_large_studies_tell_their_validation(tmp_path, monkeypatch):
    monkeypatch.setattr(bt, "PROGRESS_S", 0.0)
    out = tmp_path / "b"
    r = sdec(["batch", TINY, "--grid", "run.seed=1,2,3", *SHORT, "-o", out, "--workers", "1"])
    assert r.exit_code == 0, r.output
    for k in (1, 2):
        assert f"batch: validating the jobs: {k} of 3 checked" in r.stderr
    assert "validating the jobs: 1 of 3" in (out / "batch.log").read_text()


def test_progress_lines_when_the_fraction_does_not_move(tmp_path, monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(runlog.time, "monotonic", lambda: clock[0])
    log = runlog.RunLog(tmp_path / "run.log", quiet=True)
    for k in range(1, 241):  # 30 s of a run whose strain does not move: no ETA
        clock[0] += 0.125
        log.bar(f"step {10 * k}  strain 0.000e+00  ETA <= nan s")
    log.close()
    lines = (tmp_path / "run.log").read_text().splitlines()
    assert len(lines) == 5, lines  # one every 5 s after the first bar
    assert all(line.startswith("progress ?: step ") and "not moved" in line for line in lines)
    assert "step 410 " in lines[0] and "step 2010 " in lines[-1]


def test_progress_lines_between_history_rows(tmp_path, monkeypatch):
    """A history interval longer than 5 s: the loop's calls still tell the step every 5 s."""
    clock = [100.0]
    monkeypatch.setattr(runlog.time, "monotonic", lambda: clock[0])
    log = runlog.RunLog(tmp_path / "run.log", quiet=True)
    log.bar("step 0  strain 0.000e+00  ETA <= 60 s")  # the first row
    for k in range(1, 121):  # 60 s of kernel calls of 0.5 s and no row
        clock[0] += 0.5
        log.alive(1000 * k)
    log.close()
    lines = [x for x in (tmp_path / "run.log").read_text().splitlines()
             if "between history rows" in x]
    assert len(lines) == 12, lines
    assert lines[0] == "progress: step 10000 (between history rows)"


def test_the_compile_line_only_with_a_cold_cache(tmp_path, monkeypatch):
    import numba

    cache = tmp_path / "numba"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(cache))
    assert not runlog.step_kernels_cached()
    (cache / "sdec_cli_x").mkdir(parents=True)
    (cache / "sdec_cli_x" / "integrate.advance_variant-469.py311.nbi").write_bytes(b"")
    assert runlog.step_kernels_cached()
    monkeypatch.undo()
    from sdec_cli.commands import runner

    for cold in (True, False):
        monkeypatch.setattr(runner, "step_kernels_cached", lambda: not cold)
        out = tmp_path / f"run{cold}"
        r = sdec(["run", TINY, "-o", out, *SHORT])
        assert r.exit_code == 0, r.output
        said = f"compiling the step kernels, first run only, about {runlog.COMPILE_SECONDS} s"
        assert (said in r.stderr) == cold and (said in (out / "run.log").read_text()) == cold


def test_sdec_new_cyclic_is_a_cyclic_compression_template(tmp_path):
    r = sdec(["new", "cyclic"])
    assert r.exit_code == 0, r.output
    deck = tmp_path / "cyclic.toml"
    deck.write_text(r.output)
    d = tomllib.loads(r.output)
    assert d["loading"]["programme"] == "compression" and d["loading"]["cycle_strain"] > 0
    assert "sdec new cyclic" in r.output.splitlines()[0]
    r = sdec(["check", deck, "--no-build"])
    assert r.exit_code == 0, r.output


def test_calibrate_exits_3_when_its_targets_are_not_reached(tmp_path):
    out = tmp_path / "cal"
    r = sdec(["calibrate", TINY, "--samples", "1", "--workers", "1", "--elastic-only",
              "--iterations", "1", "--target-poisson-ratio", "0.39", "-o", out, "--quiet"])
    assert r.exit_code == 3, r.output
    assert "elastic targets NOT reached" in r.output and "exit 3" in r.output
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert not rec["results"]["poisson_ratio"]["reached"]
    assert "error: elastic targets NOT reached" in (out / "calibration.log").read_text()


# --------------------------------------------------------------------------------------------
# 6. signals: one message, exit 1, within 2 s; resume hints that work

@pytest.mark.slow
def test_an_interrupted_batch_job_gives_a_hint_that_works_and_a_rerun_resumes(tmp_path):
    out = tmp_path / "b"
    args = ["batch", TINY, "--grid", "run.seed=1,2", *LONG, "-o", out, "--workers", "1"]
    proc = start(args)
    assert wait_for(out / "seed-1" / "run.log", "progress", proc), proc.communicate()
    time.sleep(0.5)
    code, err, took = stop(proc)
    if code == 0:
        pytest.skip("the batch finished before SIGTERM arrived")
    assert (code, "Traceback" in err) == (1, False), err
    assert took < 2.0, took
    assert err.count("sdec: error:") == 1 and "batch stopped by SIGTERM" in err
    assert "run the same `sdec batch` command again" in err
    res = {r["folder"]: r for r in bt_rows(out / "results.csv")}
    assert res["seed-1"]["status"] == "stopped"
    hint = res["seed-1"]["message"].split("`")[1]
    assert hint.startswith("sdec run ") and "--set run.seed=1" in hint
    assert "--set loading.stop_strain=0.05" in hint and f"-o {out / 'seed-1'}" in hint
    # the batch continues the interrupted job from its checkpoint
    r = sdec(args[:-2] + ["--workers", "1"])
    assert r.exit_code == 0, r.output
    assert "resuming from step" in (out / "seed-1" / "run.log").read_text()


def bt_rows(path: Path) -> list[dict]:
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_the_resume_hint_of_a_run_with_overrides_is_accepted(tmp_path):
    out = tmp_path / "r"
    proc = start(["run", TINY, "-o", out, *LONG, "--set", "output.history_every=20"])
    assert wait_for(out / "run.log", "progress", proc), proc.communicate()
    code, err, took = stop(proc)
    if code == 0:
        pytest.skip("the run finished before SIGTERM arrived")
    assert code == 1 and took < 2.0 and "Traceback" not in err, (code, took, err)
    hint = err.split("`")[1].split()
    assert hint[:2] == ["sdec", "run"] and "--set" in hint and hint[-1] == "--resume"
    r = sdec(hint[1:] + ["--set", "run.max_steps=3000", "--quiet"])
    assert r.exit_code == 0, r.output


@pytest.mark.slow
@pytest.mark.dask
def test_sigterm_ends_a_dask_batch_within_2_s_with_one_message(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "b"
    proc = start(["batch", TINY, "--grid", "run.seed=1,2,3,4", *LONG, "-o", out,
                  "--workers", "2"])
    assert wait_for(out / "batch.log", "to run", proc), proc.communicate()
    time.sleep(3.0)  # the workers inside their jobs
    code, err, took = stop(proc)
    assert code == 1, err
    assert took < 2.0, took
    assert err.count("sdec: ") == 1 and "batch stopped by SIGTERM" in err, err
    assert "leaked semaphore" not in err and "Traceback" not in err


@pytest.mark.slow
@pytest.mark.dask
def test_sigterm_ends_a_dask_calibration_within_2_s_and_keeps_its_record(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "c"
    proc = start(["calibrate", TINY, "--samples", "4", "--workers", "2", "-o", out])
    assert wait_for(out / "calibration.log", "strengths on 2 samples, round 1", proc)
    code, err, took = stop(proc)
    assert code == 1 and took < 2.0, (code, took, err)
    assert err.count("sdec: ") == 1 and "calibration stopped by SIGTERM" in err, err
    assert "leaked semaphore" not in err and "Traceback" not in err
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert rec["calibration"]["status"] == "stopped"


@pytest.mark.slow
def test_sigterm_ends_a_long_packing_within_2_s(tmp_path):
    out = tmp_path / "p"
    proc = start(["pack", TINY, "-o", out, "--set", "specimen.elements=1000000", "--set",
                  "specimen.diameter=0.1", "--set", "specimen.height=0.15"])
    time.sleep(8.0)  # inside the packing kernels
    code, err, took = stop(proc)
    assert (code, err.strip()) == (1, "sdec: stopped by SIGTERM"), err
    assert took < 2.0, took
    assert not out.exists()


def test_signal_handling_is_put_back_after_a_command(monkeypatch):
    """In a process that goes on (tests, scripts calling sdec_cli.cli.main), the handlers and
    the wakeup fd of the command are put back, and a later signal is not the watchdog's."""
    from sdec_cli import cli as cli_module

    before = (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT))
    with pytest.raises(SystemExit):
        cli_module.main(["--version"])
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    assert signal.set_wakeup_fd(-1) == -1 and not runlog._watching


@pytest.mark.slow
def test_the_watchdog_ends_a_main_thread_that_cannot_act_on_the_signal(tmp_path):
    """The main thread inside one long kernel call (nogil, as sdec's kernels are), where no
    Python handler runs: the watchdog thread ends the process with the message, exit 1."""
    code = ("import numba; from sdec_cli.io.runlog import stop_on_signals\n"
            "@numba.njit(nogil=True)\n"
            "def spin(n):\n"
            "    s = 0.0\n"
            "    for i in range(n):\n"
            "        s += (i % 7) * 1e-9\n"
            "    return s\n"
            "spin(10)\n"
            "with stop_on_signals():\n"
            "    print('ready', flush=True); spin(10 ** 12)\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.5)
    rc, err, took = stop(proc)
    assert (rc, err.strip()) == (1, "sdec: stopped by SIGTERM"), err
    assert runlog.GRACE_S <= took < 2.0, took


# --- found in review: a failed write under --force, a folder that appears during the build, a
# symlinked batch job folder


def test_a_failed_pack_under_force_keeps_the_users_files(tmp_path):
    out = tmp_path / "pk"
    assert sdec(["pack", TINY, "-o", out]).exit_code == 0
    (out / "notes.txt").write_text("mine")
    (out / "mydata").mkdir()
    (out / "mydata" / "precious.txt").write_text("mine too")
    (out / "packing.vtu").unlink()
    (out / "packing.vtu").mkdir()  # the write of packing.vtu fails
    r = sdec(["pack", TINY, "-o", out, "--force"])
    assert r.exit_code == 2 and "cannot write" in r.output, r.output
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "mydata" / "precious.txt").read_text() == "mine too"
    assert not (out / "packing.h5").exists()  # what this command wrote is gone


def test_a_folder_that_appears_during_the_build_is_not_emptied(tmp_path, monkeypatch):
    """Two runs into one new -o: the second finds the first's finished folder after its build
    and is refused, instead of replacing it without --force."""
    out = tmp_path / "race"
    assert sdec(["run", TINY, "-o", out] + SHORT).exit_code == 0
    first = (out / "history.csv").read_bytes()
    with pytest.raises(Exception) as exc:
        folders.fresh_folder(out, "run")
    assert "appeared while this command was building" in str(exc.value)
    assert (out / "history.csv").read_bytes() == first
    folders.fresh_folder(out, "run", replace=True).release()  # --force replaces it


def test_a_symlinked_batch_job_folder_is_refused_and_its_target_kept(tmp_path):
    other = tmp_path / "other"
    assert sdec(["run", TINY, "-o", other] + SHORT).exit_code == 0
    before = (other / "history.csv").read_bytes()
    job = tmp_path / "study" / "seed-3"
    job.parent.mkdir()
    job.symlink_to(other)
    report = bt.run_job(TINY, str(job), SHORT[1::2] + ["run.seed=3"])
    assert not report["ok"] and "symbolic link" in report["message"]
    assert (other / "history.csv").read_bytes() == before


def test_outputs_that_cannot_fit_on_the_disk_are_refused_before_the_build(tmp_path,
                                                                           monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10 << 20, 9 << 20, 1 << 20))
    out = tmp_path / "full"
    r = sdec(["run", TINY, "-o", out, "--set", "output.snapshot_every=10"])
    assert r.exit_code == 2 and "output.snapshot_every" in r.output and "MiB free" in r.output
    assert not out.exists()


def test_a_pipe_or_a_device_as_the_deck_or_an_input_file_is_refused_at_once(tmp_path):
    fifo = tmp_path / "deck.fifo"
    os.mkfifo(fifo)  # reading it would wait for a writer forever
    r = sdec(["check", "--no-build", fifo])
    assert r.exit_code == 2 and "not a regular file" in r.output, r.output
    deck = tmp_path / "d.toml"
    deck.write_text(Path(TINY).read_text() + '\n')
    r = sdec(["check", "--no-build", deck, "--set", 'specimen.packing_file="/dev/zero"'])
    assert r.exit_code == 2 and "not a regular file" in r.output, r.output
    r = sdec(["check", "--no-build", deck, "--set", f'specimen.packing_file="{tmp_path}"'])
    assert r.exit_code == 2 and "is a folder" in r.output, r.output
