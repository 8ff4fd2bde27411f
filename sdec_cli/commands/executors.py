"""Where the tasks of ``sdec calibrate`` (samples) and ``sdec batch`` (jobs) run, and what
``--workers`` means for both: N tasks at a time, each in a Dask worker process of its own;
``--workers 1`` one at a time in this process (no Dask needed); no ``--workers``: one worker
per core, at most one per task (and a single task in this process).  ``--workers 0`` is
refused: sdec's ``run.threads = 0`` means "choose for me", so a 0 could be read either way.

An executor runs ``fn(*args)`` for each ``(label, args)`` of a list (``fn`` a module-level
function, as Dask pickles it by name) and reports each outcome to ``done(index, result)`` or
``failed(index, attempt, exc)``; ``failed`` decides: it returns True to submit the task once
more (``attempt`` counts from 1), False to drop it, or raises to stop everything.
"""

from __future__ import annotations

import os

from sdec_cli.errors import UsageError
from sdec_cli.commands.scheduler import close_dask, dask_client

CONNECT_TIMEOUT = 10.0  # s, to reach a --scheduler
WORKERS_TIMEOUT = 60.0  # s, for a reached scheduler to show one worker
WORKERS_PER_CORE = 4  # local worker processes at most, per core of this machine
SERIAL_HINT = "--workers 1 runs the tasks in this process"


def cores() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_workers(workers: int | None) -> None:
    """A UsageError for a ``--workers`` below 1 or more than this machine can start (each
    worker a process): told before anything is allocated."""
    if workers is None:
        return
    if workers < 1:
        raise UsageError(f"--workers {workers:.3g}: expected at least 1 (1 runs the tasks one "
                         "after the other in this process, N runs N at a time in Dask worker "
                         "processes; leave it out for one worker per core)")
    limit = WORKERS_PER_CORE * cores()
    if workers > limit:
        raise UsageError(f"--workers {workers:.3g}: expected at most {limit} local worker "
                         f"processes ({WORKERS_PER_CORE} per core of this machine)")


class Serial:
    """Every task in this process, one after the other."""

    description = "serial, in this process"
    in_process = True

    def map(self, fn, tasks: list[tuple[str, tuple]], done, failed) -> None:
        for index, (_, args) in enumerate(tasks):
            attempt = 1
            while True:
                try:
                    result = fn(*args)
                except Exception as exc:  # noqa: BLE001 - failed() decides: retry, drop, stop
                    if failed(index, attempt, exc):
                        attempt += 1
                        continue
                    break
                done(index, result)
                break

    def close(self) -> None:
        pass


class DaskPool:
    """The tasks on a Dask client (a LocalCluster of ours, or a ``--scheduler``'s workers)."""

    in_process = False

    def __init__(self, client, cluster, description: str):
        self.client, self.cluster, self.description = client, cluster, description
        self.stopped = False  # by a signal: close at once

    def map(self, fn, tasks: list[tuple[str, tuple]], done, failed) -> None:
        import uuid

        from distributed import as_completed

        meta: dict = {}

        def submit(index: int, attempt: int):  # a key of its own (labels may repeat)
            label, args = tasks[index]
            fut = self.client.submit(fn, *args, pure=False, retries=0,
                                     key=f"sdec-{label}-try{attempt}-{uuid.uuid4().hex[:12]}")
            meta[fut.key] = (fut, index, attempt)
            return fut

        queue = as_completed([submit(i, 1) for i in range(len(tasks))], loop=self.client.loop)
        try:
            for fut in queue:
                _, index, attempt = meta.pop(fut.key)
                if fut.status == "finished":
                    done(index, fut.result())
                    continue
                try:
                    exc = fut.exception()
                except Exception as err:  # noqa: BLE001 - e.g. a cancelled future
                    exc = err
                if failed(index, attempt, exc):
                    queue.add(submit(index, attempt + 1))
        except BaseException as exc:
            self.stopped = isinstance(exc, KeyboardInterrupt)
            self.client.cancel([m[0] for m in meta.values()])
            raise

    def close(self) -> None:
        close_dask(self.client, self.cluster, now=self.stopped)


def make_executor(workers: int | None, scheduler: str | None, tasks: int, say,
                  what: str = "tasks"):
    """The executor for ``tasks`` tasks at most at a time (``what`` names them in the note):
    serial for ``--workers 1``, for no task, for a single task with no ``--workers`` and
    without Dask (with a note); else ``scheduler``'s workers or a LocalCluster of
    ``--workers`` processes (default: the cores), at most one per task.  A UsageError for a
    bad ``--workers`` or a bad address."""
    check_workers(workers)
    if tasks == 0 or (scheduler is None and (workers == 1 or (workers is None and tasks == 1))):
        return Serial()
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise UsageError("--scheduler needs Dask: pip install 'sdec[cluster]' (dask and "
                             "distributed)") from None
        say(f"Dask is not installed (pip install 'sdec[cluster]'): the {what} run serially "
            "in this process")
        return Serial()
    n = max(1, min(workers or cores(), tasks))
    return DaskPool(*dask_client(scheduler, n, CONNECT_TIMEOUT, SERIAL_HINT, WORKERS_TIMEOUT))
