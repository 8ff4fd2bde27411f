"""2 threads against 1 in one process, alternated call by call: the ratio on a shared machine.

    PYTHONPATH=. python benchmarks/bench_threads_ab.py [--specimen 2000] [--threads 2]
        [--rounds 40] [--steps 300] [--busy] [--auto]

Builds a benchmark specimen under compression (``_common.build_loading``), then for each round
makes ``--steps`` steps on 1 thread and the same on ``--threads`` threads (the order swapped
every round) and prints the median, the quartiles and the extremes of the per-round speed-up
(1-thread wall time / N-thread wall time).  Each round also measures how many cores' worth the
machine gives N threads at that moment (:func:`capacity`: N independent loops, no sharing):
a virtual machine's cores can be throttled by its host while it looks idle (2 vCPUs gave
1.03-1.09 cores' worth at times on 16 Dec), and no kernel can beat that.  Alternating short calls in one process makes
both counts see the same load, which drifts by the minute on a shared machine; ``--busy`` runs
one CPU-bound process per core beside (the machine "as busy as it has cores").
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from _common import build_loading, record  # noqa: E402


@numba.njit(parallel=True, cache=True)
def _independent(iters, team, out):
    for t in numba.prange(team):
        x = 0.0
        for _ in range(iters):
            x = x * 0.9999999 + 1.0
        out[t] = x


def capacity(threads: int, iters: int = 10_000_000) -> float:
    """How many cores' worth the machine gives ``threads`` threads now: the same independent
    work on each thread (no sharing, no barrier), threads x (1-thread time) / (time)."""
    out = np.zeros(threads)
    best = {}
    for k in (1, threads, 1, threads):  # the faster of two of each
        numba.set_num_threads(k)
        t0 = time.perf_counter()
        _independent(iters, k, out)
        best[k] = min(best.get(k, np.inf), time.perf_counter() - t0)
    return threads * best[1] / best[threads]


def burn(stop):
    x = 0.0
    while not stop.is_set():
        for _ in range(100000):
            x = x * 0.999 + 1.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimen", default="2000")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--busy", action="store_true", help="one CPU-bound process per core beside")
    ap.add_argument("--auto", action="store_true",
                    help="the N-thread side as run.threads = 0 runs it: the governor "
                         "(sdec_cli.governor) choosing each call's count, calls of at most "
                         "0.5 s as the run loop makes them")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    _, sim = build_loading(args.specimen, 200)  # compiles at both counts below
    numba.set_num_threads(1)
    sim.advance(10)
    stop = mp.Event()
    burners = []
    if args.busy:
        burners = [mp.Process(target=burn, args=(stop,)) for _ in range(os.cpu_count() or 1)]
        for b in burners:
            b.start()
        time.sleep(1.0)
    m = sim.state.links.m
    capacity(args.threads, 1000)  # compiled
    gov = None
    if args.auto:  # (trees without a governor can run the rest)
        from sdec_cli.governor import Governor
        from sdec_cli.loop import call_steps, next_per_step
        gov = Governor(args.threads, sim.set_threads, lambda: sim.alone_steps)

    plan = {"per_step": 0.0}  # the loop's speed estimate, kept from segment to segment

    def governed(steps: int) -> None:
        """``steps`` steps as the run loop makes them with run.threads = 0 (loop.Run._loop:
        one step first, then calls of MAX_CALL_SECONDS, probes of PROBE_SECONDS)."""
        while steps > 0:
            per_step = plan["per_step"]
            probe = gov.plan()
            n = call_steps(steps, per_step, gov if probe else None)
            t0 = time.perf_counter()
            sim.advance(n)
            w = time.perf_counter() - t0
            gov.done(n, w)
            plan["per_step"] = next_per_step(w, n, per_step)
            steps -= n

    ratios, r1, rn, cap = [], [], [], []
    try:
        for r in range(args.rounds):
            t = {}
            for k in ((1, args.threads) if r % 2 == 0 else (args.threads, 1)):
                if gov is not None and k > 1:
                    sim.set_threads(gov.count)
                    t0 = time.perf_counter()
                    governed(args.steps)
                else:
                    numba.set_num_threads(k)
                    t0 = time.perf_counter()
                    sim.advance(args.steps)
                t[k] = time.perf_counter() - t0
            ratios.append(t[1] / t[args.threads])
            cap.append(capacity(args.threads))
            r1.append(m * args.steps / t[1] / 1e6)
            rn.append(m * args.steps / t[args.threads] / 1e6)
    finally:
        stop.set()
        for b in burners:
            b.join()
    q = np.percentile(ratios, [0, 25, 50, 75, 100])
    eff = np.array(ratios) / np.array(cap)
    record(f"{args.threads} threads against 1, alternated in one process",
           ["specimen", "links", "threads", "rounds x steps", "burners", "median speed-up",
            "quartiles", "range", "cores' worth (median)", "speed-up / cores' worth",
            "1 thread M link-upd/s", f"{args.threads} threads"],
           [[args.specimen, m, args.threads, f"{args.rounds} x {args.steps}", len(burners),
             f"{q[2]:.2f}x", f"{q[1]:.2f}-{q[3]:.2f}", f"{q[0]:.2f}-{q[4]:.2f}", float(np.median(cap)),
             float(np.median(eff)),
             float(np.median(r1)), float(np.median(rn))]],
           note=(f"GOMP_SPINCOUNT={os.environ.get('GOMP_SPINCOUNT')}"
                 + (f"; N threads = run.threads 0, governed: {gov.summary()}" if gov else "")))

if __name__ == "__main__":
    main()
