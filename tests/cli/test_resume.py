"""Checkpoints: a run killed at a random moment and resumed equals the uninterrupted run."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
ARGS = ["--set", "run.checkpoint_every=400", "--set", "output.history_every=40",
        "--set", "output.snapshot_every=800", "--set", "loading.stop_post_peak=0",
        "--set", "loading.stop_strain=0.006", "--quiet"]


def cli_run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def state_arrays(path):
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
        attrs = {k: f.attrs[k] for k in ("step", "time", "history_rows")}
    return out, attrs


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    r = cli_run(["run", TINY, "-o", str(out)] + ARGS)
    assert r.exit_code == 0, r.output
    return out


def start(out):
    return subprocess.Popen([sys.executable, "-m", "sdec_cli", "run", TINY, "-o", str(out)] + ARGS,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_checkpoint(proc, out, timeout=120):
    t0 = time.time()
    while not (out / "state.h5").exists():
        if proc.poll() is not None or time.time() - t0 > timeout:
            return False
        time.sleep(0.01)
    return True


def assert_same(run, reference, snapshots=True):
    assert (run / "history.csv").read_bytes() == (reference / "history.csv").read_bytes()
    a, aa = state_arrays(run / "state.h5")
    b, ba = state_arrays(reference / "state.h5")
    assert aa == ba
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    if snapshots:
        assert (run / "snapshots.pvd").read_text() == (reference / "snapshots.pvd").read_text()


@pytest.mark.slow
def test_sigkill_then_resume_is_identical(reference, tmp_path):
    rng = random.Random(os.getpid())
    for attempt in range(4):
        out = tmp_path / f"killed{attempt}"
        proc = start(out)
        assert wait_for_checkpoint(proc, out), proc.communicate()
        time.sleep(rng.uniform(0.0, 0.4) / (attempt + 1))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            break
        proc.wait()
    else:
        pytest.skip("the run always finished before it could be killed")
    r = cli_run(["run", TINY, "-o", str(out), "--resume"] + ARGS)
    assert r.exit_code == 0, r.output
    assert_same(out, reference, snapshots=False)  # the stopped run left a final snapshot


@pytest.mark.slow
def test_sigterm_checkpoints_exits_1_and_resumes(reference, tmp_path):
    out = tmp_path / "term"
    proc = start(out)
    assert wait_for_checkpoint(proc, out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before SIGTERM arrived")
    assert proc.returncode == 1
    assert "SIGTERM" in err and "--resume" in err and "Traceback" not in err
    r = cli_run(["run", TINY, "-o", str(out), "--resume"] + ARGS)
    assert r.exit_code == 0, r.output
    assert_same(out, reference, snapshots=False)  # the stopped run left a final snapshot


def test_resume_refuses_a_changed_deck_or_a_finished_run(reference, tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in reference.iterdir()}
    r = cli_run(["run", TINY, "-o", str(reference), "--resume"] + ARGS)
    assert r.exit_code == 2 and "has finished" in r.output
    after = {p.name: p.stat().st_mtime_ns for p in reference.iterdir()}
    assert before == after  # a refused resume writes nothing
    r = cli_run(["run", TINY, "-o", str(reference), "--resume", "--set",
                 "material.cohesion=9e6"] + ARGS)
    assert r.exit_code == 2 and "material.cohesion" in r.output
    r = cli_run(["run", TINY, "-o", str(tmp_path / "nothing"), "--resume"] + ARGS)
    assert r.exit_code == 2 and "does not exist" in r.output


@pytest.mark.slow
def test_a_run_stopped_by_the_step_limit_continues_with_more_steps(reference, tmp_path):
    out = tmp_path / "limited"
    r = cli_run(["run", TINY, "-o", str(out), "--set", "run.max_steps=1200"] + ARGS)
    assert r.exit_code == 0, r.output
    r = cli_run(["run", TINY, "-o", str(out), "--resume", "--set", "run.max_steps=1200"] + ARGS)
    assert r.exit_code == 2 and "raise run.max_steps" in r.output
    r = cli_run(["run", TINY, "-o", str(out), "--resume"] + ARGS)
    assert r.exit_code == 0, r.output
    assert_same(out, reference, snapshots=False)  # the stopped run left a final snapshot


def test_a_checkpoint_of_an_older_state_format_is_refused_with_a_reason(tmp_path):
    out = tmp_path / "old"
    r = cli_run(["run", TINY, "-o", str(out), "--set", "run.max_steps=400"] + ARGS)
    assert r.exit_code == 0, r.output
    with h5py.File(out / "state.h5", "r+") as f:
        del f.attrs["state_format"]  # as written before the links were put in partition order
        del f.attrs["sha256"]  # and before checkpoints carried a checksum
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = cli_run(["run", TINY, "-o", str(out), "--resume"] + ARGS)
    assert r.exit_code == 2 and "state format 1" in r.output, r.output
    assert before == {p.name: p.stat().st_mtime_ns for p in out.iterdir()}


def test_a_checkpoint_of_state_format_3_is_refused(tmp_path):
    """Format 3 held the pairs in the former nested-dissection order and the whole pair force
    in elements/force: read as format 4 it would continue another run, silently."""
    out = tmp_path / "old3"
    r = cli_run(["run", TINY, "-o", str(out), "--set", "run.max_steps=400"] + ARGS)
    assert r.exit_code == 0, r.output
    with h5py.File(out / "state.h5", "r+") as f:
        f.attrs["state_format"] = 3
        del f.attrs["sha256"]
    r = cli_run(["run", TINY, "-o", str(out), "--resume"] + ARGS)
    assert r.exit_code == 2 and "state format 3" in r.output, r.output
