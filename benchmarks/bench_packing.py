"""Packing benchmark: build time, peak memory and quality of the reference specimens.

    python benchmarks/bench_packing.py            # 2000, 6200 and 100 000 elements
    python benchmarks/bench_packing.py --large    # and 1 000 000 elements

Each case runs in its own process (after a warm-up that loads the compiled kernels), so its
time excludes compilation and its peak memory (getrusage ru_maxrss) is its own; the CPU time
(all threads) and a SHA-256 of the packing's arrays are printed too, to compare two trees'
bits: ``PYTHONPATH=/other/tree python benchmarks/bench_packing.py`` measures that tree's code.
Prints a table and appends it to benchmarks/log/bench_packing.md with the machine, the date and
the git commit.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from _common import append_log, commit  # noqa: E402


def _spec(n, diameter, height, rmin, rmax, law, compacity):
    return SimpleNamespace(shape="cylinder", diameter=diameter, width=None, depth=None, height=height,
                           radius_min=rmin, radius_max=rmax, size_law=law, elements=n, compacity=compacity)


def _scaled(n, compacity=0.61):
    """The quasistatic cylinder (radii 0.5-1 mm, H = 2 D) grown to hold n elements."""
    k = (n / 2000) ** (1 / 3)
    return _spec(n, 0.016 * k, 0.032 * k, 0.5e-3, 1.0e-3, "uniform", compacity)


CASES = {
    "cylinder-2000": lambda: _spec(2000, 0.016, 0.032, 0.5e-3, 1.0e-3, "uniform", 0.61),
    "hopkinson-6200": lambda: _spec(6200, 0.036, 0.036, 0.45e-3, 2.35e-3, "fuller", 0.64),
    "cylinder-100000": lambda: _scaled(100_000),
    "cylinder-1000000": lambda: _scaled(1_000_000),
}
LIMITS = {"cylinder-2000": 2.0, "hopkinson-6200": 5.0, "cylinder-100000": 60.0}


def run_case(name: str) -> dict:
    sys.path.append(str(ROOT))  # after PYTHONPATH: PYTHONPATH=/other/tree measures that tree
    import sdec_cli
    from sdec_cli.specimen.growth import build_packing

    build_packing(_spec(200, 0.006, 0.008, 0.4e-3, 0.8e-3, "uniform", 0.5), seed=0)  # warm-up
    spec = CASES[name]()
    t0 = time.perf_counter()
    c0 = time.process_time()
    p = build_packing(spec, seed=1)
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - c0
    q = p.quality
    h = hashlib.sha256()
    for a in (p.pos, p.radius, p.group):
        h.update(a.tobytes())
    return {
        "case": name, "elements": q["elements"], "seconds": seconds, "cpu_s": cpu, "sha256": h.hexdigest(),
        "tree": str(Path(sdec_cli.__file__).resolve().parents[1]),
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "sweeps": q["growth_sweeps"], "phi_g": q["compacity_global"], "phi_i": q["compacity_interior"],
        "q6": q["q6"], "fabric": [q["fabric_1"], q["fabric_2"], q["fabric_3"]],
        "z_gamma": q["coordination_gamma"], "overlap": q["overlap_max_rel"],
    }


def _machine() -> str:
    mem = ""
    try:
        with open("/proc/meminfo") as f:
            kb = int(f.readline().split()[1])
        mem = f", {kb / 2 ** 20:.0f} GiB RAM"
    except (OSError, ValueError, IndexError):
        pass
    return f"{platform.machine()} {platform.processor() or ''}".strip() + f", {os.cpu_count()} CPUs{mem}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--large", action="store_true", help="also pack 1 000 000 elements")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--no-record", action="store_true", help="do not append to benchmarks/log/bench_packing.md")
    args = ap.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case)))
        return 0
    names = ["cylinder-2000", "hopkinson-6200", "cylinder-100000"] + (["cylinder-1000000"] if args.large else [])
    rows = []
    for name in names:
        out = subprocess.run([sys.executable, __file__, "--case", name], capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"{name}: {r['seconds']:.2f} s (CPU {r['cpu_s']:.1f} s), {r['peak_mib']:.0f} MiB, "
              f"sha256 of pos/radius/group {r['sha256'][:16]}, tree {r['tree']}", flush=True)
    header = ("| case | elements | build s | limit s | peak MiB | sweeps | phi_g | phi_interior | Q6 "
              "| fabric eigenvalues | Z(gamma=1.4) | max overlap / R |")
    lines = [header, "|" + "---|" * 12]
    for r in rows:
        lim = LIMITS.get(r["case"])
        lines.append(
            f"| {r['case']} | {r['elements']} | {r['seconds']:.2f} | {lim if lim else '-'} | {r['peak_mib']:.0f} "
            f"| {r['sweeps']} | {r['phi_g']:.4f} | {r['phi_i']:.4f} | {r['q6']:.4f} "
            f"| {' / '.join(f'{e:.3f}' for e in r['fabric'])} | {r['z_gamma']:.2f} | {r['overlap']:.1e} |")
    table = "\n".join(lines)
    print(table)
    if not args.no_record:
        threads = os.environ.get("NUMBA_NUM_THREADS", "default")
        stamp = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
        block = (f"\n## bench_packing {stamp}, commit {commit()}\n\n"
                 f"Machine: {_machine()}; numba threads: {threads}; seed 1.\n\n{table}\n")
        append_log(__file__, block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
