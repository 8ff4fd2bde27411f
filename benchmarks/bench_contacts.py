"""Contacts at scale: the step's passes on a crushed specimen, where contacts are many.

    python benchmarks/bench_contacts.py [--specimens 2000] [--strain 0.03] [--rate 200] [--steps 200]

A benchmark specimen (``_common.py``) is crushed between its platens at ``--rate`` 1/s (fast:
a dynamic collapse, fragments and rubble, as under an impact) to ``--strain``; then, on copies of
that state (:mod:`sdec_cli.kernel_shares`, the step kernel itself, one thread), ``--steps``
steps with no pair, with the links only and with the contacts only, best of 5 (CPU time).  Reported: the
contact list (never-linked pairs within the Verlet skin), how many touch, the broken links
(which act as contacts in the link pass), the time per pair-update of each pass and the
contacts' share of the step; and the Verlet rebuild (ms per rebuild) on that state.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from _common import build, record  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--specimens", default="2000")
    ap.add_argument("--strain", type=float, default=0.03)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    from sdec_cli import kernel_shares
    from sdec_cli.kernels import integrate
    from sdec_cli.kernels.laws import BROKEN

    numba.set_num_threads(1)
    rows = []
    for name in args.specimens.split(","):
        deck, sim = build(name)
        h = deck.specimen.height
        speed = args.rate * h
        sim.prescribe(2, integrate.RAMP, [-speed, 1e-6, 1e9])
        sim.advance(int(args.strain * h / speed / sim.dt))
        st = sim.state
        k = st.contacts.k
        touching = int(sim.acc[integrate.TOUCHING])
        broken = int(np.sum(st.links.state == BROKEN))
        per = {}
        for what, links, contacts in (("none", False, False), ("links", True, False),
                                      ("contacts", False, True)):
            per[what] = min(kernel_shares.seconds_alone(sim, args.steps, links, contacts,
                                                        time.process_time)
                            for _ in range(5)) / args.steps
        t_links = max(per["links"] - per["none"], 0.0)
        t_contacts = max(per["contacts"] - per["none"], 0.0)
        t0 = time.process_time()
        for _ in range(3):
            sim.rebuild_contacts()
        rebuild = (time.process_time() - t0) / 3
        share = t_contacts / (t_links + t_contacts + per["none"])
        rows.append([name, st.elements.n, st.links.m, broken, k, touching,
                     f"{1e9 * t_links / st.links.m:.1f}", f"{1e9 * t_contacts / max(k, 1):.1f}",
                     f"{1e6 * per['none']:.0f}", f"{100 * share:.0f} %", f"{1e3 * rebuild:.1f}"])
    record("Contacts on a crushed specimen", ["specimen", "elements", "links", "broken links",
                                              "contacts (list)", "touching", "ns/link",
                                              "ns/contact", "integration us/step",
                                              "contacts' share", "rebuild ms"], rows,
           note=f"crushed to strain {args.strain} at {args.rate}/s, 1 thread, best of 5")


if __name__ == "__main__":
    main()
