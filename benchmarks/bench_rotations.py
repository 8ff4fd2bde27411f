"""Cost per link-update of the free-rotation step against the blocked one (CPU time, 1 thread).

    PYTHONPATH=<tree> python benchmarks/bench_rotations.py

The 2000-element specimen of ``_common.py`` under compression, built once with
``material.rotations = "blocked"`` and once with ``"free"``; 150 calls of 10 steps each,
alternately, and the smallest (and median) CPU time per call of each (docs/fracture.md,
section 7)."""
import os, sys, time
sys.path.insert(0, os.path.dirname(__file__))
import numba, numpy as np
from _common import build
from sdec_cli.kernels import integrate
numba.set_num_threads(1)
sims = {}
for mode in ("blocked", "free"):
    deck, sim = build("2000", [f"material.rotations=\"{mode}\""])
    sim.prescribe(2, integrate.RAMP, [-deck.specimen.height, 1e-5, 1e9])
    sim.advance(200)
    sims[mode] = sim
cpus = {k: [] for k in sims}
for _ in range(150):
    for k, sim in sims.items():
        c0 = time.process_time()
        sim.advance(10)
        cpus[k].append(time.process_time() - c0)
for k, sim in sims.items():
    m = sim.state.links.m
    print(f"RESULT {k}: links {m}, dt {sim.dt:.4g} s, mincpu {m * 10 / min(cpus[k]) / 1e6:.2f} M link-updates/s, medcpu {m * 10 / np.median(cpus[k]) / 1e6:.2f}, load {os.getloadavg()[0]:.1f}")
b, f = min(cpus["blocked"]), min(cpus["free"])
print(f"RESULT cost per link-update free/blocked: {f / b:.2f} (min CPU), {np.median(cpus['free']) / np.median(cpus['blocked']):.2f} (median); steps per simulated time {sims['blocked'].dt / sims['free'].dt:.2f}x")
