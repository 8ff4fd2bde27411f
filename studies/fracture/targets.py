"""The targets of the fracture issue over many seeds: one `sdec batch` folder holding tension
(gauge control) and compression jobs of one deck with different `run.seed`.

    python studies/fracture/targets.py BATCH_DIR

Prints one line per target: the mean and standard deviation over the seeds, the target, and
whether the mean (or every seed, where the target says so) holds it.  The measures are those
of sdec_cli.programmes.measures (docs/fracture.md, "The measures"), computed again from each
job's history.csv, so batches run before those summary fields existed are judged alike: E and
nu on 2-10 % of the peak (the 10-40 % fit of summary.toml shown beside), "followed" = the
controlled quantity monotone and K/U < 1 % from the peak to the stop, the post-peak class on
the controlled quantity, the work of fracture under the stress against the gauge opening.
Helpers come from summarise.py beside this file.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from summarise import column, history, remeasured, residual_at_three_peak_strains  # noqa: E402


def line(name, v, target, holds=None):
    """One row; ``holds`` None: a figure shown beside a target, not one itself."""
    m = float(np.mean(v)) if len(v) else float("nan")
    s = float(np.std(v)) if len(v) else float("nan")
    ok = "-" if holds is None else "yes" if holds(m) else "no"
    print(f"| {name} | {len(v)} | {m:.4g} ± {s:.2g} | {target} | {ok} |")
    return m


def values(ms, key, scale=1.0) -> np.ndarray:
    """One measure of every job that has it, times scale."""
    return np.array([float(m[key]) * scale for m in ms if key in m])


def every(name, ok, n, target) -> None:
    print(f"| {name} | {n} | {int(np.sum(ok))} of {n} seeds | {target} | "
          f"{'yes' if n and np.all(ok) else 'no'} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("batch", type=Path)
    ap.add_argument("--elastic-nu", type=float, default=0.2, help="target nu")
    ap.add_argument("--young", type=float, default=30e9, help="target E [Pa]")
    ap.add_argument("--followed-to", type=float, default=0.02,
                    help="tension followed down to this share of the peak (every seed)")
    args = ap.parse_args()
    with open(args.batch / "results.csv", newline="") as f:
        jobs = [r for r in csv.DictReader(f) if r["status"] == "done"]
    ten = [r for r in jobs if r["result.programme"] == "tension"]
    com = [r for r in jobs if r["result.programme"] == "compression"]
    mt = [remeasured(args.batch / r["folder"]) for r in ten]
    mc = [remeasured(args.batch / r["folder"]) for r in com]
    print("| target | seeds | mean ± std | goal | holds? |")
    print("|---|---|---|---|---|")
    e_goal, nu0 = args.young, args.elastic_nu
    for name, ms, rows in (("tension", mt, ten), ("compression", mc, com)):
        line(f"E {name}, 2-10 % of the peak [GPa]", values(ms, "young_modulus_elastic_Pa", 1e-9),
             f"{e_goal / 1e9:g} ± 3 %", lambda m: abs(m * 1e9 / e_goal - 1) <= 0.03)
        line(f"  (E {name}, 10-40 % of the peak [GPa])",
             column(rows, "result.young_modulus_Pa", 1e-9), "-")
        line(f"nu {name}, 2-10 % of the peak", values(ms, "poisson_ratio_elastic"),
             f"{nu0:g} ± 3 %", lambda m: abs(m / nu0 - 1) <= 0.03)
    st = line("sigma_t [MPa]", column(ten, "result.peak_stress_Pa", 1e-6), "5 ± 5 %",
              lambda m: abs(m / 5 - 1) <= 0.05)
    sc = line("sigma_c [MPa]", column(com, "result.peak_stress_Pa", 1e-6), "50 ± 5 %",
              lambda m: abs(m / 50 - 1) <= 0.05)
    ratio = sc / st
    print(f"| sigma_c / sigma_t (of the means) | - | {ratio:.3g} | 8-12 | "
          f"{'yes' if 8 <= ratio <= 12 else 'no'} |")
    e_el = [m.get("young_modulus_elastic_Pa", np.nan) for m in mt]
    pk = column(ten, "result.peak_stress_Pa")
    eps = column(ten, "result.strain_at_peak")
    line("tension peak strain [sigma_t/E, E on 2-10 %]", eps * np.array(e_el) / pk, "<= 1.3",
         lambda m: m <= 1.3)
    sec = column(ten, "result.secant_modulus_at_70_percent_Pa")
    line("tension secant at 70 % [E on 2-10 %]", sec / np.array(e_el)[:len(sec)], ">= 0.9",
         lambda m: m >= 0.9)
    n = len(mt)
    fol = np.array([bool(m.get("followed")) for m in mt])
    down = values(mt, "followed_down_to_over_peak")
    every(f"tension followed to {args.followed_to:g} of the peak (monotone gauge, K/U < 1 %)",
          fol & (down <= args.followed_to), n, "every seed")
    line("  followed down to [peak] (until the first dynamic or non-monotone row)", down,
         "-")
    ku = values(mt, "kinetic_max_after_peak_over_elastic_at_peak")
    every("tension K after peak / U at peak < 0.01", ku < 0.01, n, "every seed")
    classes = [m.get("post_peak_class", "") for m in mt + mc]
    print(f"| post-peak classes (tension; compression) | - | "
          f"{', '.join(m.get('post_peak_class', '') for m in mt)}; "
          f"{', '.join(m.get('post_peak_class', '') for m in mc)} | compression class I | "
          f"{'yes' if mc and all(c == 'I' for c in classes[n:]) else 'no'} |")
    line("tension damage band [H]", column(ten, "result.damage_band_width_over_height"),
         "one crack (narrow band)", lambda m: m <= 0.2)
    line("tension work of fracture [J/m2]", values(mt, "work_of_fracture_J_per_m2"),
         "60 ± 20 %", lambda m: abs(m / 60 - 1) <= 0.2)
    for key, name in (("split_bulk_J_per_m2", "bulk"), ("split_crack_J_per_m2", "crack"),
                      ("split_sliding_J_per_m2", "sliding"),
                      ("split_damping_J_per_m2", "damping")):
        line(f"  split: {name} [J/m2]", values(mt, key), "-")
    line("tension crack G_f (summary) [J/m2]",
         column(ten, "result.crack_fracture_energy_J_per_m2"), "-")
    line("tension sigma-w area [J/m2]", column(ten, "result.sigma_w_area_J_per_m2"), "-")
    res = np.array([residual_at_three_peak_strains(history(args.batch, r["folder"]))
                    for r in com])
    res = res[np.isfinite(res)]
    line("compression sigma(3 eps_c) / sigma_c", res, "< 0.6", lambda m: m < 0.6)


if __name__ == "__main__":
    main()
