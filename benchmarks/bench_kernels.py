"""The hot paths one at a time on the benchmark specimens (one thread unless told).

    python benchmarks/bench_kernels.py [--specimens 2000,6200] [--threads 1]

- link forces: one pass of forces.link_forces (the whole law link after link, the scalar
  reference; M link-updates/s), and of forces.link_leaves, what the step does: blocks of
  links, their common case vectorised, and the force of each link inside a leaf added onto its
  two elements;
- the vectorised part of link_leaves alone (forces.link_block over every link, into its stack
  buffer), and the share of links in the common case it computes;
- integration: the step kernel with no pair at all, i.e. kick, drift, damping and platens
  only (us per step, M element-steps/s);
- contact detection: a Verlet-list rebuild (cell-list search within R_a + R_b + skin, links
  excluded, shear history carried over), ms per rebuild;
- critical time step: the power iteration at build time, ms.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from _common import build_loading, peak_memory_mib, record, timed  # noqa: E402


def common_case_pass():
    """The vectorised part of the step's link pass alone: forces.link_block over every link,
    into its stack buffer (no store into the link arrays, no scatter)."""
    from sdec_cli.kernels import forces
    from sdec_cli._jit import njit_loop

    @njit_loop
    def run(B, L, dt, law):
        buf = forces.block_buffer()
        fsf = L.fs.reshape(L.fs.shape[0] * 3)
        m = L.i.shape[0]
        ok = 0.0
        for l0 in range(0, m, forces.BLOCK):
            n = min(forces.BLOCK, m - l0)
            forces.link_block(l0, n, buf, B.pos, B.vel, dt, L.i, L.j, L.d_eq, L.area, L.state,
                              fsf, L.d_min, L.soft, L.breakable, L.tensile, L.cohesion, L.beta,
                              law)
            for k in range(n):
                ok += buf[forces._OK * forces.BLOCK + k]
        return ok / m  # the share of links in their common case

    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimens", default="2000,6200")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    from sdec_cli.kernels import forces, integrate, partition
    from sdec_cli import kernel_shares

    rows = []
    for name in args.specimens.split(","):
        deck, sim = build_loading(name, 100)
        numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
        e, lk, c = sim.state.elements, sim.state.links, sim.state.contacts
        kb, kl, _, kg = sim.kernel_args()
        lw, _ = timed(lambda: forces.link_forces(kb, kl, sim.dt, sim.law, 0), repeat=50,
                      best=True)
        # the links as the step runs them: leaf by leaf, interior ones added onto the elements
        # (here onto a copy of what their leaf adds)
        kf = kb._replace(leaf_force=kb.leaf_force.copy())
        sw, _ = timed(lambda: forces.link_leaves(0, partition.LEAVES, kg.links, kf, kl, sim.dt,
                                                 sim.law, 0), repeat=50, best=True)
        common = common_case_pass()
        share = common(kb, kl, sim.dt, sim.law)
        bw, _ = timed(lambda: common(kb, kl, sim.dt, sim.law), repeat=50, best=True)
        # integration alone: the step kernel on copies of the elements with no pair at all
        # (kick, drift, damping, platens, the leaf loop over empty leaves)
        iw, _ = timed(lambda: kernel_shares.seconds_alone(sim, 100, False, False), repeat=5,
                      best=True)
        rw, _ = timed(sim.rebuild_contacts, repeat=5)
        kn = sim.law.kappa * lk.area / lk.d_eq
        tw, _ = timed(lambda: integrate.critical_timestep(e.pos0, e.mass, e.group, lk.i, lk.j,
                                                          kn, sim.law.xi * kn), repeat=1)
        rows.append([name, args.threads, e.n, lk.m, lk.m / lw / 1e6, lk.m / sw / 1e6,
                     lk.m / bw / 1e6, share,
                     iw / 100 * 1e6, e.n * 100 / iw / 1e6, rw * 1e3, sim.state.contacts.k,
                     tw * 1e3, peak_memory_mib()])
    record("Kernels (bench_kernels.py)",
           ["specimen", "threads", "elements", "links", "link forces M/s",
            "link forces + scatter M/s", "common case alone M/s", "links in common case",
            "integration us/step", "integration M elem-steps/s",
            "Verlet rebuild ms", "listed contacts", "dt_crit ms", "peak MiB"], rows)


if __name__ == "__main__":
    main()
