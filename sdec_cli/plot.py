"""``sdec plot RUN_DIR``: PNG figures of a run folder (stress-strain, damage, energy).

matplotlib is an optional extra (``pip install 'sdec[plot]'``); without it the command says so
and exits 2.  Reads only the run folder's ``history.csv`` and ``summary.toml``.
"""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path

from sdec_cli.errors import UsageError


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UsageError("sdec plot needs matplotlib: pip install 'sdec[plot]' "
                         "(or pip install matplotlib)") from None
    return plt


def read_history(path: Path) -> dict[str, list[float]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise UsageError(f"{path} is empty")
    cols = {name: [] for name in rows[0]}
    for row in rows[1:]:
        if len(row) != len(rows[0]):
            continue
        for name, value in zip(rows[0], row):
            cols[name].append(float(value))
    return cols


def plot_run(run_dir: Path) -> list[str]:
    hist_path = run_dir / "history.csv"
    if not hist_path.is_file():
        raise UsageError(f"{run_dir} has no history.csv: not an sdec run folder")
    plt = _pyplot()
    h = read_history(hist_path)
    summary = {}
    if (run_dir / "summary.toml").is_file():
        summary = tomllib.loads((run_dir / "summary.toml").read_text())
    title = summary.get("result", {}).get("programme", run_dir.name)
    sgn = -1.0 if title == "compression" else 1.0  # plot the loading direction positive
    written = []
    if "axial_strain" in h:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        ax.plot([sgn * x * 1e3 for x in h["axial_strain"]],
                [sgn * s / 1e6 for s in h["axial_stress_Pa"]], label="axial")
        ax.plot([sgn * x * 1e3 for x in h["radial_strain"]],
                [sgn * s / 1e6 for s in h["axial_stress_Pa"]], label="radial", ls="--")
        ax.set_xlabel("strain (loading direction > 0) [1e-3]")
        ax.set_ylabel("axial stress (loading direction > 0) [MPa]")
        ax.set_title(f"{title}: stress-strain")
        ax.grid(alpha=0.3)
        ax.legend()
        path = run_dir / "stress_strain.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))

        fig, ax = plt.subplots(figsize=(6, 4.5))
        total = [a + b + c for a, b, c in zip(h["links_intact"], h["links_softening"],
                                               h["links_broken"])]
        ax.plot([sgn * x * 1e3 for x in h["axial_strain"]],
                [b / t if t else 0 for b, t in zip(h["links_broken"], total)], label="broken")
        ax.plot([sgn * x * 1e3 for x in h["axial_strain"]],
                [b / t if t else 0 for b, t in zip(h["links_softening"], total)],
                label="softening")
        ax.set_xlabel("axial strain (loading direction > 0) [1e-3]")
        ax.set_ylabel("fraction of links")
        ax.set_title(f"{title}: damage")
        ax.grid(alpha=0.3)
        ax.legend()
        path = run_dir / "damage.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))

    if "external_work_J" in h:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        t = [x * 1e3 for x in h["time_s"]]
        for key, label in (("external_work_J", "external work"), ("elastic_J", "elastic"),
                           ("kinetic_J", "kinetic"), ("damping_J", "damping"),
                           ("softening_J", "softening"), ("rupture_J", "rupture"),
                           ("slip_J", "sliding")):
            ax.plot(t, h[key], label=label)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("energy [J]")
        ax.set_title(f"{title}: energy balance")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        path = run_dir / "energy.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))
    return written
