"""`--workers` means one thing for `sdec calibrate` and `sdec batch` (sdec_cli/commands/executors.py):
N tasks at a time in Dask worker processes, 1 one after the other in this process, 0 and below
refused with one message; the executors' retry rule; the same bits serially and on Dask."""

import sys
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.commands import executors
from sdec_cli.cli import cli
from sdec_cli.errors import UsageError

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
SHORT = ["--set", "run.max_steps=300", "--set", "output.snapshot_every=0"]
WHAT = {"calibrate": ["--samples", "2"], "batch": ["--grid", "run.seed=1,2"]}


def run(args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.parametrize("command", ["calibrate", "batch"])
@pytest.mark.parametrize("workers", ["0", "-2"])
def test_workers_below_one_is_refused_by_both_commands(command, workers, tmp_path):
    out = tmp_path / "out"
    r = run([command, TINY, *WHAT[command], "--workers", workers, "-o", out])
    assert r.exit_code == 2, r.output
    assert f"--workers {workers}: expected at least 1 (1 runs the tasks one after the other " \
           "in this process" in r.output
    assert "Traceback" not in r.output and not out.exists()


def test_both_commands_document_the_same_meaning():
    helps = [run([command, "--help"]).output for command in ("calibrate", "batch")]
    for h in helps:
        assert "--workers N" in h and "1: one after the other" in " ".join(h.split())
    said = [" ".join(h.split("--workers N", 1)[1].split("--scheduler", 1)[0].split())
            for h in helps]
    assert said[0] == said[1]


@pytest.mark.parametrize("workers, tasks, serial", [
    (1, 5, True), (None, 1, True), (None, 0, True), (2, 5, False), (None, 5, False)])
def test_which_executor(workers, tasks, serial, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # a Dask pool would say so
    notes = []
    ex = executors.make_executor(workers, None, tasks, notes.append, "jobs")
    assert isinstance(ex, executors.Serial)
    assert (notes == []) == serial, notes
    if not serial:
        assert notes == ["Dask is not installed (pip install 'sdec[cluster]'): the jobs run "
                         "serially in this process"]


def test_check_workers_bounds():
    executors.check_workers(None)
    executors.check_workers(1)
    executors.check_workers(executors.WORKERS_PER_CORE * executors.cores())
    for bad in (0, -1, executors.WORKERS_PER_CORE * executors.cores() + 1):
        with pytest.raises(UsageError, match=f"--workers {bad}"):
            executors.check_workers(bad)


def _square(x):
    return x * x


def _fails_first(x, folder):
    """Fails the first call for each x (a file remembers it, in any process)."""
    mark = Path(folder) / f"{x}"
    if not mark.exists():
        mark.touch()
        raise RuntimeError(f"first call of {x}")
    return x * x


class _Flaky:
    """Fails the first ``fails`` calls for each x."""

    def __init__(self, fails):
        self.fails, self.calls = fails, {}

    def __call__(self, x):
        self.calls[x] = self.calls.get(x, 0) + 1
        if self.calls[x] <= self.fails:
            raise RuntimeError(f"call {self.calls[x]} of {x}")
        return x * x


@pytest.mark.parametrize("fails, retry, want", [
    (0, False, {0: 0, 1: 1, 2: 4}),  # no failure
    (1, True, {0: 0, 1: 1, 2: 4}),  # each failed once, retried: done
    (1, False, {}),  # failures dropped
    (2, True, {}),  # the rule allows one retry only
])
def test_serial_retries_as_failed_decides(fails, retry, want):
    fn, results, failures = _Flaky(fails), {}, []

    def failed(index, attempt, exc):
        failures.append((index, attempt))
        return retry and attempt < 2

    executors.Serial().map(fn, [(f"x{x}", (x,)) for x in range(3)],
                           lambda i, r: results.__setitem__(i, r), failed)
    assert results == want
    tries = min(fails, 2 if retry else 1)
    assert failures == [(i, a) for i in range(3) for a in range(1, tries + 1)]


@pytest.mark.slow
@pytest.mark.dask
def test_dask_pool_gives_what_serial_gives(tmp_path):
    distributed = pytest.importorskip("distributed")
    tasks = [("same label", (x,)) for x in range(5)]  # labels may repeat
    serial: dict = {}
    executors.Serial().map(_square, tasks, serial.__setitem__, lambda *a: False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        pool = executors.DaskPool(distributed.Client(cluster, set_as_default=False), None,
                                  "test")
        try:
            got: dict = {}
            pool.map(_square, tasks, got.__setitem__, lambda *a: False)
            again, failures = {}, []
            pool.map(_fails_first, [(f"ff{x}", (x, str(tmp_path))) for x in range(5)],
                     again.__setitem__,
                     lambda i, attempt, exc: failures.append(i) or attempt < 2)
        finally:
            pool.client.close()
    assert got == serial == {i: x * x for i, x in enumerate(range(5))}
    assert again == serial and sorted(failures) == list(range(5))


@pytest.mark.slow
def test_workers_1_runs_both_commands_in_this_process(tmp_path):
    out = tmp_path / "batch"
    r = run(["batch", TINY, "--grid", "run.seed=1", *SHORT, "-o", out, "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert "(serial, in this process)" in r.stderr
    out = tmp_path / "cal"
    r = run(["calibrate", TINY, "--samples", "2", "--workers", "1", "--elastic-only",
             "--iterations", "1", "-o", out, "--quiet"])
    assert r.exit_code in (0, 3), r.output
    rec = tomllib.loads((out / "calibration.toml").read_text())
    assert rec["calibration"]["executor"] == "serial, in this process"
