"""Where the calibration samples run: serially in this process, on a Dask LocalCluster of
single-threaded worker processes, or on the workers of an existing scheduler (``--scheduler``).

An executor runs a list of (seed, resolved deck dict) tasks through the sample function of
:mod:`sdec_cli.calibrate.samples` named ``fn`` and reports each outcome to ``done(index, seed,
result)`` or ``failed(index, seed, attempt, exc)``; ``failed`` decides (it raises on the second
attempt), a failed task is submitted once more.
"""

from __future__ import annotations

import os

from sdec_cli.calibrate.samples import call
from sdec_cli.errors import SdecError, UsageError
from sdec_cli.scheduler import probe_scheduler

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
        except BaseException:
            self.client.cancel([m[0] for m in meta.values()])
            raise

    def close(self) -> None:
        for what in (self.client, self.cluster):
            if what is not None:
                try:
                    what.close()
                except Exception:  # noqa: BLE001 - teardown must not hide the real outcome
                    pass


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
    import logging

    from distributed import Client, LocalCluster

    env = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    if os.environ.get("SDEC_CACHE"):
        env["SDEC_CACHE"] = os.environ["SDEC_CACHE"]
    if scheduler is not None:
        if "://" not in scheduler:
            scheduler_addr = f"tcp://{scheduler}"
        else:
            scheduler_addr = scheduler
        import dask
        from dask.utils import parse_timedelta
        from distributed.comm.addressing import parse_address, parse_host_port

        try:  # a malformed address fails here, before a Client exists
            scheme, loc = parse_address(scheduler_addr)
            if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
                host, port = parse_host_port(loc)
                if not host or not port:
                    raise ValueError("expected HOST:PORT")
        except (ValueError, TypeError) as exc:
            raise UsageError(f"--scheduler {scheduler}: not a scheduler address like "
                             f"tcp://127.0.0.1:8786 ({exc})") from None

        # dask's connect timeout (distributed.comm.timeouts.connect), at most CONNECT_TIMEOUT
        timeout = min(CONNECT_TIMEOUT, parse_timedelta(
            dask.config.get("distributed.comm.timeouts.connect", CONNECT_TIMEOUT), "s"))
        probe_scheduler(scheduler, scheduler_addr, timeout)  # the whole exchange, bounded
        try:
            client = Client(scheduler_addr, set_as_default=False, timeout=timeout)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise UsageError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                             f"({type(exc).__name__}: {exc})") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError) as exc:
            client.close()
            raise UsageError(f"--scheduler {scheduler}: the scheduler has no workers after "
                             f"60 s ({exc}); start some with `dask worker {scheduler_addr} "
                             "--nthreads 1`") from None
        info = client.scheduler_info()
        nw = len(info.get("workers", {}))
        threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        return _Dask(client, None, f"Dask scheduler {scheduler_addr} ({nw} workers, "
                     f"{threads} threads)")
    n = max(1, min(workers or _cores(), samples))
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL, env=env)
        client = Client(cluster, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - e.g. no ports, no processes
        raise SdecError(f"cannot start a local Dask cluster of {n} workers: "
                        f"{type(exc).__name__}: {exc} (from a Python script, call "
                        "calibrate_job under `if __name__ == \"__main__\":`; or use "
                        "--workers 1)") from None
    return _Dask(client, cluster, f"Dask LocalCluster ({n} worker processes, 1 thread each)")


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1

