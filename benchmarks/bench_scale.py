"""Scale: build and step a large specimen; step rate and memory per element.

    python benchmarks/bench_scale.py [--elements 200000] [--steps 100] [--threads 1,2]

Reports the packing and build times, link-updates per second of the whole step, and memory:
the bytes of the state arrays per element (elements, links with all history variables,
partition, contacts) and the peak resident memory of the process (build temporaries included);
then the time and memory of the per-element fields a snapshot writes.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from _common import ROOT, peak_memory_mib, record  # noqa: E402


def state_bytes(sim) -> int:
    st = sim.state
    total = 0
    for obj in (st.elements, st.links, st.contacts):
        total += sum(v.nbytes for v in vars(obj).values() if isinstance(v, np.ndarray))
    total += sim.leaf.nbytes + sum(a.nbytes for a in sim.link_split + sim.contact_split)
    return total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--elements", type=int, default=200_000)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--threads", default="1,2")
    args = ap.parse_args()
    from sdec_cli.kernels import integrate
    from sdec_cli.deck import load_deck
    from sdec_cli.specimen.assembly import get_packing
    from sdec_cli.specimen.geometry import specimen_volume
    from sdec_cli.simulation import build

    n = args.elements
    # a cylinder of aspect 2 holding n elements of the compression deck's sizes
    scale = (n / 2000) ** (1 / 3)
    deck = load_deck(ROOT / "decks" / "compression.toml",
                     [f"specimen.elements={n}", f"specimen.diameter={0.016 * scale}",
                      f"specimen.height={0.032 * scale}", "run.threads=1"])
    t0 = time.perf_counter()
    packing, origin = get_packing(deck)
    t_pack = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = build(deck, packing, specimen_volume(deck.specimen))
    t_build = time.perf_counter() - t0
    sim.prescribe(2, integrate.RAMP, [-deck.specimen.height, 1e-5, 1e9])
    rows = []
    for k in (int(t) for t in args.threads.split(",")):
        numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))
        sim.advance(5)
        t0 = time.perf_counter()
        sim.advance(args.steps)
        wall = time.perf_counter() - t0
        per = wall / args.steps
        rows.append([n, k, sim.state.links.m, f"{origin} {t_pack:.0f} s", t_build, per * 1e3,
                     sim.state.links.m / per / 1e6, state_bytes(sim) / sim.state.elements.n,
                     peak_memory_mib()])
    # what a snapshot computes per element (eq. 19 stress, best-fit strain): time and memory
    from sdec_cli.observables import element_strain, element_stress

    t0 = time.perf_counter()
    element_stress(sim.state, sim.phi_g)
    element_strain(sim.state)
    t_obs = time.perf_counter() - t0
    record("Scale (bench_scale.py)",
           ["elements", "threads", "links", "packing", "build s", "ms/step",
            "M link-upd/s", "state bytes/element", "peak RSS MiB"], rows,
           note=f"snapshot fields (stress, strain) {t_obs:.2f} s, then peak RSS "
                f"{peak_memory_mib():.0f} MiB")


if __name__ == "__main__":
    main()
