"""The figures of a Hopkinson run (``sdec plot``): ``forces.png`` (face forces and broken
links against time, the paper's Fig. 14), ``stress_strain.png`` (eqs. 26-27, Fig. 15),
``damage.png`` (broken fraction against the stress) and, bar-coupled, ``waves.png``.
matplotlib comes in as ``plt`` from :mod:`sdec_cli.io.plot`."""

from __future__ import annotations

from pathlib import Path

from sdec_cli.io import plot


def draw(name: str, plt, h: dict, run_dir: Path, res: dict) -> list[str]:
    """One of the figures of :attr:`Hopkinson.figure_columns`."""
    return {"forces": _forces, "waves": _waves}[name](plt, h, run_dir, res)


def _forces(plt, h: dict, run_dir: Path, res: dict) -> list[str]:
    """Fig. 14 (face forces, broken links), Fig. 15 (eqs. 26-27), damage vs stress, waves."""
    name = _rate_name(run_dir, res)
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
    out.append(plot.save_figure(fig, run_dir / "forces.png"))

    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot([-e * 1e3 for e in h["strain"]], [s / 1e6 for s in h["stress_Pa"]])
    peak = plot.summary_number(res, "peak_stress_Pa")
    at = plot.summary_number(res, "strain_at_peak")
    if peak is not None and at is not None:
        ax.plot([at * 1e3], [peak / 1e6], "o", c="C3", label=f"peak {peak / 1e6:.1f} MPa")
        ax.legend(fontsize=8)
    ax.set_xlabel("strain, eq. 26 integrated, compression > 0 [1e-3]")
    ax.set_ylabel("stress (F_input + F_output) / 2 S_s, compression > 0 [MPa]")
    ax.set_title(f"{name}: stress-strain (Fig. 15)")
    ax.grid(alpha=0.3)
    out.append(plot.save_figure(fig, run_dir / "stress_strain.png"))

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
    out.append(plot.finish_figure(fig, ax, run_dir / "damage.png", legend_size=8))
    return out


def _waves(plt, h: dict, run_dir: Path, res: dict) -> list[str]:
    """Bar-coupled Hopkinson: the incident, reflected and transmitted strains at the faces."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    t_us = [x * 1e6 for x in h["time_s"]]
    for key, label in (("eps_incident", "incident"), ("eps_reflected", "reflected"),
                       ("eps_transmitted", "transmitted")):
        ax.plot(t_us, [e * 1e6 for e in h[key]], label=label)
    ax.set_xlabel("time [us]")
    ax.set_ylabel("bar strain at the faces, compression > 0 [1e-6]")
    ax.set_title(f"{_rate_name(run_dir, res)}: bar waves (eqs. 22-25)")
    return [plot.finish_figure(fig, ax, run_dir / "waves.png", legend_size=8)]


def _rate_name(run_dir: Path, res: dict) -> str:
    rate = plot.summary_number(res, "target_strain_rate_per_s")
    return f"{run_dir.name}" + (f" ({rate:g} 1/s)" if rate else "")
