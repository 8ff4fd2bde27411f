"""The whole step and its parts on the benchmark specimens, serial and parallel.

    python benchmarks/bench_step.py [--specimens 2000,6200] [--threads 1,2] [--steps 500]

Reports link-updates per second (links x steps / s), element-steps per second, time per step,
the share of the link pass, the gather and the kick, and peak memory.  Run it on a quiet
machine: a parallel region waits for its slowest thread.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402

from _common import build, peak_memory_mib, record, timed  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimens", default="2000,6200")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=500)
    args = ap.parse_args()
    from sdec_cli import forces, integrate

    rows = []
    for name in args.specimens.split(","):
        deck, sim = build(name)
        sim.set_kinematics(integrate.THREE_PHASE, [-deck.specimen.height, 1e-5, 1e9])
        sim.advance(200)  # compile, and leave the rest state
        e, lk, c = sim.state.elements, sim.state.links, sim.state.contacts
        for k in (int(t) for t in args.threads.split(",")):
            numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))
            wall, cpu = timed(lambda: sim.advance(args.steps), repeat=3)
            lw, _ = timed(lambda: forces.link_forces(
                e.pos, e.vel, e.radius, sim.dt, lk.i, lk.j, lk.d_eq, lk.area, lk.state, lk.fs,
                lk.d_min, lk.soft, lk.fn, lk.slip_work, lk.rupture_work, lk.fvec, lk.breakable,
                sim.law_vec), repeat=20)
            a, ca = sim.link_adj, sim.contact_adj
            gw, _ = timed(lambda: forces.gather(e.force, a.ptr, a.pair, a.sign, lk.fvec, ca.ptr,
                                                ca.pair, ca.sign, c.fvec), repeat=20)
            per = wall / args.steps
            rows.append([name, k, sim.n_spec, lk.m, per * 1e6, lk.m / per / 1e6,
                         e.n / per / 1e6, lk.m / lw / 1e6, 100 * lw / per, 100 * gw / per,
                         cpu / wall, peak_memory_mib()])
    record("Whole step (bench_step.py)",
           ["specimen", "threads", "elements", "links", "us/step", "M link-upd/s (step)",
            "M elem-steps/s", "M link-upd/s (link pass)", "link pass %", "gather %",
            "cpu/wall", "peak MiB"], rows)


if __name__ == "__main__":
    main()
