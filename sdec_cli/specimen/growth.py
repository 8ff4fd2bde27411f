"""Building a packing: the radii drawn from the size law and scaled to the compacity, the
perturbed FCC lattice, the force-biased geometric growth (its schedule below, measured in
docs/packing.md; the sweeps are the kernels of ``grow.py``), the platens, the quality report.
Must not import click or the deck module.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli.kernels import grow
from sdec_cli import portable
from sdec_cli.errors import PackingError, Problem
from sdec_cli.kernels.neighbours import RowBuilder, morton_order
from sdec_cli.specimen.geometry import (MAX_ELEMENTS, MAX_REACHABLE, Packing, check_sizes,
                                        container, dimension_text, draw_radii,
                                        mean_element_volume, min_dimension, specimen_dict,
                                        specimen_volume, spec_value)
from sdec_cli.specimen.lattice import clamp_inside, fcc_lattice, platen_layer
from sdec_cli.specimen.quality import packing_quality, radius_histogram
from sdec_cli.state import BOTTOM, SPECIMEN, TOP

# --- growth schedule (see docs/packing.md for the measurements behind these numbers) -------
INITIAL_NOMINAL = 0.85  # nominal solid fraction of the outer spheres at the first sweep
F_FLOOR = 1.0 + 2e-3  # the outer factor contracts to this, just above the target radii
F_DONE = np.inf  # the growth may end once the outer factor is below this (inf: at once)
CONTRACTION = 0.002  # per sweep, the outer factor closes this share of its gap to F_FLOOR
PERTURBATION = 0.5  # lattice sites moved by up to this share of the lattice spacing (per axis)
MAX_STEP = 0.05  # longest move of a sphere in one sweep, in its radii
SKIN = 0.6  # Verlet skin of the growth, in mean radii
CHUNK = 400  # sweeps between two progress checks
JAM_PUSH = 1e-9  # jammed: the outer factor at its floor and the rms push below this [mean radii]
MAX_SWEEPS = 40000
STALL_SWEEPS = 3000  # the growth stalls when f_in gains less than STALL_GAIN in this many sweeps
STALL_GAIN = 1e-4


def _element_count(spec) -> int:
    n = int(spec_value(spec, "elements", 0) or 0)
    if n > 0:
        return n
    vol = specimen_volume(spec)
    n = int(round(float(spec.compacity) * vol / mean_element_volume(spec.size_law, spec.radius_min, spec.radius_max)))
    if n < 1:
        raise PackingError(Problem(
            "specimen.radius_max",
            f"radii {spec.radius_min}..{spec.radius_max} m at specimen.compacity = {spec.compacity} give "
            f"no element in the specimen ({dimension_text(spec)}); expected smaller radii"))
    return n


def _grow(pos, radius, code, hx, hy, height, compacity, log=None):
    """Force-biased growth of the target radii from the perturbed lattice; positions in place.
    Returns (done, sweeps, f_in)."""
    rmean = float(radius.mean())
    skin = SKIN * rmean
    f_out = max(portable.cbrt_(INITIAL_NOMINAL / compacity), F_FLOOR)
    f_done = F_DONE
    vel = np.zeros_like(pos)
    rows = RowBuilder()
    fire = np.array([grow.FIRE_DT_START, grow.FIRE_ALPHA_START, 0.0])
    sweeps = 0
    f_in = 0.0
    best, best_at = -np.inf, 0
    while True:
        start, stop, idx = rows.build(pos, radius, f_out, skin)
        ref = pos.copy()
        status = grow.STATUS_BUDGET
        while status == grow.STATUS_BUDGET:
            budget = min(CHUNK, MAX_SWEEPS - sweeps)
            status, done, f_out, f_in = grow.relax(
                pos, vel, fire, radius, ref, start, stop, idx, code, hx, hy, height,
                f_out, F_FLOOR, f_done, CONTRACTION, skin, budget, JAM_PUSH * rmean, MAX_STEP)
            sweeps += int(done)
            if log is not None:
                log(f"sweeps {sweeps}: status {status} f_in {f_in:.6f} f_out {f_out:.6f}")
            if status == grow.STATUS_DONE:
                return True, sweeps, f_in
            if status == grow.STATUS_JAMMED or sweeps >= MAX_SWEEPS:
                return False, sweeps, f_in
            # Stalled: the outer factor at its floor and the worst overlap no longer shrinking.
            if f_out <= F_FLOOR:
                if f_in > best + STALL_GAIN:
                    best, best_at = f_in, sweeps
                elif sweeps - best_at > STALL_SWEEPS:
                    return False, sweeps, f_in


def build_packing(spec, seed: int, gamma: float = 1.4, log=None) -> Packing:
    """Pack the specimen described by ``spec`` with the random stream of ``seed``.

    Raises PackingError (naming the deck key) for an impossible specimen.  ``gamma`` is only
    used for the coordination number in the quality report."""
    code, hx, hy, height = container(spec)
    check_sizes(spec)
    seed = int(seed)
    if float(spec.compacity) > MAX_REACHABLE:
        raise PackingError(Problem(
            "specimen.compacity",
            f"{spec.compacity} is out of reach of a random packing (the geometric growth reaches "
            f"about 0.61 for radii 1:2 in the 2000-element cylinder, 0.66 for the fuller law 1:5); "
            f"expected at most {MAX_REACHABLE}"))
    law = spec.size_law
    rmin, rmax = float(spec.radius_min), float(spec.radius_max)
    compacity = float(spec.compacity)
    vol = specimen_volume(spec)
    n = _element_count(spec)
    if n > MAX_ELEMENTS:
        raise PackingError(Problem(
            "specimen.elements",
            f"{n} elements asked (or implied by the radii and compacity); expected at most {MAX_ELEMENTS}"))
    rng = np.random.Generator(np.random.PCG64(seed))

    # Radii: the law's draw times a common factor that gives the target compacity exactly.
    drawn = draw_radii(law, rmin, rmax, n, rng)
    scale = portable.cbrt_(compacity * vol / float(np.sum(4.0 / 3.0 * math.pi * portable.cube(drawn))))
    radius = drawn * scale
    dmin = min_dimension(code, hx, hy, height)
    if 2.0 * float(radius.max()) >= dmin:
        key = "specimen.elements" if int(spec_value(spec, "elements", 0) or 0) > 0 else "specimen.radius_max"
        raise PackingError(Problem(
            key,
            f"{n} elements at specimen.compacity = {compacity} need radii up to {radius.max():.4g} m "
            f"(common factor {scale:.4g} on {rmin}..{rmax} m), larger than the container "
            f"({dimension_text(spec)}); expected 2 x radius < {dmin} m"))

    with grow.threads_for(n):
        return _build(spec, seed, gamma, log, code, hx, hy, height, n, radius, scale, rng)


def _build(spec, seed, gamma, log, code, hx, hy, height, n, radius, scale, rng):
    law = spec.size_law
    rmin, rmax = float(spec.radius_min), float(spec.radius_max)
    compacity = float(spec.compacity)
    # Identical spheres on an FCC lattice, then disorder: radii shuffled onto the sites,
    # positions perturbed, then the geometric growth.
    a, sites = fcc_lattice(code, hx, hy, height, n)
    if len(sites) < n:
        raise PackingError(Problem("specimen.elements", f"{n} elements do not fit on a lattice in {dimension_text(spec)}"))
    if len(sites) > n:
        keep = np.sort(rng.choice(len(sites), size=n, replace=False))
        sites = sites[keep]
    pos = sites + rng.uniform(-PERTURBATION * a, PERTURBATION * a, size=sites.shape)
    clamp_inside(pos, radius, code, hx, hy, height)
    # Space-filling order before the growth: neighbours close in memory (3x faster lists).
    order = morton_order(pos)
    pos = np.ascontiguousarray(pos[order])
    radius = np.ascontiguousarray(radius[order])

    ok, sweeps, f_in = _grow(pos, radius, code, hx, hy, height, compacity, log)
    if not ok:
        reach = compacity * portable.pow_(min(f_in, 1.0), 3.0)
        raise PackingError(Problem(
            "specimen.compacity",
            f"{compacity} is out of reach for the {law} law with radii {rmin}..{rmax} m in "
            f"{dimension_text(spec)}: the geometric growth stalled after {sweeps} sweeps with the "
            f"radii fitting up to a compacity of {reach:.4f}; expected a lower compacity"))

    order = morton_order(pos)
    pos = pos[order]
    radius = radius[order]

    # Platens: one hexagonal layer each, of the specimen's mean radius, tangent to the faces.
    rp = float(radius.mean())
    layer = platen_layer(code, hx, hy, rp)
    m = len(layer)
    bottom = np.column_stack([layer, np.full(m, -rp)])
    top = np.column_stack([layer, np.full(m, height + rp)])
    all_pos = np.ascontiguousarray(np.concatenate([pos, bottom, top]))
    all_rad = np.concatenate([radius, np.full(2 * m, rp)])
    group = np.concatenate([
        np.full(n, SPECIMEN, np.int8), np.full(m, BOTTOM, np.int8), np.full(m, TOP, np.int8)])

    quality = packing_quality(all_pos, all_rad, group, spec, gamma)
    quality.update({
        "radius_scale": float(scale),
        "lattice_spacing_m": float(a),
        "growth_sweeps": int(sweeps),
        "growth_inner_factor": float(f_in),
    })
    packing = Packing(
        pos=all_pos, radius=all_rad, group=group, seed=seed, specimen=specimen_dict(spec),
        quality=quality, histogram=radius_histogram(radius))
    return packing
