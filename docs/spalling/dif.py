"""The figure dif.png of docs/spalling.md: the spall strength over the quasistatic tensile
strength against the strain rate at the spall plane, beside Malvar & Ross (1998) and fib Model
Code 2010 (computed by sdec_cli.programmes.spalling).

    python docs/spalling/dif.py SPALL_RESULTS.csv TENSION_RESULTS.csv OUT.png

SPALL_RESULTS.csv: the results.csv of a `sdec batch` of spalling runs; TENSION_RESULTS.csv:
that of quasistatic tension runs of the same material (their mean peak stress is f_t).
"""

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sdec_cli.programmes.spalling import malvar_ross_dif, mc2010_dif  # noqa: E402


def rows(path):
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if r["status"] == "done"]


def main(spall_csv, tension_csv, out):
    f_t = float(np.mean([float(r["result.peak_stress_Pa"]) for r in rows(tension_csv)]))
    runs = rows(spall_csv)
    rate = np.array([float(r["result.spall_plane_strain_rate_per_s"]) for r in runs])
    novikov = np.array([float(r["result.spall_strength_Pa"]) for r in runs]) / f_t
    plane = np.array([float(r["result.spall_plane_stress_Pa"]) for r in runs]) / f_t
    grid = np.logspace(0, np.log10(300.0), 100)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(grid, [malvar_ross_dif(x) for x in grid], c="k", label="Malvar & Ross 1998 "
            "(f'c = 50 MPa)")
    ax.plot(grid, [mc2010_dif(x) for x in grid], c="k", ls="--", label="fib Model Code 2010")
    ax.plot(rate, novikov, "o", c="C0", label="sdec: Novikov 0.5 rho C0 dv_pb / f_t")
    ax.plot(rate, plane, "s", c="C3", label="sdec: tension measured at the spall plane / f_t")
    ax.axhline(1.0, c="gray", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("strain rate at the spall plane [1/s]")
    ax.set_ylabel("dynamic increase factor of the tensile strength")
    ax.set_title(f"spalling without a rate law (f_t = {f_t / 1e6:.2f} MPa, quasistatic)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main(*sys.argv[1:4])
