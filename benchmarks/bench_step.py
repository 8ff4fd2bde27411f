"""The whole step on the benchmark specimens, serial and parallel.

    python benchmarks/bench_step.py [--specimens 2000,6200] [--threads 1,2] [--steps 500]

Reports link-updates per second (links x steps / s), element-steps per second, time per step
and peak memory (the passes one by one are in bench_kernels.py).  As a yardstick of the
machine, the same links and elements are also stepped with a bare bonded spring (central linear
force, leapfrog, serial scatter: the least a DEM step can do), in the last column.  Run it on a
quiet machine (a parallel region waits for its slowest thread); times are the best of 5
repeats of the same steps, from the same state, for every thread count.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import math  # noqa: E402
import time  # noqa: E402

import numba  # noqa: E402

from _common import build_loading, peak_memory_mib, record, timed  # noqa: E402


@numba.njit(cache=True, error_model="numpy")
def bare_spring_steps(nsteps, dt, pos, vel, force, inv_mass, li, lj, d_eq, kn):
    """The yardstick: leapfrog steps of linear central springs, forces scattered serially."""
    n = pos.shape[0]
    for _ in range(nsteps):
        for e in range(n):
            for k in range(3):
                vel[e, k] += force[e, k] * inv_mass[e] * dt
                pos[e, k] += vel[e, k] * dt
                force[e, k] = 0.0
        for q in range(li.shape[0]):
            a = li[q]
            b = lj[q]
            dx = pos[b, 0] - pos[a, 0]
            dy = pos[b, 1] - pos[a, 1]
            dz = pos[b, 2] - pos[a, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            f = kn[q] * (d_eq[q] - d) / d
            force[b, 0] += f * dx
            force[b, 1] += f * dy
            force[b, 2] += f * dz
            force[a, 0] -= f * dx
            force[a, 1] -= f * dy
            force[a, 2] -= f * dz


def bare_spring_rate(sim, steps) -> float:
    """M link-updates/s of the yardstick on the simulation's links (a copy of its state)."""
    e, lk = sim.state.elements, sim.state.links
    pos, vel, force = e.pos.copy(), e.vel.copy() * 0.0, e.force.copy() * 0.0
    inv_mass = 1.0 / e.mass
    kn = sim.law.kappa * lk.area / lk.d_eq
    bare_spring_steps(2, sim.dt, pos, vel, force, inv_mass, lk.i, lk.j, lk.d_eq, kn)
    wall, _ = timed(lambda: bare_spring_steps(steps, sim.dt, pos, vel, force, inv_mass, lk.i,
                                              lk.j, lk.d_eq, kn), repeat=5, best=True)
    return lk.m * steps / wall / 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimens", default="2000,6200")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=500)
    args = ap.parse_args()
    rows = []
    for name in args.specimens.split(","):
        deck, sim = build_loading(name, 200)
        # every repeat starts from this state: the same steps for every thread count
        start = {k: v.copy() for k, v in sim.state_arrays().items()}, sim.state_attrs()

        def steps():
            sim.restore({k: v.copy() for k, v in start[0].items()}, start[1])
            t0, c0 = time.perf_counter(), time.process_time()
            sim.advance(args.steps)
            return time.perf_counter() - t0, time.process_time() - c0

        e, lk, c = sim.state.elements, sim.state.links, sim.state.contacts
        yardstick = bare_spring_rate(sim, args.steps)
        for k in (int(t) for t in args.threads.split(",")):
            numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))
            wall, cpu = min(steps() for _ in range(5))
            per = wall / args.steps
            rows.append([name, k, sim.n_spec, lk.m, per * 1e6, lk.m / per / 1e6,
                         e.n / per / 1e6, cpu / wall, peak_memory_mib(), yardstick if k == 1 else "-"])
    record("Whole step (bench_step.py)",
           ["specimen", "threads", "elements", "links", "us/step", "M link-upd/s (step)",
            "M elem-steps/s", "cpu/wall", "peak MiB", "bare spring M/s (1 thread)"], rows)


if __name__ == "__main__":
    main()
