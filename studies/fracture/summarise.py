"""Summarise `sdec batch` folders of the fracture study into the tables of docs/fracture.md.

    python studies/fracture/summarise.py BATCH_DIR KEY[,KEY...] [--figure PNG]

Groups the jobs of BATCH_DIR/results.csv by the given override keys and prints, per group, the
mean and standard deviation over the seeds of the fracture measures of summary.toml, plus, for
compression, the stress left at three peak strains (from each job's history.csv).  With
--figure, draws the normalised stress-strain curves of the first seed of each group.
"""

from __future__ import annotations

import argparse
import collections
import csv
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from sdec_cli.programmes import measures  # noqa: E402

MEASURES = [
    ("result.peak_stress_Pa", "peak MPa", 1e-6),
    ("result.young_modulus_Pa", "E GPa", 1e-9),
    ("result.poisson_ratio", "nu", 1.0),
    ("result.peak_strain_over_elastic", "eps_pk E/sig", 1.0),
    ("result.secant_over_young_modulus", "E70/E", 1.0),
    ("result.dissipated_before_peak_J_per_m2", "G pre-peak", 1.0),
    ("result.crack_fracture_energy_J_per_m2", "G crack", 1.0),
    ("result.sigma_w_area_J_per_m2", "sigma-w area", 1.0),
    ("result.kinetic_after_peak_over_elastic_at_peak", "K/U_pk", 1.0),
    ("result.sliding_share_of_dissipation", "sliding", 1.0),
    ("result.damage_band_width_over_height", "band/H", 1.0),
]


def history(batch: Path, folder: str):
    with open(batch / folder / "history.csv", newline="") as f:
        return list(csv.DictReader(f))


def remeasured(folder: Path) -> dict:
    """The measures of sdec_cli.programmes.measures computed again from a job's history.csv
    and deck.resolved.toml (folders run before those summary fields existed read alike), with
    the job's summary.toml values beside them (``summary``)."""
    with open(folder / "history.csv", newline="") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    deck = tomllib.loads((folder / "deck.resolved.toml").read_text())
    ld = deck["loading"]
    sign = 1.0 if ld["programme"] == "tension" else -1.0
    d = deck["specimen"]["diameter"]
    load = np.array([sign * r["axial_stress_Pa"] for r in rows])
    ipk = int(np.argmax(load))
    out = measures.uniaxial(rows, sign, np.arange(ipk + 1), 0.0, ld["control"],
                            ld["programme"], math.pi * d * d / 4.0,
                            ld.get("cycle_strain", 0.0) > 0)
    out["summary"] = tomllib.loads((folder / "summary.toml").read_text())["result"]
    out["deck"] = deck
    return out


def residual_at_three_peak_strains(rows) -> float:
    s = np.array([-float(r["axial_stress_Pa"]) for r in rows])
    e = np.array([-float(r["axial_strain"]) for r in rows])
    i = int(np.argmax(s))
    later = np.flatnonzero(e >= 3.0 * e[i])
    return float(s[later[0]] / s[i]) if len(later) else float("nan")


def column(rows, key, scale=1.0) -> np.ndarray:
    """One summary value of every job that has it, times scale."""
    return np.array([float(r[key]) * scale for r in rows if r.get(key) not in ("", None)])


def residual_cell(batch_of, rows) -> str:
    """The table cell of sigma(3 eps_c) / sigma_c: its mean over the compression jobs that
    reach 3 eps_c (``batch_of(row)``: the batch folder of a job)."""
    if rows[0].get("result.programme") != "compression":
        return "-"
    v = np.array([residual_at_three_peak_strains(history(batch_of(r), r["folder"]))
                  for r in rows])
    return f"{np.nanmean(v):.2f}" if np.isfinite(v).any() else "not reached"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=Path)
    ap.add_argument("keys")
    ap.add_argument("--figure", type=Path)
    args = ap.parse_args()
    keys = args.keys.split(",")
    with open(args.batch / "results.csv", newline="") as f:
        jobs = [r for r in csv.DictReader(f) if r["status"] == "done"]
    groups = collections.defaultdict(list)
    for r in jobs:
        groups[tuple(r[k] for k in keys)].append(r)
    head = [k.split(".")[-1] for k in keys] + ["n"] + [m[1] for m in MEASURES] + ["sig(3eps_c)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for g, rows in groups.items():
        cells = list(g) + [str(len(rows))]
        for key, _, scale in MEASURES:
            v = column(rows, key, scale)
            cells.append(f"{v.mean():.3g} ± {v.std():.2g}" if len(v) else "-")
        cells.append(residual_cell(lambda r: args.batch, rows))
        print("| " + " | ".join(cells) + " |")
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax_t, ax_c) = plt.subplots(1, 2, figsize=(10, 4.2))
        for g, rows in groups.items():
            h = history(args.batch, rows[0]["folder"])
            comp = rows[0].get("result.programme") == "compression"
            sgn = -1.0 if comp else 1.0
            s = np.array([sgn * float(r["axial_stress_Pa"]) for r in h])
            ipk = int(np.argmax(s))
            if comp:
                e = np.array([sgn * float(r["axial_strain"]) for r in h])
                ax_c.plot(e / e[ipk], s / s[ipk], label=", ".join(g))
            else:
                w = np.array([float(r["gauge_opening_m"]) for r in h]) * 1e6
                ax_t.plot(w, s / s[ipk], label=", ".join(g))
        ax_t.set_xlabel("gauge opening [um] (tension, crack-opening control)")
        ax_c.set_xlabel("axial strain / strain at peak (compression)")
        for ax in (ax_t, ax_c):
            ax.set_ylabel("stress / peak")
            ax.grid(alpha=0.3)
            if ax.lines:
                ax.legend(fontsize=7)
        for ax in (ax_t, ax_c):
            if not ax.lines:
                ax.remove()
        fig.suptitle(f"{args.batch.name}: first seed of each group")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
