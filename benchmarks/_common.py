"""Shared pieces of the benchmark scripts: specimens, timing, the results log.

Each script prints a table and appends it, with the machine, the date, the commit and the load,
to its own log ``benchmarks/log/<script>.md`` (oldest first); ``benchmarks/results.md`` is the
curated page, edited by hand from those logs.  Times are wall-clock, after a warm-up (numba compilation excluded): medians,
or the best of the repeats where a script says so; the CPU time of the process is given too,
since a loaded machine stretches the wall time.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

SPECIMENS = {
    # name: deck overrides on decks/compression.toml
    "2000": [],
    "6200": ["specimen.diameter=0.036", "specimen.height=0.036", "specimen.radius_min=0.45e-3",
             "specimen.radius_max=2.35e-3", "specimen.size_law=\"fuller\"",
             "specimen.elements=6200"],
    "200k": ["specimen.diameter=0.08", "specimen.height=0.16", "specimen.elements=200000",
             "specimen.radius_min=0.45e-3", "specimen.radius_max=1.1e-3"],
}


def build(name: str, extra=()):
    """(deck, simulation) of a benchmark specimen, packing from the cache when possible."""
    from sdec_cli.deck import load_deck
    from sdec_cli.specimen.assembly import build_simulation

    # one thread unless told (run.threads = 0 would be every core); scripts set their counts
    deck = load_deck(ROOT / "decks" / "compression.toml",
                     ["run.threads=1"] + SPECIMENS[name] + list(extra))
    _, _, sim = build_simulation(deck)
    return deck, sim


def build_loading(name: str, steps: int):
    """(deck, simulation) of a benchmark specimen under compression at 1/s after ``steps``
    steps (the kernels compiled, the specimen at rest and loading)."""
    from sdec_cli.kernels import integrate

    deck, sim = build(name)
    sim.prescribe(2, integrate.RAMP, [-deck.specimen.height, 1e-5, 1e9])
    sim.advance(steps)
    return deck, sim


def timed(fn, repeat=5, best=False):
    """(median wall s, median cpu s) of fn() over repeat calls; the fastest call if ``best``
    (what the machine can do, for microbenchmarks on a shared host)."""
    walls, cpus = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    if best:
        k = int(np.argmin(walls))
        return walls[k], cpus[k]
    return float(np.median(walls)), float(np.median(cpus))


def peak_memory_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True).stdout.strip() or "?"
    except OSError:
        return "?"


LOG = HERE / "log"


def append_log(script: str, text: str) -> Path:
    """Append ``text`` to ``benchmarks/log/<script>.md`` (created with a title); returns it."""
    LOG.mkdir(exist_ok=True)
    path = LOG / f"{Path(script).stem}.md"
    if not path.exists():
        path.write_text(f"# Log of {Path(script).stem}.py (appended by the script, oldest "
                        "first)\n\n", encoding="utf-8")
    with open(path, "a", encoding="utf-8") as f:
        f.write(text + "\n")
    return path


def load_average() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def record(title: str, header: list[str], rows: list[list], note: str = "",
           script: str | None = None) -> str:
    """Print the table and append it to the log of the calling script (``sys.argv[0]``)."""
    lines = [f"## {title}", "",
             f"{_dt.datetime.now().isoformat(timespec='seconds')}, commit {commit()}, "
             f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}, "
             f"load average {load_average():.2f}" + (f"; {note}" if note else ""), "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v)
                                       for v in r) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    append_log(script or sys.argv[0], text)
    return text
