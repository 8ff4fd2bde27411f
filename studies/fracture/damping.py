"""The fracture energy against the damping coefficient (docs/fracture.md, "Damping").

    python studies/fracture/damping.py BATCH_DIR [BATCH_DIR...]

For every finished tension job of the `sdec batch` folders (gauge control), one row: the
damping (and loading.post_peak_damping if set), the seed, the work of fracture (area under
the stress against the gauge opening to the stop), the crack energy of summary.toml (link
dissipation and sliding after the peak, to 5 % of the peak), its split from the energy books
(crack, bulk, sliding, damping), the largest K/U after the peak and whether the run was
followed; then per damping setting the means over the seeds and the change from lambda 0.4
throughout, seed by seed.  The measures are computed again from each job's history.csv by
sdec_cli.programmes.measures, so folders run before those fields existed are read alike.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from summarise import remeasured  # noqa: E402


def job_rows(batch: Path):
    with open(batch / "results.csv", newline="") as f:
        for r in csv.DictReader(f):
            if r["status"] == "done" and r.get("result.programme") == "tension":
                yield r


def measure(folder: Path) -> dict:
    out = remeasured(folder)
    ld = out["deck"]["loading"]
    out["crack"] = out["summary"].get("crack_fracture_energy_J_per_m2", math.nan)
    out["damping"] = ld["damping"]
    out["post_peak_damping"] = ld.get("post_peak_damping", "-")
    out["seed"] = out["deck"]["run"]["seed"]
    return out


def by_setting(ms: list[dict]) -> None:
    """The second table: per damping setting, the means over its seeds and, seed by seed, the
    change from the first setting (the reference: lambda 0.4 throughout if present)."""
    groups: dict = {}
    for m in ms:
        groups.setdefault((m["damping"], m["post_peak_damping"]), {})[m["seed"]] = m
    ref_key = (0.4, "-") if (0.4, "-") in groups else next(iter(groups))
    ref = groups[ref_key]
    head = ("damping", "after peak", "seeds", "work of fracture", "change (common seeds)",
            "per seed", "crack (summary)", "change", "damping J/m2", "followed")
    print()
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for key, g in groups.items():
        seeds = sorted(g)
        common = [s for s in seeds if s in ref]
        w = np.array([g[s]["work_of_fracture_J_per_m2"] for s in seeds])
        c = np.array([g[s]["crack"] for s in seeds])
        d = np.array([g[s]["split_damping_J_per_m2"] for s in seeds])

        def change(k):
            a = np.mean([g[s][k] for s in common])
            return 100.0 * (a / np.mean([ref[s][k] for s in common]) - 1.0)

        per = [100.0 * (g[s]["work_of_fracture_J_per_m2"]
                        / ref[s]["work_of_fracture_J_per_m2"] - 1.0) for s in common]
        cells = (key[0], key[1], f"{seeds[0]}-{seeds[-1]}", f"{w.mean():.1f} ± {w.std():.1f}",
                 f"{change('work_of_fracture_J_per_m2'):+.1f} %",
                 f"{min(per):+.0f} to {max(per):+.0f} %", f"{c.mean():.1f}",
                 f"{change('crack'):+.1f} %", f"{d.mean():.1f}",
                 f"{sum(bool(g[s]['followed']) for s in seeds)} of {len(seeds)}")
        print("| " + " | ".join(str(x) for x in cells) + " |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("batches", type=Path, nargs="+")
    args = ap.parse_args()
    ms = []
    head = ("damping", "after peak", "seed", "work of fracture", "crack (summary)",
            "split crack", "bulk", "sliding", "damping J/m2", "K/U max", "followed",
            "E elastic GPa")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for batch in args.batches:
        for r in job_rows(batch):
            m = measure(batch / r["folder"])
            ms.append(m)
            cells = (m["damping"], m["post_peak_damping"], m["seed"],
                     f"{m['work_of_fracture_J_per_m2']:.1f}", f"{m['crack']:.1f}",
                     f"{m['split_crack_J_per_m2']:.1f}", f"{m['split_bulk_J_per_m2']:.1f}",
                     f"{m['split_sliding_J_per_m2']:.1f}", f"{m['split_damping_J_per_m2']:.1f}",
                     f"{m['kinetic_max_after_peak_over_elastic_at_peak']:.3f}",
                     "yes" if m["followed"] else f"no ({m['post_peak_class']} at "
                     f"{m['followed_down_to_over_peak']:.2f})",
                     f"{m['young_modulus_elastic_Pa'] / 1e9:.1f}")
            print("| " + " | ".join(str(c) for c in cells) + " |")
    by_setting(ms)


if __name__ == "__main__":
    main()
