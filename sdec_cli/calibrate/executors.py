"""Where the calibration samples run: serially in this process, on a Dask LocalCluster of
single-threaded worker processes, or on the workers of an existing scheduler (``--scheduler``).

An executor runs a list of (seed, resolved deck dict) tasks through the sample function of
:mod:`sdec_cli.calibrate.samples` named ``fn`` and reports each outcome to ``done(index, seed,
result)`` or ``failed(index, seed, attempt, exc)``; ``failed`` decides (it raises on the second
attempt), a failed task is submitted once more.
"""

from __future__ import annotations

from sdec_cli.calibrate.samples import call
from sdec_cli.errors import UsageError
from sdec_cli.scheduler import close_dask, cores, dask_client

CONNECT_TIMEOUT = 10.0  # s, to reach a --scheduler


class _Serial:
    description = "serial, in this process"

    def run(self, fn: str, tasks: list[tuple[int, dict]], done, failed) -> None:
        for index, (seed, resolved) in enumerate(tasks):
            for attempt in (1, 2):
                try:
                    result = call(fn, resolved, seed)
                except Exception as exc:  # noqa: BLE001 - reported, retried once, then fatal
                    failed(index, seed, attempt, exc)
                    continue
                done(index, seed, result)
                break

    def close(self) -> None:
        pass


class _Dask:
    def __init__(self, client, cluster, description: str):
        self.client, self.cluster, self.description = client, cluster, description
        self.stopped = False

    def run(self, fn: str, tasks: list[tuple[int, dict]], done, failed) -> None:
        import uuid

        from distributed import as_completed

        meta: dict = {}

        def submit(index, seed, resolved, attempt):
            fut = self.client.submit(call, fn, resolved, seed, pure=False,
                                     key=f"sdec-{fn}-seed{seed}-try{attempt}-"
                                         f"{uuid.uuid4().hex[:8]}")
            meta[fut.key] = (fut, index, seed, resolved, attempt)
            return fut

        queue = as_completed([submit(i, s, r, 1) for i, (s, r) in enumerate(tasks)],
                             loop=self.client.loop)
        try:
            for fut in queue:
                _, index, seed, resolved, attempt = meta.pop(fut.key)
                if fut.status == "finished":
                    done(index, seed, fut.result())
                    continue
                try:
                    exc = fut.exception()
                except Exception as err:  # noqa: BLE001 - e.g. a cancelled future
                    exc = err
                failed(index, seed, attempt, exc)  # raises on the second attempt
                queue.add(submit(index, seed, resolved, attempt + 1))
        except BaseException as exc:
            self.stopped = isinstance(exc, KeyboardInterrupt)  # a signal: close at once
            self.client.cancel([m[0] for m in meta.values()])
            raise

    def close(self) -> None:
        close_dask(self.client, self.cluster, now=self.stopped)


def make_executor(workers: int | None, scheduler: str | None, samples: int, log):
    """Connect to ``scheduler``, start a LocalCluster of ``workers`` processes, or run
    serially (one worker, or Dask missing).  Raises UsageError on a bad address."""
    if scheduler is None and workers == 1:
        return _Serial()
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise UsageError("--scheduler needs Dask: pip install 'sdec[cluster]' (dask and "
                             "distributed)") from None
        log("Dask is not installed (pip install 'sdec[cluster]'): running the samples "
            "serially in this process")
        return _Serial()
    n = max(1, min(workers or cores(), samples)) if scheduler is None else 0
    return _Dask(*dask_client(scheduler, n, CONNECT_TIMEOUT, "--workers 1 runs serially"))
