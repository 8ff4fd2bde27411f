"""What each CLI command does: deck -> packing -> simulation -> programme -> run folder.

``check``, ``pack`` and ``plot`` are here, with the packing cache and the build shared by all
commands; ``run`` is :mod:`sdec_cli.runner` (the run folder, the step loop, checkpoints).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import tomli_w

from sdec_cli._jit import cache_base
from sdec_cli.deck import Deck, load_deck, resolved_dict, section_dict
from sdec_cli.errors import DeckError, Problem, SdecError, UsageError
from sdec_cli.programmes import check_available, validate_inputs

PACKING_ALGORITHM = "fcc-forcebiased-fire-2"  # part of the cache key: bump when packing.py changes


# --------------------------------------------------------------------------------------------
# packing: generated from the seed (cached by a hash of the specimen section) or read

def cache_dir() -> Path:
    return cache_base() / "packings"


def packing_key(deck: Deck) -> str:
    spec = section_dict(deck, "specimen")
    spec.pop("packing_file", None)
    # gamma only enters the packing's quality report (coordination at gamma), but that report
    # is stored with the packing, so it is part of the key too
    blob = json.dumps({"specimen": spec, "seed": deck.run.seed, "algorithm": PACKING_ALGORITHM,
                       "gamma": deck.material.interaction_range}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def get_packing(deck: Deck, log=None):
    """The deck's packing: from specimen.packing_file, the cache, or built and cached."""
    from sdec_cli import packing as pk
    from sdec_cli.writers import atomic_path

    gamma = deck.material.interaction_range
    if deck.specimen.packing_file:
        packing = pk.read_packing_h5(deck.specimen.packing_file)
        _check_packing_geometry(deck, packing)
        return packing, "file"
    path = cache_dir() / f"{packing_key(deck)}.h5"
    if path.is_file():
        try:
            return pk.read_packing_h5(path), "cache"
        except SdecError:
            pass  # unreadable cache entry: rebuild it
    t0 = time.perf_counter()
    packing = pk.build_packing(deck.specimen, deck.run.seed, gamma=gamma)
    if log:
        log(f"packing built in {time.perf_counter() - t0:.2f} s")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            pk.write_packing_h5(tmp, packing)
    except OSError:
        pass  # a read-only cache is not an error
    return packing, "built"


def _check_packing_geometry(deck: Deck, packing) -> None:
    """A packing file must be of the deck's specimen: its masses, stresses and strains use the
    deck's volume, section and height."""
    want = section_dict(deck, "specimen")
    got = packing.specimen or {}
    bad = []
    for k in ("shape", "diameter", "width", "depth", "height"):
        a, b = want.get(k), got.get(k)
        if isinstance(a, float) and isinstance(b, (int, float)):
            if abs(a - b) > 1e-9 * max(abs(a), 1e-30):
                bad.append(f"{k} {b:g} (deck {a:g})")
        elif (a or None) != (b or None):
            bad.append(f"{k} {b!r} (deck {a!r})")
    if bad:
        raise DeckError(Problem("specimen.packing_file", "the packing was made for another "
                                "specimen: " + ", ".join(bad) + "; expected the deck's geometry"))


def _interior_mask(deck: Deck, packing) -> np.ndarray:
    """Elements farther than two largest radii from every face (for 'links inside')."""
    s = deck.specimen
    p, r = packing.pos, packing.radius
    margin = 2.0 * float(r.max())
    inside = (p[:, 2] > margin) & (p[:, 2] < s.height - margin)
    if s.shape == "cylinder":
        inside &= np.hypot(p[:, 0], p[:, 1]) < s.diameter / 2 - margin
    else:
        inside &= (np.abs(p[:, 0]) < s.width / 2 - margin) & (np.abs(p[:, 1]) < s.depth / 2 - margin)
    return inside


def build_simulation(deck: Deck, log=None):
    from sdec_cli import packing as pk
    from sdec_cli.simulation import build

    packing, origin = get_packing(deck, log)
    sim = build(deck, packing, pk.specimen_volume(deck.specimen), _interior_mask(deck, packing))
    return packing, origin, sim


def describe_build(deck: Deck, packing, origin: str, sim) -> dict:
    """The derived quantities of a built specimen (printed by check and run, in the summary)."""
    rep = sim.report
    q = {k: v for k, v in packing.quality.items() if isinstance(v, (int, float, str))}
    return {
        "packing": dict(q, origin=origin),
        "links": {
            "links": rep.links, "platen_links": rep.platen_links,
            "links_per_element": rep.links_per_element,
            "links_per_element_interior": rep.links_per_element_interior,
            "xi_ks_over_kn": rep.xi, "kappa_Pa": rep.kappa,
            "interaction_surface_sum_m2": rep.interaction_surface_sum},
        "elastic_estimate": {
            "voigt_young_modulus_Pa": rep.voigt_young_modulus,
            "voigt_poisson_ratio": rep.voigt_poisson_ratio,
            "voigt_isotropic_young_modulus_Pa": rep.voigt_isotropic_young_modulus,
            "voigt_isotropic_poisson_ratio": rep.voigt_isotropic_poisson_ratio,
            "deck_young_modulus_Pa": deck.material.young_modulus,
            "deck_poisson_ratio": deck.material.poisson_ratio},
        "time_step": {"critical_s": sim.dt_crit, "critical_lower_bound_s": sim.dt_crit_bound,
                      "used_s": sim.dt, "fraction_of_critical": sim.dt / sim.dt_crit},
        "elements": {"specimen": sim.n_spec, "platen": int(len(packing.radius) - sim.n_spec),
                     "global_solid_fraction": sim.phi_g},
    }


# --------------------------------------------------------------------------------------------
# commands

def check_job(deck_path: str, overrides: list[str], build: bool = True) -> str:
    deck = load_deck(deck_path, overrides)
    validate_inputs(deck)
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
    return "\n".join(out)


def pack_job(deck_path: str, outdir: str | None, overrides: list[str], force: bool) -> str:
    from sdec_cli import packing as pk
    from sdec_cli.writers import fresh_folder

    deck = load_deck(deck_path, overrides)
    out = Path(outdir or Path("runs") / f"{Path(deck_path).stem}-packing")
    if out.exists() and not force:
        raise UsageError(f"output folder {out} exists; use --force to replace it")
    t0 = time.perf_counter()
    packing = pk.build_packing(deck.specimen, deck.run.seed, gamma=deck.material.interaction_range)
    elapsed = time.perf_counter() - t0
    fresh_folder(out)
    pk.write_packing_h5(out / "packing.h5", packing)
    pk.write_packing_vtu(out / "packing.vtu", packing)
    pk.write_histogram_csv(out / "size_histogram.csv", packing)
    q = {k: v for k, v in packing.quality.items() if isinstance(v, (int, float, str))}
    q["build_time_s"] = elapsed
    from sdec_cli.writers import write_toml_atomic

    write_toml_atomic(out / "quality.toml", {"quality": q})
    return tomli_w.dumps({"quality": q}) + f"\nwrote {out}/packing.h5, packing.vtu, " \
        "size_histogram.csv, quality.toml"


def plot_job(run_dir: str) -> list[str]:
    if (Path(run_dir) / "calibration.toml").is_file():
        from sdec_cli.calibrate import plot_calibration

        return plot_calibration(Path(run_dir))
    from sdec_cli.plot import plot_run

    return plot_run(Path(run_dir))
