"""Whether a ``--scheduler`` address holds a Dask scheduler, told within a bounded time
(``sdec calibrate`` and ``sdec batch`` ask before they create a Client)."""

from __future__ import annotations

from sdec_cli.errors import UsageError


def probe_scheduler(scheduler: str, address: str, timeout: float) -> None:
    """Connect to ``address`` and ask who it is, all within ``timeout`` seconds (a thread of its
    own, so a peer that accepts and then sends garbage or nothing cannot hold the command);
    a UsageError unless a Dask scheduler answers.  No Client exists before this passes."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor
    from concurrent.futures import TimeoutError as FutureTimeout

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    def ask():
        return asyncio.run(asyncio.wait_for(identity(), timeout))

    pool = ThreadPoolExecutor(1, thread_name_prefix="sdec-probe")
    head = f"--scheduler {scheduler}: cannot connect to a Dask scheduler"
    try:
        answer = pool.submit(ask).result(timeout + 2.0)
    except (FutureTimeout, TimeoutError):
        raise UsageError(f"{head}: no Dask scheduler answers there within {timeout:g} s; "
                         "expected the address of a running `dask scheduler`") from None
    except Exception as exc:  # noqa: BLE001 - garbage from the peer can fail in any way
        raise UsageError(f"{head}: no Dask scheduler answers there ({type(exc).__name__}: "
                         f"{str(exc)[:200]})") from None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    if not (isinstance(answer, dict) and answer.get("type") == "Scheduler"):
        raise UsageError(f"{head}: no Dask scheduler answers there (the peer answered "
                         f"{str(answer)[:100]!r}); expected the address of a running "
                         "`dask scheduler`")


# every worker process runs one single-threaded job at a time
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1"}


def dask_client(scheduler: str | None, workers: int, connect_timeout: float,
                serial_hint: str, workers_timeout: float = 60.0):
    """``(client, cluster, description)``: connected to ``scheduler`` (the whole exchange
    within ``connect_timeout`` s, or dask's own connect timeout if shorter) or on a new
    LocalCluster of ``workers`` single-threaded processes (``cluster`` None for a
    scheduler).  A bad, unreachable or worker-less address is a UsageError; a LocalCluster
    that cannot start an SdecError ending with ``serial_hint``.  Dask must be importable."""
    import logging
    import os
    import warnings

    import dask
    from dask.utils import parse_timedelta
    from distributed import Client, LocalCluster
    from distributed.comm.addressing import parse_address, parse_host_port

    from sdec_cli.errors import SdecError

    if scheduler is None:
        env = dict(WORKER_ENV)
        if os.environ.get("SDEC_CACHE"):
            env["SDEC_CACHE"] = os.environ["SDEC_CACHE"]
        try:
            with warnings.catch_warnings():  # its HTTP server moves off a busy port 8787
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL,
                                       env=env)
            return (Client(cluster, set_as_default=False), cluster,
                    f"Dask LocalCluster ({workers} processes, 1 thread each)")
        except Exception as exc:  # noqa: BLE001 - no ports, no processes...
            raise SdecError(f"cannot start a Dask LocalCluster of {workers} workers "
                            f"({type(exc).__name__}: {exc}); from a Python script, call it "
                            f"under `if __name__ == \"__main__\":`; {serial_hint}") from None
    address = scheduler if "://" in scheduler else f"tcp://{scheduler}"
    try:  # a malformed address fails here, before any connection
        scheme, where = parse_address(address)
        if scheme in ("tcp", "tls", "ws", "wss", "ucx") and not all(parse_host_port(where)):
            raise ValueError("expected HOST:PORT")
    except (ValueError, TypeError) as exc:
        raise UsageError(f"--scheduler {scheduler}: not a scheduler address: not an address "
                         f"like tcp://127.0.0.1:8786 ({exc})") from None
    limit = parse_timedelta(dask.config.get("distributed.comm.timeouts.connect",
                                            connect_timeout), "s")
    timeout = min(connect_timeout, limit or connect_timeout)
    probe_scheduler(scheduler, address, timeout)  # the whole exchange, bounded
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise UsageError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler: no "
                         f"Dask scheduler answers there ({type(exc).__name__}: {exc})") from None
    try:
        client.wait_for_workers(1, timeout=workers_timeout)
    except (OSError, TimeoutError):
        client.close()
        raise UsageError(f"--scheduler {scheduler}: no worker joined within "
                         f"{workers_timeout:.0f} s (start them with `dask worker {address} "
                         "--nthreads 1`)") from None
    info = client.scheduler_info().get("workers", {})
    threads = sum(w.get("nthreads", 1) for w in info.values())
    return client, None, f"Dask scheduler {address} ({len(info)} workers, {threads} threads)"


def close_dask(client, cluster, now: bool = False) -> None:
    """Close a Client and its LocalCluster (None for a ``--scheduler``'s); ``now`` (after a
    signal): the local workers are stopped within half a second, their running jobs with them,
    instead of the 4 s a worker waits for its task (the whole exit stays under 2 s)."""
    if now and cluster is not None:
        import asyncio

        async def stop_workers():
            await asyncio.gather(*(w.close(timeout=0.5) for w in list(cluster.workers.values())),
                                 return_exceptions=True)

        try:
            cluster.sync(stop_workers)
        except Exception:  # noqa: BLE001 - shutting down must not hide the outcome
            pass
    for part in (client, cluster):
        try:
            if part is not None:
                part.close()
        except Exception:  # noqa: BLE001 - shutting down must not hide the outcome
            pass
