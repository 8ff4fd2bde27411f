"""What the ``check``, ``pack`` and ``plot`` commands do (``run`` is :mod:`sdec_cli.runner`,
``calibrate`` :mod:`sdec_cli.calibrate`, ``batch`` :mod:`sdec_cli.batch`); the build they
share is :mod:`sdec_cli.assembly`.
"""

from __future__ import annotations

import time
from pathlib import Path

import tomli_w

from sdec_cli.assembly import build_simulation, describe_build
from sdec_cli.deck import load_deck, resolved_dict
from sdec_cli.errors import UsageError
from sdec_cli.estimate import check_fits
from sdec_cli.programmes import check_available, validate_inputs


# --------------------------------------------------------------------------------------------
# commands

def check_job(deck_path: str, overrides: list[str], build: bool = True) -> str:
    deck = load_deck(deck_path, overrides)
    validate_inputs(deck)
    size = check_fits(deck)  # before the build: what cannot fit is refused
    out = ["# resolved deck", tomli_w.dumps(resolved_dict(deck))]
    if not check_available(deck.loading.programme, strict=False):
        out.append(f"# note: the {deck.loading.programme} programme is not implemented yet; "
                   "`sdec run` will stop with exit code 1")
    if build:
        packing, origin, sim = build_simulation(deck)
        out += ["# derived quantities", tomli_w.dumps(describe_build(deck, packing, origin, sim))]
        e_v = sim.report.voigt_young_modulus
        nu_v = sim.report.voigt_poisson_ratio
        out.append(f"# affine (Voigt) estimate of the built specimen: E_V = {e_v / 1e9:.2f} GPa "
                   f"(deck {deck.material.young_modulus / 1e9:.2f}), nu_V = {nu_v:.3f} "
                   f"(deck {deck.material.poisson_ratio:.3f})")
    out.append(size.verdict())
    return "\n".join(out)


def pack_job(deck_path: str, outdir: str | None, overrides: list[str], force: bool) -> str:
    from sdec_cli import folders
    from sdec_cli import packing as pk
    from sdec_cli.writers import atomic_path, write_toml_atomic

    deck = load_deck(deck_path, overrides)
    out = Path(outdir or Path("runs") / f"{Path(deck_path).stem}-packing")
    inputs = folders.deck_inputs(deck)
    if out.exists() and not force:
        raise UsageError(f"output folder {out} exists; use --force to replace it")
    if out.exists():
        folders.check_replaceable(out, "pack", deck_path, inputs)
    folders.check_writable(out)  # before the build: an unwritable -o is told at once
    t0 = time.perf_counter()
    packing = pk.build_packing(deck.specimen, deck.run.seed, gamma=deck.material.interaction_range)
    elapsed = time.perf_counter() - t0
    q = {k: v for k, v in packing.quality.items() if isinstance(v, (int, float, str))}
    q["build_time_s"] = elapsed
    lock = folders.fresh_folder(out, "pack", deck_path, inputs)
    name = "packing.h5"
    try:
        for name, write in (("packing.h5", pk.write_packing_h5),
                            ("packing.vtu", pk.write_packing_vtu),
                            ("size_histogram.csv", pk.write_histogram_csv)):
            with atomic_path(out / name) as tmp:
                write(tmp, packing)
        name = "quality.toml"
        write_toml_atomic(out / name, {"quality": q})
    except (OSError, RuntimeError) as exc:
        folders.discard(out)
        raise UsageError(f"cannot write {out / name}: "
                         f"{getattr(exc, 'strerror', None) or exc}; nothing was kept") from None
    finally:
        lock.release()
    return tomli_w.dumps({"quality": q}) + f"\nwrote {out}/packing.h5, packing.vtu, " \
        "size_histogram.csv, quality.toml"


def plot_job(run_dir: str, x: str | None = None, y: str | None = None) -> list[str]:
    """Figures of a run, calibration or batch folder; a folder that cannot take them is a
    UsageError and no partial figure is left."""
    from sdec_cli.folders import check_writable

    folder = Path(run_dir)
    if (folder / "results.csv").is_file():
        from sdec_cli.plot import plot_batch

        return [plot_batch(folder, x, y)]
    if x is not None or y is not None:
        raise UsageError("--x and --y are for a batch folder (one with results.csv)")
    calibration = (folder / "calibration.toml").is_file()
    if not calibration and not (folder / "history.csv").exists():
        raise UsageError(f"{folder} holds no history.csv, calibration.toml or results.csv: "
                         "not an sdec run, calibration or batch folder")
    check_writable(folder)
    before = set(folder.glob("*.png"))
    try:
        if calibration:
            from sdec_cli.calibrate import plot_calibration

            try:
                return plot_calibration(folder)
            except (KeyError, IndexError, TypeError, ValueError) as exc:
                raise UsageError(f"{folder / 'calibration.toml'} is not what sdec calibrate "
                                 f"writes ({type(exc).__name__}: {exc})") from None
        from sdec_cli.plot import plot_run

        return plot_run(folder)
    except (OSError, UsageError) as exc:
        for p in set(folder.glob("*.png")) - before:  # the figures of this call only
            p.unlink(missing_ok=True)
        if isinstance(exc, UsageError):
            raise
        raise UsageError(f"cannot write the figures in {folder}: "
                         f"{exc.strerror or exc}") from None
