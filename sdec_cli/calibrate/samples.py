"""One calibration sample: a pure function of (resolved deck dict, seed).

:func:`run_sample` runs the sample's deck in memory (:func:`sdec_cli.commands.runner.simulate`) and
returns the plain numbers the identification needs; :func:`affine_sample` only builds the
packing and its links for the affine estimate.  Both may run in this process or on a Dask
worker, which reaches them through :func:`call` by name; :class:`SampleRunner` hands them to an
executor of :mod:`sdec_cli.commands.executors` (shared with ``sdec batch``).
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import replace

import numpy as np

from sdec_cli.deck import Deck, parse_deck
from sdec_cli.specimen.links import paper_kappa

# strengths "set to very high values, so the material remains elastic" (paper)
ELASTIC_STRENGTH = 1e15
FOLLOWED_TO = 0.05  # a tension sample counts when followed down to 5 % of its peak


def _deck_of(resolved: dict, seed: int) -> Deck:
    raw = copy.deepcopy(resolved)
    raw.setdefault("run", {})["seed"] = int(seed)
    return parse_deck(raw, "<calibration sample>")


def run_sample(resolved: dict, seed: int) -> dict:
    """Run one sample in memory and return what the calibration needs (plain floats)."""
    from sdec_cli.specimen.geometry import specimen_section, specimen_volume
    from sdec_cli.commands.runner import simulate

    deck = _deck_of(resolved, seed)
    t0 = time.perf_counter()
    s = simulate(deck)
    res = s["result"]
    rows = s["history"]
    last = rows[-1] if rows else {}
    peak_row = int(np.argmax([abs(r["axial_stress_Pa"]) for r in rows])) if rows else 0
    return {
        "seed": int(seed),
        "programme": deck.loading.programme,
        "elastic": deck.material.tensile_strength >= ELASTIC_STRENGTH,
        "young_modulus_Pa": float(res.get("young_modulus_Pa", math.nan)),
        "poisson_ratio": float(res.get("poisson_ratio", math.nan)),
        "peak_stress_Pa": float(res.get("peak_stress_Pa", math.nan)),
        "strain_at_peak": float(res.get("strain_at_peak", math.nan)),
        "peak_passed": bool(rows) and peak_row < len(rows) - 1,
        "fracture_energy_J_per_m2": float(res.get("fracture_energy_J_per_m2", math.nan)),
        "crack_fracture_energy_J_per_m2": float(res.get("crack_fracture_energy_J_per_m2",
                                                        math.nan)),
        "peak_strain_over_elastic": float(res.get("peak_strain_over_elastic", math.nan)),
        # followed: the gauge monotone and K/U < 1 % from the peak down to 5 % of it (a drop
        # through zero or a dynamic one is not: programmes/measures.py)
        "followed_to_5_percent": bool(res.get("followed", False)) and float(
            res.get("followed_down_to_over_peak", 1.0)) <= FOLLOWED_TO,
        "followed_down_to_over_peak": float(res.get("followed_down_to_over_peak", math.nan)),
        "not_followed_reason": str(res.get("not_followed_reason", "")),
        "post_peak_class": str(res.get("post_peak_class", "")),
        "young_modulus_elastic_Pa": float(res.get("young_modulus_elastic_Pa", math.nan)),
        "poisson_ratio_elastic": float(res.get("poisson_ratio_elastic", math.nan)),
        "work_of_fracture_J_per_m2": float(res.get("work_of_fracture_J_per_m2", math.nan)),
        "no_dynamic_drop": bool(res.get("no_dynamic_drop", False)),
        "kinetic_after_peak_over_elastic_at_peak": float(
            res.get("kinetic_after_peak_over_elastic_at_peak", math.nan)),
        "post_peak": str(res.get("post_peak", "")),
        "stop_reason": str(res.get("stop_reason", "")),
        "fit_points": int(res.get("fit_points", 0)),
        "final_strain": abs(float(last.get("axial_strain", math.nan))),
        "final_elastic_J": float(last.get("elastic_J", math.nan)),
        "section_m2": specimen_section(deck.specimen),
        "volume_m3": specimen_volume(deck.specimen),
        "energy_factor": deck.material.energy_factor,
        "interaction_surface_sum_m2": float(s["links"]["interaction_surface_sum_m2"]),
        "links_per_element": float(s["links"]["links_per_element"]),
        "xi": float(s["links"]["xi_ks_over_kn"]),
        "voigt_young_modulus_Pa": float(s["elastic_estimate"]["voigt_young_modulus_Pa"]),
        "voigt_poisson_ratio": float(s["elastic_estimate"]["voigt_poisson_ratio"]),
        "steps": int(s["run"]["steps"]),
        "kernel_ready_s": float(s["run"]["compile_wall_time_s"]),
        "wall_s": time.perf_counter() - t0,
        "host": _host(),
    }


def affine_sample(resolved: dict, seed: int) -> dict:
    """The affine estimate on one packing, without a run: the xi whose Voigt Poisson ratio is
    the deck's, and the energy factor that makes the Voigt modulus of the paper law at that xi
    the deck's E.  Also builds (and caches) the packing for the runs that follow."""
    from sdec_cli.specimen import assembly
    from sdec_cli.specimen.links import build_links
    from sdec_cli.specimen.geometry import specimen_volume

    deck = _deck_of(resolved, seed)
    t0 = time.perf_counter()
    packing, origin = assembly.get_packing(deck)
    m = deck.material
    out = {"seed": int(seed), "packing": origin, "host": _host()}
    volume = specimen_volume(deck.specimen)
    if m.poisson_ratio < 0.25:
        aff = replace(m, stiffness_law="affine", stiffness_ratio=0.0)
        _, law, rep = build_links(packing.pos, packing.radius, packing.group, aff, volume)
        xi = float(law.xi)
        kappa_paper = paper_kappa(m.young_modulus, xi)
        # the affine kappa makes E_V = E with the deck's e; the paper kappa at the same xi gives
        # E_V = E kappa_paper / kappa_affine, so e_affine = e kappa_affine / kappa_paper
        out.update(xi_affine=xi, energy_factor_affine=m.energy_factor * law.kappa / kappa_paper,
                   voigt_poisson_ratio=float(rep.voigt_poisson_ratio))
    else:  # the affine law reaches at most 0.25: no inversion, the isotropic limit
        out.update(xi_affine=math.nan, energy_factor_affine=math.nan,
                   voigt_poisson_ratio=math.nan)
    _, law0, rep0 = build_links(packing.pos, packing.radius, packing.group, m, volume)
    out.update(xi_deck=float(law0.xi), voigt_young_modulus_Pa=float(rep0.voigt_young_modulus),
               voigt_poisson_ratio_deck=float(rep0.voigt_poisson_ratio),
               interaction_surface_sum_m2=float(rep0.interaction_surface_sum),
               links_per_element=float(rep0.links_per_element),
               elements=int(np.sum(packing.group == 0)), wall_s=time.perf_counter() - t0)
    return out


def _host() -> str:
    import socket

    return f"{socket.gethostname()}:{os.getpid()}"


def call(name: str, resolved: dict, seed: int) -> dict:
    """Trampoline: the sample function of this module looked up by name when the task runs
    (so a worker imports this module, and a test may replace the function here)."""
    return globals()[name](resolved, seed)



class SampleRunner:
    """The samples on an executor of :mod:`sdec_cli.commands.executors`, as the procedure asks for
    them: ``run(fn, tasks, done, failed)`` with ``tasks`` a list of (seed, resolved deck dict),
    ``done(index, seed, result)`` and ``failed(index, seed, attempt, exc)``, which raises to
    stop; a failed sample is submitted once more."""

    def __init__(self, executor):
        self.executor = executor
        self.description = executor.description

    def run(self, fn: str, tasks: list[tuple[int, dict]], done, failed) -> None:
        def retry(index: int, attempt: int, exc: BaseException) -> bool:
            failed(index, tasks[index][0], attempt, exc)
            return attempt < 2

        self.executor.map(call, [(f"{fn}-seed{seed}", (fn, resolved, seed))
                                 for seed, resolved in tasks],
                          lambda index, result: done(index, tasks[index][0], result), retry)

    def close(self) -> None:
        self.executor.close()
