"""Threads on a quiet and on a busy machine: the compression deck for some steps with 1 and
with N threads, optionally beside as many CPU-bound processes as cores.

    python benchmarks/bench_threads.py [--steps 3000] [--threads 2] [--busy] [--repeat 3]

``--threads 0`` runs the deck with ``run.threads = 0`` (every core, the thread governor of
sdec_cli.governor choosing each call's count) against ``run.threads = 1``.  Each line also gives
how many cores' worth the machine offers at that moment (bench_threads_ab.capacity: a virtual
machine can be throttled by its host while it looks idle).

Each measurement is a fresh process (the OpenMP settings are read once per process); set
GOMP_SPINCOUNT or OMP_WAIT_POLICY in the environment to compare wait policies.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_threads_ab import capacity  # noqa: E402
ONE = """
import sys
sys.path.insert(0, {root!r})
from sdec_cli.deck import load_deck
from sdec_cli.commands.runner import simulate
d = load_deck({deck!r}, ["run.threads={k}", "run.max_steps={steps}", "output.history_every=500"])
s = simulate(d)
print(s["run"]["link_updates_per_s"] / 1e6)
"""


def rate(k: int, steps: int) -> float:
    code = ONE.format(root=str(ROOT), deck=str(ROOT / "decks" / "compression.toml"), k=k,
                      steps=steps)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--busy", action="store_true", help="one CPU-bound process per core beside")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    burners = []
    if args.busy:
        burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                   for _ in range(os.cpu_count() or 1)]
    try:
        label = "run.threads = 0" if args.threads == 0 else f"{args.threads} threads"
        for _ in range(args.repeat):
            one = rate(1, args.steps)
            many = rate(args.threads, args.steps)
            worth = capacity(os.cpu_count() or 1)
            print(f"1 thread {one:.2f} M/s, {label} {many:.2f} M/s: "
                  f"{many / one:.2f}x ({len(burners)} burners, load average "
                  f"{os.getloadavg()[0]:.2f}, {worth:.2f} cores' worth)", flush=True)
    finally:
        for p in burners:
            p.kill()


if __name__ == "__main__":
    main()
