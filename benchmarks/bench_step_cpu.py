"""Per-core speed of the whole step on a busy machine: the CPU time, not the wall time.

    PYTHONPATH=<tree> python benchmarks/bench_step_cpu.py [SPECIMEN] [THREADS] [CALLS] [STEPS]

Builds the benchmark specimen under compression (``_common.build_loading``), then makes CALLS
calls of STEPS steps and prints M link-updates/s from the fastest wall time, the median and
the smallest process CPU time of a call.  Run it alternately with the trees to compare
(``PYTHONPATH=/old/tree`` then ``PYTHONPATH=/new/tree``, several rounds): with other processes
on the cores the smallest CPU time of many short calls is the steadiest figure.
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from _common import build_loading  # noqa: E402


def main():
    name = sys.argv[1] if len(sys.argv) > 1 else "6200"
    threads = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    calls = int(sys.argv[3]) if len(sys.argv) > 3 else 400
    steps = int(sys.argv[4]) if len(sys.argv) > 4 else 10
    numba.set_num_threads(threads)
    _, sim = build_loading(name, 200)
    m = sim.state.links.m
    walls, cpus = [], []
    for _ in range(calls):
        t0, c0 = time.perf_counter(), time.process_time()
        sim.advance(steps)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    rate = [m * steps / t / 1e6 for t in (min(walls), float(np.median(cpus)), min(cpus))]
    print(f"RESULT {name} t={threads} minwall {rate[0]:.2f} M/s  medcpu {rate[1]:.2f} M/s  "
          f"mincpu {rate[2]:.2f} M/s  load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
