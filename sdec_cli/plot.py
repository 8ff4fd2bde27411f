"""``sdec plot RUN_DIR``: PNG figures of a run folder (stress-strain, damage, energy).

Uniaxial runs: ``stress_strain.png``, ``damage.png``, ``energy.png``.  Hopkinson runs (a
history with ``force_input_N``): ``forces.png`` (face forces and broken links against time, the
paper's Fig. 14), ``stress_strain.png`` (eqs. 26-27, Fig. 15), ``damage.png`` (broken fraction
against the stress), ``energy.png``, and ``waves.png`` in bar-coupled mode.

matplotlib is an optional extra (``pip install 'sdec[plot]'``); without it the command says so
and exits 2.  Reads only the run folder's ``history.csv`` and ``summary.toml``.

A batch folder (``sdec batch``, detected by its ``results.csv``): :func:`plot_batch` draws one
results column against one override key, ``<y>_vs_<x>.png``.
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
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(rows[0]):
            continue
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise UsageError(f"{path}: line {k} holds a value that is not a number; expected "
                             "the history.csv of an sdec run") from None
        for name, value in zip(rows[0], values):
            cols[name].append(value)
    return cols


def _crack_map(plt, run_dir: Path, title: str) -> list[str]:
    """Where the cracks are: x-z and y-z views, coloured by mode (tension, shear)."""
    import csv

    with open(run_dir / "cracks.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    fig, axes = plt.subplots(1, 2, figsize=(8, 5), sharey=True)
    for ax, horiz in zip(axes, ("x_m", "y_m")):
        for mode, colour in (("tension", "tab:blue"), ("shear", "tab:red")):
            sel = [r for r in rows if r["mode"] == mode]
            ax.scatter([float(r[horiz]) * 1e3 for r in sel], [float(r["z_m"]) * 1e3 for r in sel],
                       s=4, c=colour, label=f"{mode} ({len(sel)})")
        ax.set_xlabel(f"{horiz[0]} [mm]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("z [mm]")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{title}: {len(rows)} cracks (broken links)")
    fig.tight_layout()
    path = run_dir / "cracks.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [str(path)]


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
    sgn = -1.0 if title in ("compression", "triaxial") else 1.0  # loading direction positive
    title = f"{run_dir.name} ({title})"
    written = []
    if "axial_strain" in h:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        ax.plot([sgn * x * 1e3 for x in h["axial_strain"]],
                [sgn * s / 1e6 for s in h["axial_stress_Pa"]], label="axial")
        ax.plot([sgn * x * 1e3 for x in h["radial_strain"]],
                [sgn * s / 1e6 for s in h["axial_stress_Pa"]], label="radial", ls="--")
        load = [sgn * v / 1e6 for v in h["axial_stress_Pa"]]
        ipk = max(range(len(load)), key=load.__getitem__)
        ax.plot([sgn * h["axial_strain"][ipk] * 1e3], [load[ipk]], "k^",
                label=f"peak {load[ipk]:.2f} MPa")
        ax.set_xlabel("strain (loading direction > 0) [1e-3]")
        ax.set_ylabel("axial stress (loading direction > 0) [MPa]")
        ax.set_title(f"{title}: stress-strain")
        written.append(_finish(fig, ax, run_dir / "stress_strain.png"))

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
        written.append(_finish(fig, ax, run_dir / "damage.png"))

    if "force_input_N" in h:
        written += _hopkinson_figures(plt, h, run_dir, summary)

    if (run_dir / "cracks.csv").is_file():
        written += _crack_map(plt, run_dir, title)

    if "external_work_J" in h:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        t = [x * 1e3 for x in h["time_s"]]
        for key, label in (("external_work_J", "external work"), ("elastic_J", "elastic"),
                           ("kinetic_J", "kinetic"), ("damping_J", "damping"),
                           ("softening_J", "softening"), ("rupture_J", "rupture"),
                           ("slip_J", "sliding")):
            if key in h:
                ax.plot(t, h[key], label=label)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("energy [J]")
        ax.set_title(f"{title}: energy balance")
        written.append(_finish(fig, ax, run_dir / "energy.png", legend_size=8))
    return written


def _finish(fig, ax, path: Path, legend_size=None) -> str:
    """Grid, legend, save: the common tail of the single-axis figures."""
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend_size)
    return _save(fig, path)


def _save(fig, path: Path) -> str:
    from sdec_cli.writers import atomic_path

    fig.tight_layout()
    with atomic_path(path) as tmp:  # a full disk leaves the old figure, not half a new one
        fig.savefig(tmp, dpi=120, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return str(path)


def _hopkinson_figures(plt, h: dict, run_dir: Path, summary: dict) -> list[str]:
    """Fig. 14 (face forces, broken links), Fig. 15 (eqs. 26-27), damage vs stress, waves."""
    res = summary.get("result", {})
    rate = res.get("target_strain_rate_per_s")
    name = f"{run_dir.name}" + (f" ({rate:g} 1/s)" if rate else "")
    t_us = [x * 1e6 for x in h["time_s"]]
    out = []

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(t_us, [f / 1e3 for f in h["force_input_N"]], label="F_input")
    ax.plot(t_us, [f / 1e3 for f in h["force_output_N"]], label="F_output")
    if "force_incident_N" in h:
        ax.plot(t_us, [f / 1e3 for f in h["force_incident_N"]], ls=":", c="gray",
                label="F_I (incident)")
    ax.set_xlabel("time [us]")
    ax.set_ylabel("face force, compression > 0 [kN]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t_us, h["links_broken"], c="k", ls="--", lw=1, label="broken links")
    ax2.set_ylabel("broken links")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="center right")
    ax.set_title(f"{name}: face forces (Fig. 14)")
    out.append(_save(fig, run_dir / "forces.png"))

    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot([-e * 1e3 for e in h["strain"]], [s / 1e6 for s in h["stress_Pa"]])
    if "peak_stress_Pa" in res:
        ax.plot([res["strain_at_peak"] * 1e3], [res["peak_stress_Pa"] / 1e6], "o", c="C3",
                label=f"peak {res['peak_stress_Pa'] / 1e6:.1f} MPa")
        ax.legend(fontsize=8)
    ax.set_xlabel("strain, eq. 26 integrated, compression > 0 [1e-3]")
    ax.set_ylabel("stress (F_input + F_output) / 2 S_s, compression > 0 [MPa]")
    ax.set_title(f"{name}: stress-strain (Fig. 15)")
    ax.grid(alpha=0.3)
    out.append(_save(fig, run_dir / "stress_strain.png"))

    # broken fraction against the stress on the rising branch (damage at equal stress)
    stress = h["stress_Pa"]
    ipk = max(range(len(stress)), key=lambda k: stress[k]) if stress else 0
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot([s / 1e6 for s in stress[:ipk + 1]], h["broken_fraction"][:ipk + 1],
            label="rising branch")
    ax.plot([s / 1e6 for s in stress[ipk:]], h["broken_fraction"][ipk:], ls="--",
            label="after the peak")
    ax.set_xlabel("stress, compression > 0 [MPa]")
    ax.set_ylabel("broken fraction of the breakable links")
    ax.set_title(f"{name}: damage against stress")
    out.append(_finish(fig, ax, run_dir / "damage.png", legend_size=8))

    if "eps_incident" in h:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for key, label in (("eps_incident", "incident"), ("eps_reflected", "reflected"),
                           ("eps_transmitted", "transmitted")):
            ax.plot(t_us, [e * 1e6 for e in h[key]], label=label)
        ax.set_xlabel("time [us]")
        ax.set_ylabel("bar strain at the faces, compression > 0 [1e-6]")
        ax.set_title(f"{name}: bar waves (eqs. 22-25)")
        out.append(_finish(fig, ax, run_dir / "waves.png", legend_size=8))
    return out


# --------------------------------------------------------------------------------------------
# a batch folder (sdec batch): one results.csv column against one override key

DEFAULT_BATCH_Y = "result.peak_stress_Pa"


def _number(text: str):
    """A results.csv cell as a float, or None (strings, empty cells)."""
    try:
        v = float(text)
    except ValueError:
        return None
    return v if v == v else None


def plot_batch(folder: Path, x: str | None = None, y: str | None = None) -> str:
    """``<y>_vs_<x>.png`` in the batch folder: y (a results.csv column) against the override
    key x over the finished jobs, one series per combination of the other override keys."""
    import re

    try:
        with open(folder / "results.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        keys = tomllib.loads((folder / "batch.toml").read_text())["keys"]
    except (OSError, KeyError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"{folder}: not a readable batch folder ({exc})") from None
    columns = list(rows[0]) if rows else []
    x = x or (keys[0] if keys else None)
    y = y or DEFAULT_BATCH_Y
    if x not in keys:
        raise UsageError(f"--x {x}: not an override key of this batch ({', '.join(keys)})")
    if y not in columns:
        raise UsageError(f"--y {y}: not a column of {folder / 'results.csv'} (e.g. "
                         + ", ".join(c for c in columns if c.startswith("result.")) + ")")
    others = [k for k in keys if k != x]
    series: dict[tuple, list[tuple]] = {}
    for r in rows:
        yv = _number(r[y])
        if r["status"] == "done" and yv is not None:
            series.setdefault(tuple(r[k] for k in others), []).append((r[x], yv))
    if not series:
        raise UsageError(f"{folder}: no finished job has a number in {y}")
    numeric = all(_number(v) is not None for pts in series.values() for v, _ in pts)
    labels = sorted({v for pts in series.values() for v, _ in pts})  # categorical x
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for combo, pts in sorted(series.items()):
        if numeric:
            pts = sorted((_number(v), w) for v, w in pts)
        else:
            pts = sorted((labels.index(v), w) for v, w in pts)
        name = ", ".join(f"{k.rsplit('.', 1)[-1]} = {v or 'deck'}" for k, v in zip(others, combo))
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=name or None)
    if not numeric:
        ax.set_xticks(range(len(labels)), labels)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{folder.name}: {y} against {x}", fontsize=9)
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=8)
    safe = re.sub(r"[^A-Za-z0-9._+-]+", "_", f"{y}_vs_{x}")
    return _save(fig, folder / f"{safe}.png")
