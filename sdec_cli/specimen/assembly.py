"""The specimen of a deck, built: its packing (generated, cached or read) and the Simulation.

Shared by every command that needs a built specimen (``run``, ``check``, ``calibrate``).  The
packing cache is keyed by a hash of the specimen section, the seed and the packing algorithm,
so it is never stale.  No output folders here.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from sdec_cli._jit import cache_base
from sdec_cli.deck import Deck, check_built, section_dict
from sdec_cli.errors import DeckError, Problem, SdecError

PACKING_ALGORITHM = "fcc-forcebiased-fire-2-h5v2"  # part of the cache key: bump when specimen/
# or the packing file layout changes (h5v2: packing.h5 carries its checksum)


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
    from sdec_cli.specimen import files, growth
    from sdec_cli.io.writers import atomic_path

    gamma = deck.material.interaction_range
    if deck.specimen.packing_file:
        packing = files.read_packing_h5(deck.specimen.packing_file)
        _check_packing_geometry(deck, packing)
        return packing, "file"
    path = cache_dir() / f"{packing_key(deck)}.h5"
    if path.is_file():
        try:
            cached = files.read_packing_h5(path)
            _check_packing_geometry(deck, cached)
            return cached, "cache"
        except SdecError:
            pass  # unreadable, corrupt or foreign cache entry: rebuild it
    t0 = time.perf_counter()
    if log:
        log(f"packing {deck.specimen.elements or 'the'} elements (seed {deck.run.seed}; "
            "cached afterwards)...")
    packing = growth.build_packing(deck.specimen, deck.run.seed, gamma=gamma)
    if log:
        log(f"packing built in {time.perf_counter() - t0:.2f} s")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            files.write_packing_h5(tmp, packing)
    except (OSError, RuntimeError):
        pass  # a cache that cannot be written (read-only, full, not a folder) is not an error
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
    outside = _outside_specimen(deck, packing)
    if outside:
        raise DeckError(Problem("specimen.packing_file", f"{deck.specimen.packing_file}: "
                                f"{outside}; expected the specimen elements inside the "
                                "specimen and radii of its size"))


def _outside_specimen(deck: Deck, packing) -> str:
    """What in a packing's geometry cannot be of the deck's specimen ("" if nothing)."""
    s = deck.specimen
    p, r = packing.pos, packing.radius
    if not (np.isfinite(p).all() and np.isfinite(r).all() and (r > 0).all()):
        return "positions and radii must be finite, radii > 0"
    size = min(v for v in (s.diameter if s.shape == "cylinder" else None, s.width, s.depth,
                           s.height) if v is not None)
    lo, hi = float(r.min()), float(r.max())
    if lo < 1e-3 * s.radius_min or hi >= size / 2:
        return (f"radii {lo:g}..{hi:g} m, the deck's size law spans {s.radius_min:g}.."
                f"{s.radius_max:g} m")
    spec = packing.group == 0
    if not spec.any():
        return "no specimen element (group 0)"
    q = p[spec]
    tol = 1e-9 * size
    z_ok = (q[:, 2] >= -tol) & (q[:, 2] <= s.height + tol)
    if s.shape == "cylinder":
        xy_ok = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]) <= s.diameter / 2 + tol
    else:
        xy_ok = (np.abs(q[:, 0]) <= s.width / 2 + tol) & (np.abs(q[:, 1]) <= s.depth / 2 + tol)
    n_out = int((~(z_ok & xy_ok)).sum())
    if n_out:
        return f"{n_out} specimen element centre(s) lie outside the specimen"
    return ""


def _interior_mask(deck: Deck, packing) -> np.ndarray:
    """Elements farther than two largest radii from every face (for 'links inside')."""
    s = deck.specimen
    p, r = packing.pos, packing.radius
    margin = 2.0 * float(r.max())
    inside = (p[:, 2] > margin) & (p[:, 2] < s.height - margin)
    if s.shape == "cylinder":
        inside &= np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1]) < s.diameter / 2 - margin
    else:
        inside &= (np.abs(p[:, 0]) < s.width / 2 - margin) & (np.abs(p[:, 1]) < s.depth / 2 - margin)
    return inside


def build_simulation(deck: Deck, log=None):
    from sdec_cli.specimen.geometry import specimen_volume
    from sdec_cli.simulation import build

    from sdec_cli.programmes import prepare_packing

    packing, origin = get_packing(deck, log)
    interior = _interior_mask(deck, packing)
    tested = prepare_packing(deck, packing)  # after the cache and its checks: data only
    _check_platens(deck, tested)
    if tested is not packing:  # the specimen elements kept first and in order; new platens
        n_spec = int(np.sum(packing.group == 0))
        if int(np.sum(tested.group == 0)) != n_spec:  # some removed, the others left in place
            interior = _interior_mask(deck, tested) & (tested.group == 0)
        else:
            interior = np.concatenate([interior[:n_spec],
                                       np.zeros(len(tested.radius) - n_spec, bool)])
    sim = build(deck, tested, specimen_volume(deck.specimen), interior)
    check_built(deck, sim.dt, sim.dt_crit)  # the numbers that need the time step
    return tested, origin, sim


def _check_platens(deck: Deck, packing) -> None:
    """A programme loads the specimen through its bottom and top platens (groups 1, 2), or
    the ones its ``platens`` names."""
    from sdec_cli.programmes import programme_class
    from sdec_cli.state import BOTTOM, TOP

    cls = programme_class(deck.loading.programme, strict=False)
    wanted = cls.platens if cls is not None else ("bottom", "top")
    missing = [name for g, name in ((BOTTOM, "bottom"), (TOP, "top"))
               if name in wanted and not np.any(packing.group == g)]
    if missing:
        where = deck.specimen.packing_file or "the packing"
        raise DeckError(Problem("specimen.packing_file", f"{where}: no platen element in the "
                                f"{' and '.join(missing)} platen (group 1 bottom, 2 top); the "
                                f"{deck.loading.programme} programme loads the specimen "
                                f"through the {' and '.join(wanted)} platen"
                                f"{'s' if len(wanted) > 1 else ''}: expected a packing written "
                                "by `sdec pack`"))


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
