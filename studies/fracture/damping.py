"""The fracture energy against the damping coefficient (docs/fracture.md, "Damping").

    python studies/fracture/damping.py BATCH_DIR [BATCH_DIR...]

For every finished tension job of the `sdec batch` folders (gauge control), one row: the
damping (and loading.post_peak_damping if set), the seed, the work of fracture (area under
the stress against the gauge opening to the stop), the crack energy of summary.toml (link
dissipation and sliding after the peak, to 5 % of the peak), its split from the energy books
(crack, bulk, sliding, damping), the largest K/U after the peak and whether the run was
followed.  The measures are computed again from each job's history.csv by
sdec_cli.programmes.measures, so folders run before those fields existed are read alike.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("batches", type=Path, nargs="+")
    args = ap.parse_args()
    head = ("damping", "after peak", "seed", "work of fracture", "crack (summary)",
            "split crack", "bulk", "sliding", "damping J/m2", "K/U max", "followed",
            "E elastic GPa")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for batch in args.batches:
        for r in job_rows(batch):
            m = measure(batch / r["folder"])
            cells = (m["damping"], m["post_peak_damping"], m["seed"],
                     f"{m['work_of_fracture_J_per_m2']:.1f}", f"{m['crack']:.1f}",
                     f"{m['split_crack_J_per_m2']:.1f}", f"{m['split_bulk_J_per_m2']:.1f}",
                     f"{m['split_sliding_J_per_m2']:.1f}", f"{m['split_damping_J_per_m2']:.1f}",
                     f"{m['kinetic_max_after_peak_over_elastic_at_peak']:.3f}",
                     "yes" if m["followed"] else f"no ({m['post_peak_class']} at "
                     f"{m['followed_down_to_over_peak']:.2f})",
                     f"{m['young_modulus_elastic_Pa'] / 1e9:.1f}")
            print("| " + " | ".join(str(c) for c in cells) + " |")


if __name__ == "__main__":
    main()
