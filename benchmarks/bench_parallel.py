"""How much of the step runs in parallel, and what Amdahl's law predicts for many cores.

    python benchmarks/bench_parallel.py [--specimens 6200] [--steps 10] [--repeat 300]

At one thread, on the benchmark specimen under compression: the whole step (``advance``), and
its serial part alone (the prescribed groups: their speeds, forces and work, a replica of that
part of the step kernel; with elastic bars the groups also move serially, not measured here), each the fastest of many short repeats (a shared machine).  The
parallel share p = 1 - serial / step gives Amdahl's speed-up 1 / ((1 - p) + p / N); with the
split of the work among N threads (``integrate.thread_shares``: the largest share s_N of each
region, 1/N if perfect) the bound is 1 / ((1 - p) + p N s_N / N).  Barriers and memory
bandwidth are not in either figure.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from _common import build_loading, record  # noqa: E402


def serial_part():
    from sdec_cli.kernels import integrate

    @numba.njit(cache=False)
    def serial(nsteps, dt, B, bc, vel_g, power):
        """The serial part of one step of integrate.advance without elastic bars (the groups'
        speeds, forces, work), nsteps times."""
        w = 0.0
        for s in range(nsteps):
            integrate.set_speeds(bc, (s + 0.5) * dt, vel_g)
            w += integrate.group_forces(B, bc, power, True)
            for g in range(1, bc.kind.shape[0]):
                w -= (bc.force[g, 0] * vel_g[g, 0] + bc.force[g, 1] * vel_g[g, 1]
                      + bc.force[g, 2] * vel_g[g, 2])
        return w

    return serial


def best(fn, repeat):
    t = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimens", default="6200")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=300)
    args = ap.parse_args()
    from sdec_cli.kernels import integrate

    numba.set_num_threads(1)
    serial = serial_part()
    rows = []
    for name in args.specimens.split(","):
        deck, sim = build_loading(name, 200)
        step = best(lambda: sim.advance(args.steps), args.repeat) / args.steps
        b, _, _, leaves = sim.kernel_args()
        bc = sim.bc._replace(force=sim.bc.force.copy(), speed=sim.bc.speed.copy())
        vel_g = np.zeros((bc.kind.shape[0], 3))
        power = np.zeros(sim.state.elements.n)
        serial(1, sim.dt, b, bc, vel_g, power)
        ser = best(lambda: serial(args.steps, sim.dt, b, bc, vel_g, power),
                   args.repeat) / args.steps
        p = 1.0 - ser / step
        row = [name, sim.state.links.m, step * 1e6, ser * 1e6, p]
        for n in (2, 16, 64):
            share = max(integrate.thread_shares(leaves, n).values())
            row += [1.0 / ((1 - p) + p / n), 1.0 / ((1 - p) + p * share)]
        rows.append(row)
    record("Parallel share of the step (bench_parallel.py, 1 thread)",
           ["specimen", "links", "step us", "serial us", "parallel share",
            "Amdahl 2", "with split 2", "Amdahl 16", "with split 16", "Amdahl 64",
            "with split 64"], rows)


if __name__ == "__main__":
    main()
