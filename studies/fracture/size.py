"""The size study of docs/fracture.md: element size and specimen size, from `sdec batch` folders
whose jobs vary `specimen.elements`, `specimen.diameter`, `specimen.height` and `run.seed`
(tension under gauge control, compression under platen control).

    python studies/fracture/size.py BATCH_DIR [BATCH_DIR ...] [--figure PNG]

Prints one table row per (programme, specimen, element count): mean ± standard deviation over
the seeds of the strength, crack fracture energy, peak strain (sigma/E), E, nu, K/U after the
peak, damage band, and for compression the stress left at three peak strains.  The element
size is given as the mean element spacing h = (V / n)^(1/3).  --figure draws the strengths,
the crack energy and the peak strain against h (paper's specimen) and against the specimen
diameter (the paper's element size).
"""

from __future__ import annotations

import argparse
import collections
import csv
import math
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from summarise import column, residual_cell  # noqa: E402

COLS = [("result.peak_stress_Pa", "peak MPa", 1e-6),
        ("result.crack_fracture_energy_J_per_m2", "G crack J/m2", 1.0),
        ("result.peak_strain_over_elastic", "eps_pk E/sig", 1.0),
        ("result.young_modulus_Pa", "E GPa", 1e-9),
        ("result.poisson_ratio", "nu", 1.0),
        ("result.kinetic_after_peak_over_elastic_at_peak", "K/U_pk", 1.0),
        ("result.damage_band_width_over_height", "band/H", 1.0)]


def load(batches):
    groups = collections.defaultdict(list)
    for b in batches:
        with open(b / "results.csv", newline="") as f:
            for r in csv.DictReader(f):
                if r["status"] != "done":
                    continue
                key = (r["result.programme"], float(r["specimen.diameter"]),
                       float(r["specimen.height"]), int(r["specimen.elements"]))
                r["_batch"] = b
                groups[key].append(r)
    return dict(sorted(groups.items()))


def stats(rows, key, scale):
    v = column(rows, key, scale)
    return (float(v.mean()), float(v.std())) if len(v) else (math.nan, math.nan)


def spacing(d, h, n):
    return (math.pi * d * d / 4 * h / n) ** (1 / 3)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=Path, nargs="+")
    ap.add_argument("--figure", type=Path)
    args = ap.parse_args()
    groups = load(args.batch)
    head = ["programme", "D x H mm", "elements", "h mm", "seeds"] + [c[1] for c in COLS] + [
        "sig(3eps_c)/sig_c"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    table = {}
    for (prog, d, h, n), rows in groups.items():
        cells = [prog, f"{d * 1e3:g} x {h * 1e3:g}", str(n), f"{spacing(d, h, n) * 1e3:.2f}",
                 str(len(rows))]
        table[(prog, d, h, n)] = {c[0]: stats(rows, c[0], c[2]) for c in COLS}
        for key, _, scale in COLS:
            m, s = table[(prog, d, h, n)][key]
            cells.append(f"{m:.3g} ± {s:.2g}")
        cells.append(residual_cell(lambda r: r["_batch"], rows))
        print("| " + " | ".join(cells) + " |")
    if args.figure:
        figure(table, args.figure)


def figure(table, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    paper = [(k, v) for k, v in table.items() if abs(k[1] - 0.016) < 1e-9
             and abs(k[2] - 0.032) < 1e-9]
    coarse = [(k, v) for k, v in table.items()
              if abs(spacing(*k[1:]) / spacing(0.016, 0.032, 2000) - 1) < 0.02]
    rows = (("element spacing h [mm] (16 x 32 mm cylinder)", paper,
             lambda k: spacing(*k[1:]) * 1e3),
            ("specimen diameter [mm] (h of 2000 elements in 16 x 32 mm)", coarse,
             lambda k: k[1] * 1e3))
    for r, (xlabel, sel, xof) in enumerate(rows):
        for c, (key, label, progs) in enumerate((
                ("result.peak_stress_Pa", "strength [MPa]", ("tension", "compression")),
                ("result.crack_fracture_energy_J_per_m2", "tension crack G_f [J/m2]",
                 ("tension",)),
                ("result.peak_strain_over_elastic", "tension peak strain [sigma_t / E]",
                 ("tension",)))):
            ax = axes[r, c]
            for prog in progs:
                pts = sorted((xof(k), v[key]) for k, v in sel if k[0] == prog)
                if not pts:
                    continue
                x = [p[0] for p in pts]
                m = [p[1][0] for p in pts]
                s = [p[1][1] for p in pts]
                ax.errorbar(x, m, yerr=s, marker="o", capsize=3, label=prog)
            if key == "result.crack_fracture_energy_J_per_m2":
                ax.axhspan(42, 78, color="0.85", label="target 60 ± 30 %")
            if key == "result.peak_strain_over_elastic":
                ax.axhspan(1.1, 1.3, color="0.85", label="concrete 1.1-1.3")
            if key == "result.peak_stress_Pa":
                ax.set_yscale("log")
            ax.set_xlabel(xlabel, fontsize=8)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if ax.lines or ax.collections:
                ax.legend(fontsize=7)
    fig.suptitle("decks/fracture.toml: element size (top) and specimen size (bottom), "
                 "mean ± std over the seeds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
