"""Bazant's size effect law fitted to the notched beams of `make -C decks bending`
(docs/bending.md, "The size effect"): reads the runs' summary.toml, prints each beam's
nominal strength and the fit (B, d_0, the brittleness d/d_0, the implied G_f, R^2), and
draws sigma_N against d with the fitted law (log-log) when matplotlib is there.

    python size_effect.py [--ft PA] [--young PA] [--figure PNG] RUN_DIR...
"""

import argparse
import math
import sys
import tomllib
from pathlib import Path

from sdec_cli.programmes import bending, measures


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--ft", type=float, default=0.0, help="tensile strength f_t for B, Pa")
    ap.add_argument("--young", type=float, default=0.0,
                    help="E for the implied G_f, Pa (default: each deck's)")
    ap.add_argument("--figure", type=Path, default=None)
    a = ap.parse_args(argv)
    depth, strength, alpha, young = [], [], set(), set()
    for run in a.runs:
        res = tomllib.loads((run / "summary.toml").read_text())["result"]
        deck = tomllib.loads((run / "deck.resolved.toml").read_text())
        depth.append(res["depth_m"])
        strength.append(res["nominal_strength_Pa"])
        alpha.add(round(res["notch_depth_m"] / res["depth_m"], 6))
        young.add(deck["material"]["young_modulus"])
        print(f"{run.name}: d = {1e3 * res['depth_m']:.4g} mm, P_max = "
              f"{res['peak_load_N']:.4g} N, sigma_N = {res['nominal_strength_Pa'] / 1e6:.4g} MPa"
              f" ({res['stop_reason']})")
    if len(alpha) != 1:
        print(f"size_effect.py: the beams are not similar (a_0/d = {sorted(alpha)})",
              file=sys.stderr)
        return 2
    fit = measures.size_effect_fit(depth, strength, a.ft or None)
    if "note" in fit:
        print(f"no fit: {fit['note']}")
        return 1
    e = a.young or young.pop()
    gf = bending.size_effect_fracture_energy(fit, alpha.pop(), e)
    b = f"B = {fit['B']:.3g} (f_t {a.ft / 1e6:.3g} MPa), " if "B" in fit else ""
    print(f"Bazant: sigma_N = B f_t / sqrt(1 + d/d_0): B f_t = {fit['B_ft_Pa'] / 1e6:.3g} MPa, "
          f"{b}d_0 = {1e3 * fit['d0_m']:.3g} mm, brittleness d/d_0 = "
          + ", ".join(f"{v:.3g}" for v in fit["brittleness"])
          + f"; implied G_f = {gf:.3g} J/m2 (E {e / 1e9:.3g} GPa); R^2 = {fit['r_squared']:.3f}"
          f" ({fit['points']} beams)")
    if a.figure:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("no matplotlib: no figure", file=sys.stderr)
            return 0
        fig, ax = plt.subplots(figsize=(6, 4.5))
        ax.semilogx([1e3 * v for v in depth], [v / 1e6 for v in strength], "ko", label="beams")
        lo, hi = min(depth) / 2, max(depth) * 2
        xs = [lo * (hi / lo) ** (k / 60) for k in range(61)]
        ax.semilogx([1e3 * x for x in xs],
                  [fit["B_ft_Pa"] / math.sqrt(1 + x / fit["d0_m"]) / 1e6 for x in xs], "C0-",
                  label=f"Bazant: d_0 = {1e3 * fit['d0_m']:.3g} mm, R$^2$ = "
                        f"{fit['r_squared']:.3f}")
        ax.semilogx([1e3 * x for x in xs], [fit["B_ft_Pa"] / 1e6] * len(xs), "C1:",
                  label="strength criterion")
        lefm = [x for x in xs if fit["d0_m"] / x < 2.25]  # below 1.5 B f_t
        if lefm:
            ax.semilogx([1e3 * x for x in lefm],
                      [fit["B_ft_Pa"] * math.sqrt(fit["d0_m"] / x) / 1e6 for x in lefm], "C2:",
                      label="LEFM (slope -1/2)")
        from matplotlib.ticker import NullFormatter, ScalarFormatter
        ax.set_xticks([1e3 * v for v in fit["sizes_m"]])
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        top = max(max(strength), fit["B_ft_Pa"]) / 1e6
        ax.set_ylim(0.0, 1.3 * top)
        ax.set_xlabel("beam depth d [mm]")
        ax.set_ylabel("nominal strength 1.5 P S / (b d$^2$) [MPa]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        fig.savefig(a.figure, dpi=110, bbox_inches="tight")
        print(f"figure: {a.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
