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
