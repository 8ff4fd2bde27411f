"""The hot paths one at a time on the benchmark specimens (one thread unless told).

    python benchmarks/bench_kernels.py [--specimens 2000,6200] [--threads 1]

- link forces: one pass of forces.link_forces (M link-updates/s);
- integration (kick, drift, platens) and the scatter of the pair forces: bench_step.py gives
  them as the rest of the step;
- contact detection: a Verlet-list rebuild (cell-list search within R_a + R_b + skin, links
  excluded, shear history carried over), ms per rebuild;
- critical time step: the power iteration at build time, ms.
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
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    from sdec_cli import forces, integrate

    rows = []
    for name in args.specimens.split(","):
        deck, sim = build(name)
        numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
        sim.set_kinematics(integrate.THREE_PHASE, [-deck.specimen.height, 1e-5, 1e9])
        sim.advance(100)
        e, lk, c = sim.state.elements, sim.state.links, sim.state.contacts
        lw, _ = timed(lambda: forces.link_forces(
            e.pos, e.vel, e.radius, sim.dt, lk.i, lk.j, lk.d_eq, lk.area, lk.state, lk.fs,
            lk.d_min, lk.soft, lk.fn, lk.slip_work, lk.rupture_work, lk.fvec, lk.breakable,
            sim.law_vec), repeat=50)
        rw, _ = timed(sim.rebuild_contacts, repeat=5)
        kn = sim.law_vec[0] * lk.area / lk.d_eq
        tw, _ = timed(lambda: integrate.critical_timestep(e.pos0, e.mass, e.group, lk.i, lk.j,
                                                          kn, sim.law_vec[1] * kn), repeat=1)
        rows.append([name, args.threads, e.n, lk.m, lk.m / lw / 1e6, rw * 1e3, sim.state.contacts.k, tw * 1e3,
                     peak_memory_mib()])
    record("Kernels (bench_kernels.py)",
           ["specimen", "threads", "elements", "links", "link forces M/s",
            "Verlet rebuild ms", "listed contacts", "dt_crit ms",
            "peak MiB"], rows)


if __name__ == "__main__":
    main()
