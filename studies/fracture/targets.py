"""The targets of the fracture issue over many seeds: one `sdec batch` folder holding tension
(gauge control, to 5 % of the peak) and compression (platen control, past 3 eps_c) jobs of one
deck with different `run.seed`.

    python studies/fracture/targets.py BATCH_DIR

Prints one line per target: the mean and standard deviation over the seeds, the target, and
whether the mean holds it.  Poisson's ratio of the strength runs (10-40 % of the peak) is
compared with the elastic value given as --elastic-nu (the deck's poisson_ratio by default,
0.2).  Helpers come from summarise.py beside this file.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from summarise import column, history, residual_at_three_peak_strains  # noqa: E402


def line(name, v, target, holds):
    m = float(np.mean(v)) if len(v) else float("nan")
    s = float(np.std(v)) if len(v) else float("nan")
    ok = "yes" if holds(m) else "no"
    print(f"| {name} | {len(v)} | {m:.4g} ± {s:.2g} | {target} | {ok} |")
    return m


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=Path)
    ap.add_argument("--elastic-nu", type=float, default=0.2)
    ap.add_argument("--young", type=float, default=30e9, help="target E [Pa]")
    args = ap.parse_args()
    with open(args.batch / "results.csv", newline="") as f:
        jobs = [r for r in csv.DictReader(f) if r["status"] == "done"]
    ten = [r for r in jobs if r["result.programme"] == "tension"]
    com = [r for r in jobs if r["result.programme"] == "compression"]
    print("| target | seeds | mean ± std | goal | holds? |")
    print("|---|---|---|---|---|")
    e_goal = args.young
    line("E tension [GPa]", column(ten, "result.young_modulus_Pa", 1e-9),
         f"{e_goal / 1e9:g} ± 3 %", lambda m: abs(m * 1e9 / e_goal - 1) <= 0.03)
    line("E compression [GPa]", column(com, "result.young_modulus_Pa", 1e-9),
         f"{e_goal / 1e9:g} ± 3 %", lambda m: abs(m * 1e9 / e_goal - 1) <= 0.03)
    nu0 = args.elastic_nu
    for name, rows in (("tension", ten), ("compression", com)):
        line(f"nu {name} (10-40 % of peak)", column(rows, "result.poisson_ratio"),
             f"{nu0:g} ± 0.02", lambda m: abs(m - nu0) <= 0.02)
    st = line("sigma_t [MPa]", column(ten, "result.peak_stress_Pa", 1e-6), "5 ± 5 %",
              lambda m: abs(m / 5 - 1) <= 0.05)
    sc = line("sigma_c [MPa]", column(com, "result.peak_stress_Pa", 1e-6), "50 ± 5 %",
              lambda m: abs(m / 50 - 1) <= 0.05)
    ratio = sc / st
    print(f"| sigma_c / sigma_t (of the means) | - | {ratio:.3g} | 8-12 | "
          f"{'yes' if 8 <= ratio <= 12 else 'no'} |")
    line("tension peak strain [sigma_t/E]", column(ten, "result.peak_strain_over_elastic"),
         "<= 1.3", lambda m: m <= 1.3)
    line("tension secant at 70 % [E]", column(ten, "result.secant_over_young_modulus"),
         ">= 0.9", lambda m: m >= 0.9)
    low = column(ten, "result.lowest_stress_after_peak_over_peak")
    print(f"| tension followed to 5 % of the peak | {len(low)} | "
          f"{int(np.sum(low <= 0.0501))} of {len(low)} seeds | every seed | "
          f"{'yes' if len(low) and np.all(low <= 0.0501) else 'no'} |")
    ku = column(ten, "result.kinetic_after_peak_over_elastic_at_peak")
    line("tension K after peak / U at peak", ku, "< 0.01 (every seed)",
         lambda m: len(ku) > 0 and bool(np.all(ku < 0.01)))
    print(f"|   seeds with K/U < 0.01 | - | {int(np.sum(ku < 0.01))} of {len(ku)} | - | - |")
    line("tension damage band [H]", column(ten, "result.damage_band_width_over_height"),
         "one crack (narrow band)", lambda m: m <= 0.2)
    line("tension crack G_f [J/m2]", column(ten, "result.crack_fracture_energy_J_per_m2"),
         "60 ± 30 %", lambda m: abs(m / 60 - 1) <= 0.3)
    line("tension sigma-w area [J/m2]", column(ten, "result.sigma_w_area_J_per_m2"),
         "(60 ± 30 %)", lambda m: abs(m / 60 - 1) <= 0.3)
    res = np.array([residual_at_three_peak_strains(history(args.batch, r["folder"]))
                    for r in com])
    res = res[np.isfinite(res)]
    line("compression sigma(3 eps_c) / sigma_c", res, "< 0.6", lambda m: m < 0.6)


if __name__ == "__main__":
    main()
