"""``sdec plot RUN_DIR``: PNG figures of a run folder (stress-strain, damage, energy).

Which figures a run gets is its programme's (``Programme.figures_for``): the figures drawn
here (``stress_strain.png``, ``damage.png``, ``energy.png``, and under crack-opening control,
``loading.control = "gauge"``, ``sigma_w.png``: the stress against the crack opening w, the
gauge opening less its elastic part), or the programme's own (``Programme.draw_figure``: the
face forces and bar waves of a dynamic test, in ``sdec_cli/programmes/``), with the sign that
makes its loading positive (``Programme.plot_sign``).  With ``cracks.csv``: ``cracks.png``,
where the cracks are.

matplotlib is an optional extra (``pip install 'sdec[plot]'``); without it the command says so
and exits 2.  Reads only the run folder's ``history.csv``, ``summary.toml`` (or, before the run
has one, ``deck.resolved.toml``) and ``cracks.csv``, all of them checked before the first
figure is drawn: a file that is not what sdec writes is a UsageError naming it.

A batch folder (``sdec batch``, detected by its ``results.csv``): :func:`plot_batch` draws one
results column against one override key, ``<y>_vs_<x>.png``, in the run plots' units (MPa,
GPa, mm, 1e-3 for strains).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from sdec_cli.io.cracks import MODE_NAMES, SHEAR, TENSION
from sdec_cli.errors import UsageError
from sdec_cli.io.writers import HISTORY, read_csv_rows, read_history, read_text


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UsageError("sdec plot needs matplotlib: pip install 'sdec[plot]' "
                         "(or pip install matplotlib)") from None
    return plt


# what each figure reads from history.csv (its first column marks it); a history without them
# is refused before any figure is drawn (a run folder keeps exactly what it had).  These are
# the figures any programme may list (Programme.figures); a programme's own figures are
# declared and drawn by the programme (Programme.figure_columns, draw_figure)
FIGURES = {
    "stress_strain": ("axial_strain", "radial_strain", "axial_stress_Pa"),
    "damage": ("links_broken", "links_intact", "links_softening", "axial_strain"),
    "sigma_w": ("gauge_opening_m", "axial_stress_Pa"),
    "energy": ("external_work_J", "time_s"),
}
CRACK_COLUMNS = ("x_m", "y_m", "z_m", "mode")


def _records(path: Path, what: str, need: tuple = ()) -> list[dict[str, str]]:
    """A CSV file as one dict per row (header names); the columns ``need`` must be there."""
    rows = read_csv_rows(path, what)
    _require(path, rows[0], need, what)
    return [dict(zip(rows[0], r)) for r in rows[1:] if len(r) == len(rows[0])]


def _require(path: Path, columns, need, what: str) -> None:
    missing = [c for c in dict.fromkeys(need) if c not in columns]
    if missing:
        raise UsageError(f"{path} has no column {', '.join(missing)}: expected {what}")


def read_toml(path: Path, what: str) -> dict:
    """A TOML file sdec wrote, or a UsageError naming it and what is wrong."""
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path} is not TOML ({exc}): expected {what}") from None


def _table(doc: dict, name: str, path: Path) -> dict:
    value = doc.get(name, {})
    if not isinstance(value, dict):
        raise UsageError(f"{path}: {name} is not a table (got {_brief(value)}); expected the "
                         f"{path.name} sdec writes")
    return value


def _brief(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."


def summary_number(table: dict, key: str) -> float | None:
    """A number of a summary table, or None (absent, or not a number)."""
    v = table.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _run_facts(run_dir: Path) -> tuple[dict, str | None, str | None]:
    """(summary [result], programme, control) of a run folder: from summary.toml, or from
    deck.resolved.toml while the run has no summary yet."""
    res, programme, control = {}, None, None
    summary = run_dir / "summary.toml"
    if summary.is_file():
        res = _table(read_toml(summary, "the summary.toml of an sdec run"), "result", summary)
        programme, control = res.get("programme"), res.get("control")
    deck = run_dir / "deck.resolved.toml"
    if programme is None and deck.is_file():
        loading = _table(read_toml(deck, "the deck.resolved.toml of an sdec run"), "loading",
                         deck)
        programme, control = loading.get("programme"), loading.get("control")
    return (res, programme if isinstance(programme, str) else None,
            control if isinstance(control, str) else None)


def _crack_map(plt, run_dir: Path, rows: list[dict], title: str) -> str:
    """Where the cracks are: x-z and y-z views, coloured by mode (tension, shear)."""
    fig, axes = plt.subplots(1, 2, figsize=(8, 5), sharey=True)
    for ax, horiz in zip(axes, ("x_m", "y_m")):
        for mode, colour in ((MODE_NAMES[TENSION], "tab:blue"), (MODE_NAMES[SHEAR], "tab:red")):
            sel = [r for r in rows if r["mode"] == mode]
            ax.scatter([float(r[horiz]) * 1e3 for r in sel], [float(r["z_m"]) * 1e3 for r in sel],
                       s=4, c=colour, label=f"{mode} ({len(sel)})")
        ax.set_xlabel(f"{horiz[0]} [mm]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("z [mm]")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{title}: {len(rows)} cracks (broken links)")
    return save_figure(fig, run_dir / "cracks.png")


def _read_cracks(path: Path) -> list[dict]:
    what = "the cracks.csv of an sdec run"
    rows = _records(path, what, CRACK_COLUMNS)
    for k, r in enumerate(rows, start=2):
        try:
            [float(r[c]) for c in CRACK_COLUMNS[:3]]
        except ValueError:
            raise UsageError(f"{path}: line {k} holds a position that is not a number; "
                             f"expected {what}") from None
    return rows


def plot_run(run_dir: Path) -> list[str]:
    """Every figure of a run folder; everything is read and checked before the first figure is
    drawn, so a folder that cannot give them all is refused (UsageError) untouched."""
    from sdec_cli.programmes import programme_class, programme_of_history, programme_figures

    hist_path = run_dir / "history.csv"
    if not hist_path.exists():
        raise UsageError(f"{run_dir} has no history.csv: not an sdec run folder")
    res, programme, control = _run_facts(run_dir)
    h = read_history(hist_path)
    columns = {**FIGURES, **programme_figures()}
    cls = programme_class(programme, strict=False)
    if cls is None:  # neither summary nor deck: what the columns allow
        cls = programme_of_history(h)
        programme = cls.name if cls else None
        figures = [f for f in (cls.figures if cls else ("energy",)) if columns[f][0] in h]
        if not figures:
            raise UsageError(f"{hist_path} has none of the columns sdec plots ("
                             + ", ".join(c[0] for c in columns.values())
                             + f"): expected {HISTORY}")
        if cls is not None:
            figures += cls.figures_for(res, control, h)[len(cls.figures):]
        elif control == "gauge":
            figures.append("sigma_w")
    else:
        figures = cls.figures_for(res, control, h)
    _require(hist_path, h, [c for f in figures for c in columns[f]], HISTORY)
    cracks = _read_cracks(run_dir / "cracks.csv") if (run_dir / "cracks.csv").exists() else None
    plt = _pyplot()
    sgn = cls.plot_sign if cls else 1.0  # loading direction > 0
    title = f"{run_dir.name} ({programme})" if programme else run_dir.name
    draw = {"stress_strain": lambda: _stress_strain(plt, h, run_dir, sgn, title),
            "damage": lambda: _damage(plt, h, run_dir, sgn, title),
            "sigma_w": lambda: _sigma_w(plt, h, res, run_dir, sgn, title),
            "energy": lambda: _energy(plt, h, run_dir, title)}
    written = []
    for f in figures:
        out = draw[f]() if f in draw else cls.draw_figure(f, plt, h, run_dir, res)
        written += out if isinstance(out, list) else [out]
    if cracks is not None:
        written.append(_crack_map(plt, run_dir, cracks, title))
    return written


def _stress_strain(plt, h: dict, run_dir: Path, sgn: float, title: str) -> str:
    """Axial stress against the axial and the radial strain, the peak marked."""
    load = [sgn * v / 1e6 for v in h["axial_stress_Pa"]]
    strain = [sgn * x * 1e3 for x in h["axial_strain"]]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(strain, load, label="axial")
    ax.plot([sgn * x * 1e3 for x in h["radial_strain"]], load, label="radial", ls="--")
    ipk = max(range(len(load)), key=load.__getitem__)
    ax.plot([strain[ipk]], [load[ipk]], "k^", label=f"peak {load[ipk]:.2f} MPa")
    ax.set_xlabel("strain (loading direction > 0) [1e-3]")
    ax.set_ylabel("axial stress (loading direction > 0) [MPa]")
    ax.set_title(f"{title}: stress-strain")
    return finish_figure(fig, ax, run_dir / "stress_strain.png")


def _damage(plt, h: dict, run_dir: Path, sgn: float, title: str) -> str:
    """The shares of broken and softening links against the axial strain."""
    strain = [sgn * x * 1e3 for x in h["axial_strain"]]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    total = [a + b + c for a, b, c in zip(h["links_intact"], h["links_softening"],
                                           h["links_broken"])]
    for key, label in (("links_broken", "broken"), ("links_softening", "softening")):
        ax.plot(strain, [b / t if t else 0 for b, t in zip(h[key], total)], label=label)
    ax.set_xlabel("axial strain (loading direction > 0) [1e-3]")
    ax.set_ylabel("fraction of links")
    ax.set_title(f"{title}: damage")
    return finish_figure(fig, ax, run_dir / "damage.png")


def _sigma_w(plt, h: dict, res: dict, run_dir: Path, sgn: float, title: str) -> str:
    """Crack-opening control: the stress against the crack opening w, the gauge opening less
    its elastic part sigma L_g / E (E and L_g from summary.toml, as its sigma-w area)."""
    sig = [sgn * v for v in h["axial_stress_Pa"]]
    e, gauge = summary_number(res, "young_modulus_Pa"), summary_number(res, "gauge_length_m")
    if e and gauge and e > 0:
        w = [g - s * gauge / e for g, s in zip(h["gauge_opening_m"], sig)]
        xlabel = "crack opening w = gauge opening - sigma L_g / E [um]"
    else:  # a run without its summary yet
        w = list(h["gauge_opening_m"])
        xlabel = "gauge opening (no E in summary.toml: elastic part included) [um]"
    w_um = [x * 1e6 for x in w]
    mpa = [s / 1e6 for s in sig]
    ipk = max(range(len(mpa)), key=mpa.__getitem__)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(w_um[:ipk + 1], mpa[:ipk + 1], c="0.6", label="before the peak")
    area = summary_number(res, "sigma_w_area_J_per_m2")
    ax.plot(w_um[ipk:], mpa[ipk:], c="C0", label="after the peak" + (
        f" (area {area:.3g} J/m$^2$)" if area is not None else ""))
    ax.plot([w_um[ipk]], [mpa[ipk]], "k^", label=f"peak {mpa[ipk]:.2f} MPa")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("axial stress, tension > 0 [MPa]")
    ax.set_title(f"{title}: sigma-w (crack-opening control)")
    return finish_figure(fig, ax, run_dir / "sigma_w.png")


def _energy(plt, h: dict, run_dir: Path, title: str) -> str:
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
    return finish_figure(fig, ax, run_dir / "energy.png", legend_size=8)


def finish_figure(fig, ax, path: Path, legend_size=None) -> str:
    """Grid, legend, save: the common tail of the single-axis figures."""
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend_size)
    return save_figure(fig, path)


def save_figure(fig, path: Path) -> str:
    from sdec_cli.io.writers import atomic_path

    fig.tight_layout()
    with atomic_path(path) as tmp:  # a full disk leaves the old figure, not half a new one
        fig.savefig(tmp, dpi=120, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return str(path)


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


# the SI unit a results.csv column name ends with (longest first)
COLUMN_SUFFIXES = (("_J_per_m2", "J/m^2"), ("_per_s", "1/s"), ("_Pa", "Pa"), ("_m", "m"),
                   ("_s", "s"), ("_J", "J"))


def _shown(name: str, unit: str) -> tuple[float, str]:
    """(factor, unit shown) of a quantity in SI ``unit``, as the run plots show it: stresses in
    MPa, moduli in GPa, lengths in mm (crack openings in um), strains in 1e-3."""
    if unit == "Pa":
        return (1e-9, "GPa") if "modulus" in name else (1e-6, "MPa")
    if unit == "m":
        return (1e6, "um") if "opening" in name else (1e3, "mm")
    if not unit and "strain" in name.rsplit(".", 1)[-1]:
        return 1e3, "1e-3"
    return 1.0, unit


def _column_axis(column: str) -> tuple[str, float, str]:
    """(name, factor, unit shown) of a results.csv column, its unit read from the end of its
    name: ``result.peak_stress_Pa`` is drawn in MPa as ``result.peak_stress``."""
    name, unit = column, ""
    for tail, si in COLUMN_SUFFIXES:
        if column.endswith(tail):
            name, unit = column[:-len(tail)], si
            break
    return (name, *_shown(name, unit))


def _key_axis(key: str) -> tuple[float, str, bool]:
    """(factor, unit shown, integer) of a deck key, from its unit and type in the schema."""
    import typing
    from dataclasses import fields, is_dataclass

    from sdec_cli.deck import Deck

    section, _, name = key.partition(".")
    cls = typing.get_type_hints(Deck).get(section)
    found = {f.name: f for f in fields(cls)}.get(name) if is_dataclass(cls) else None
    if found is None:  # not a deck key
        return 1.0, "", False
    factor, shown = _shown(name, found.metadata.get("unit", ""))
    return factor, shown, typing.get_type_hints(cls)[name] is int


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def _batch_folder(folder: Path) -> tuple[list[dict], list[str], list[str]]:
    """(rows of results.csv, its columns, the override keys of batch.toml), checked."""
    what = "the results.csv of an sdec batch"
    header = read_csv_rows(folder / "results.csv", what)[0]
    rows = _records(folder / "results.csv", what, ("status",))
    path = folder / "batch.toml"
    if not path.is_file():
        raise UsageError(f"{folder} has results.csv but no batch.toml: not an sdec batch folder")
    keys = read_toml(path, "the batch.toml of an sdec batch").get("keys")
    if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
        raise UsageError(f"{path}: keys is not a list of deck keys (got {_brief(keys)}); "
                         "expected the batch.toml sdec batch writes")
    if not keys:
        raise UsageError(f"{path} lists no override key: nothing to put on the x axis")
    _require(folder / "results.csv", header, keys, what)
    return rows, header, keys


def plot_batch(folder: Path, x: str | None = None, y: str | None = None) -> str:
    """``<y>_vs_<x>.png`` in the batch folder: y (a results.csv column) against the override
    key x over the finished jobs, one series per combination of the other override keys; both
    in the run plots' units, integer ticks for an integer key (``run.seed``)."""
    import re

    rows, columns, keys = _batch_folder(folder)
    x = x or keys[0]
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
    x_factor, x_unit, x_integer = _key_axis(x)
    y_name, y_factor, y_unit = _column_axis(y)
    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for combo, pts in sorted(series.items()):
        if numeric:
            pts = sorted((_number(v) * x_factor, w * y_factor) for v, w in pts)
        else:
            pts = sorted((labels.index(v), w * y_factor) for v, w in pts)
        name = ", ".join(f"{k.rsplit('.', 1)[-1]} = {_value_text(k, v)}"
                         for k, v in zip(others, combo))
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=name or None)
    if not numeric:
        ax.set_xticks(range(len(labels)), labels)
    elif x_integer:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(_label(x, x_unit if numeric else ""))
    ax.set_ylabel(_label(y_name, y_unit))
    ax.set_title(f"{folder.name}: {y_name} against {x}", fontsize=9)
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=8)
    safe = re.sub(r"[^A-Za-z0-9._+-]+", "_", f"{y}_vs_{x}")
    return save_figure(fig, folder / f"{safe}.png")


def _value_text(key: str, value: str) -> str:
    """An override value in a legend, in the unit of its axis (``4e6`` Pa: ``4 MPa``)."""
    v = _number(value)
    if not value:
        return "deck"
    if v is None:
        return value
    factor, unit, _ = _key_axis(key)
    return f"{v * factor:g} {unit}".rstrip()
