"""The specimen's packing: FCC lattice, size law, geometric growth, quality, files.

Owns: turning the deck's specimen parameters and a seed into element positions, radii and
groups (0 specimen, 1 bottom platen, 2 top platen); measuring the packing's quality; reading
and writing a packing (HDF5, no pickle), a VTU view (meshio) and the radius histogram (CSV).
Plain Python over numpy; the compiled loops are in ``grow.py`` and ``neighbours.py``.
Must not import click or the deck module: ``spec`` is any object with the attributes
``shape, diameter, width, depth, height, radius_min, radius_max, size_law, elements,
compacity`` (see ``docs/packing.md``).

Coordinates: the specimen occupies z in [0, height]; a cylinder's axis is the z axis, a box
spans x in [-width/2, width/2] and y in [-depth/2, depth/2].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdec_cli import grow, portable, portable_kernels
from sdec_cli.errors import DeckError, PackingError, Problem
from sdec_cli.neighbours import RowBuilder, find_pairs, morton_order
from sdec_cli.state import BOTTOM, SPECIMEN, TOP


FORMAT_NAME = "sdec-packing"
FORMAT_VERSION = 2  # 2: the file carries a sha256 of its content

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

# --- quality measures --------------------------------------------------------------------
CONTACT_TOLERANCE = 1e-2  # a contact: D <= (1 + tol)(R_a + R_b)
Q6_TOLERANCE = 0.2  # a bond for Q6: D <= (1 + tol)(R_a + R_b)
HISTOGRAM_BINS = 20
INTERIOR_GAUSS = 32  # Gauss-Legendre points per axis for a sphere cut by the interior region

MAX_ELEMENTS = 20_000_000
MAX_COMPACITY = 0.74
MAX_REACHABLE = 0.70  # above this no size law here packs randomly (measured, docs/packing.md)

SIZE_LAWS = ("uniform", "fuller")
SHAPES = ("cylinder", "box")
SPEC_KEYS = (
    "shape", "diameter", "width", "depth", "height",
    "radius_min", "radius_max", "size_law", "elements", "compacity",
)


@dataclass(frozen=True)
class Packing:
    """A packed specimen with its platens.  Specimen elements first (Morton order), then the
    bottom platen, then the top platen."""

    pos: np.ndarray  # (n, 3) float64 [m]
    radius: np.ndarray  # (n,) float64 [m]
    group: np.ndarray  # (n,) int8: 0 specimen, 1 bottom platen, 2 top platen
    seed: int
    specimen: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    histogram: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


# ----------------------------------------------------------------------------------------
# Specimen geometry and validation
# ----------------------------------------------------------------------------------------


def _get(spec, name, default=None):
    return getattr(spec, name, default)


def _positive(value) -> bool:
    try:
        return value is not None and math.isfinite(float(value)) and float(value) > 0.0
    except (TypeError, ValueError):
        return False


def _geometry(spec):
    """(shape code, half_x, half_y, height) of the container; raises on a malformed shape."""
    problems = []
    shape = _get(spec, "shape")
    if shape not in SHAPES:
        problems.append(Problem("specimen.shape", f"got {shape!r}; expected one of {', '.join(SHAPES)}"))
    height = _get(spec, "height")
    if not _positive(height):
        problems.append(Problem("specimen.height", f"got {height!r}; expected a length > 0 [m]"))
    if shape == "cylinder":
        d = _get(spec, "diameter")
        if not _positive(d):
            problems.append(Problem("specimen.diameter", f"got {d!r}; expected a length > 0 [m] for a cylinder"))
    elif shape == "box":
        for key in ("width", "depth"):
            v = _get(spec, key)
            if not _positive(v):
                problems.append(Problem(f"specimen.{key}", f"got {v!r}; expected a length > 0 [m] for a box"))
    if problems:
        raise PackingError(problems)
    if shape == "cylinder":
        r = 0.5 * float(spec.diameter)
        return grow.SHAPE_CYLINDER, r, r, float(height)
    return grow.SHAPE_BOX, 0.5 * float(spec.width), 0.5 * float(spec.depth), float(height)


def specimen_volume(spec) -> float:
    """Nominal volume of the specimen [m^3]."""
    return specimen_section(spec) * float(_geometry(spec)[3])


def specimen_section(spec) -> float:
    """Nominal cross-section normal to z [m^2]."""
    code, hx, hy, _ = _geometry(spec)
    if code == grow.SHAPE_CYLINDER:
        return math.pi * hx * hx
    return 4.0 * hx * hy


def _min_dimension(code, hx, hy, height) -> float:
    return min(2.0 * hx, 2.0 * hy, height)


def _dimension_text(spec) -> str:
    if spec.shape == "cylinder":
        return f"specimen.diameter = {spec.diameter} m, specimen.height = {spec.height} m"
    return f"specimen.width = {spec.width} m, specimen.depth = {spec.depth} m, specimen.height = {spec.height} m"


def _check_sizes(spec):
    problems = []
    rmin, rmax = _get(spec, "radius_min"), _get(spec, "radius_max")
    if not _positive(rmin):
        problems.append(Problem("specimen.radius_min", f"got {rmin!r}; expected a radius > 0 [m]"))
    if not _positive(rmax):
        problems.append(Problem("specimen.radius_max", f"got {rmax!r}; expected a radius > 0 [m]"))
    if _positive(rmin) and _positive(rmax) and float(rmin) > float(rmax):
        problems.append(Problem(
            "specimen.radius_min",
            f"{rmin} m is larger than specimen.radius_max = {rmax} m; expected radius_min <= radius_max"))
    law = _get(spec, "size_law")
    if law not in SIZE_LAWS:
        problems.append(Problem("specimen.size_law", f"got {law!r}; expected one of {', '.join(SIZE_LAWS)}"))
    phi = _get(spec, "compacity")
    try:
        ok = phi is not None and math.isfinite(float(phi)) and 0.0 < float(phi) <= MAX_COMPACITY
    except (TypeError, ValueError):
        ok = False
    if not ok:
        problems.append(Problem(
            "specimen.compacity",
            f"got {phi!r}; expected a solid fraction in (0, {MAX_COMPACITY}] (FCC is 0.7405)"))
    if not problems:
        # compared without dividing: a radius of 1e-300 m has a volume of 0 in floating point
        vol = specimen_volume(spec) * float(phi)
        if vol > MAX_ELEMENTS * 4.0 / 3.0 * math.pi * float(rmax) * float(rmax) * float(rmax):
            problems.append(Problem(
                "specimen.radius_max", f"{rmax:g} m is too small for the specimen "
                f"({_dimension_text(spec)}): it would take more than {MAX_ELEMENTS} elements; "
                "expected larger radii"))
    n = _get(spec, "elements", 0)
    if n is None:
        n = 0
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        problems.append(Problem("specimen.elements", f"got {n!r}; expected an integer >= 0 (0: from the sizes)"))
    if problems:
        raise PackingError(problems)


# ----------------------------------------------------------------------------------------
# Size laws
# ----------------------------------------------------------------------------------------


def _inverse_cdf(law, rmin, rmax, u):
    """Radii at number quantiles u (number-weighted laws, see docs/packing.md)."""
    if rmax <= rmin:
        return np.full_like(u, rmin)
    if law == "uniform":
        return rmin + u * (rmax - rmin)
    # fuller: volume passing ~ sqrt(r) -> volume density ~ r^-1/2 -> number density ~ r^-7/2.
    t = rmin / rmax
    a = portable.pow_(t, -2.5)
    return rmax * portable_kernels.power(a - u * (a - 1.0), -0.4)


def mean_element_volume(law, rmin, rmax) -> float:
    """E[4/3 pi r^3] over the number distribution of the law [m^3]."""
    rmin, rmax = float(rmin), float(rmax)
    if rmax <= rmin:
        m3 = rmin * rmin * rmin
    elif law == "uniform":
        m3 = (portable.pow_(rmax, 4.0) - portable.pow_(rmin, 4.0)) / (4.0 * (rmax - rmin))
    else:
        t = rmin / rmax
        m3 = rmax * rmax * rmax * 5.0 * (1.0 - math.sqrt(t)) / (portable.pow_(t, -2.5) - 1.0)
    return 4.0 / 3.0 * math.pi * m3


def _draw_radii(law, rmin, rmax, n, rng):
    """Stratified draw: one radius per number quantile stratum ((k + U_k) / n), shuffled.
    The sample then follows the law closely, so the common factor stays near 1."""
    u = (np.arange(n) + rng.random(n)) / n
    return _inverse_cdf(law, rmin, rmax, u[rng.permutation(n)])


# ----------------------------------------------------------------------------------------
# Lattice and platens
# ----------------------------------------------------------------------------------------

_FCC_BASIS = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])


def _fcc_axes(code, hx, hy, height, a):
    """Per FCC basis vector: the x, y and z coordinates of the sites (cubic cell edge a)
    whose sphere of radius a / (2 sqrt 2) lies inside the box around the container, and the
    limit of x^2 + y^2 for a cylinder (None for a box)."""
    r = a / (2.0 * math.sqrt(2.0))
    nx = int(math.ceil(hx / a)) + 1
    ny = int(math.ceil(hy / a)) + 1
    nz = int(math.ceil(0.5 * height / a)) + 1
    ix = np.arange(-nx, nx + 1, dtype=np.float64)
    iy = np.arange(-ny, ny + 1, dtype=np.float64)
    iz = np.arange(-nz, nz + 1, dtype=np.float64)
    lim = (hx - r) * (hx - r) if code == grow.SHAPE_CYLINDER else None
    for b in _FCC_BASIS:
        x = (ix + b[0]) * a
        y = (iy + b[1]) * a
        z = (iz + b[2]) * a + 0.5 * height
        x = x[np.abs(x) <= hx - r]
        y = y[np.abs(y) <= hy - r]
        z = z[(z >= r) & (z <= height - r)]
        if x.size == 0 or y.size == 0 or z.size == 0:
            continue
        yield x, y, z, lim


def _fcc_count(code, hx, hy, height, a) -> int:
    """len(_fcc_sites(...)) without making the sites: a layer's (x, y) count times the layers."""
    total = 0
    for x, y, z, lim in _fcc_axes(code, hx, hy, height, a):
        if lim is None:
            total += x.size * y.size * z.size
        else:
            gy, gx = np.meshgrid(y, x, indexing="ij")
            total += int(np.count_nonzero(gx * gx + gy * gy <= lim)) * z.size
    return total


def _fcc_sites(code, hx, hy, height, a):
    """FCC sites (cubic cell edge a) whose sphere of radius a / (2 sqrt 2) lies inside."""
    out = []
    for x, y, z, lim in _fcc_axes(code, hx, hy, height, a):
        gz, gy, gx = np.meshgrid(z, y, x, indexing="ij")
        p = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
        if lim is not None:
            p = p[p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1] <= lim]
        out.append(p)
    if not out:
        return np.zeros((0, 3))
    p = np.concatenate(out)
    # A fixed order (z, y, x) independent of the basis loop.
    return p[np.lexsort((p[:, 0], p[:, 1], p[:, 2]))]


def _fcc_lattice(code, hx, hy, height, n):
    """The largest FCC spacing holding at least n sites, and those sites."""
    vol = (math.pi * hx * hx if code == grow.SHAPE_CYLINDER else 4.0 * hx * hy) * height
    a_ok = portable.cbrt_(4.0 * vol / n)
    for _ in range(200):
        if _fcc_count(code, hx, hy, height, a_ok) >= n:
            break
        a_ok *= 0.97
    else:  # pragma: no cover - a container that holds nothing
        return a_ok, np.zeros((0, 3))
    a_bad = a_ok / 0.97
    while _fcc_count(code, hx, hy, height, a_bad) >= n:
        a_ok, a_bad = a_bad, a_bad / 0.97
    for _ in range(40):
        mid = 0.5 * (a_ok + a_bad)
        if _fcc_count(code, hx, hy, height, mid) >= n:
            a_ok = mid
        else:
            a_bad = mid
        if a_bad - a_ok < 1e-9 * a_ok:
            break
    return a_ok, _fcc_sites(code, hx, hy, height, a_ok)


def _platen_layer(code, hx, hy, r):
    """One hexagonal layer of touching spheres of radius r, centres covering the end face."""
    dx = 2.0 * r
    dy = math.sqrt(3.0) * r
    ny = int(math.ceil(hy / dy)) + 1
    nx = int(math.ceil(hx / dx)) + 2
    pts = []
    for j in range(-ny, ny + 1):
        y = j * dy
        shift = 0.5 * dx if j % 2 else 0.0
        x = np.arange(-nx, nx + 1) * dx + shift
        if code == grow.SHAPE_CYLINDER:
            x = x[x * x + y * y <= hx * hx * (1.0 + 1e-12)]
        else:
            if abs(y) > hy * (1.0 + 1e-12):
                continue
            x = x[np.abs(x) <= hx * (1.0 + 1e-12)]
        pts.append(np.stack([x, np.full_like(x, y)], axis=1))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def platen_strip(half_x, half_y, r):
    """(m, 2) centres of a hexagonal layer of touching spheres of radius r covering the
    rectangle |x| <= half_x, |y| <= half_y (a loading strip, programmes/brazilian.py)."""
    return _platen_layer(grow.SHAPE_BOX, half_x, half_y, r)


# ----------------------------------------------------------------------------------------
# Building
# ----------------------------------------------------------------------------------------


def _specimen_dict(spec) -> dict:
    out = {}
    for k in SPEC_KEYS:
        v = _get(spec, k)
        if v is None:
            continue
        if isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = float(v)
        out[k] = v
    return out


def _element_count(spec) -> int:
    n = int(_get(spec, "elements", 0) or 0)
    if n > 0:
        return n
    vol = specimen_volume(spec)
    n = int(round(float(spec.compacity) * vol / mean_element_volume(spec.size_law, spec.radius_min, spec.radius_max)))
    if n < 1:
        raise PackingError(Problem(
            "specimen.radius_max",
            f"radii {spec.radius_min}..{spec.radius_max} m at specimen.compacity = {spec.compacity} give "
            f"no element in the specimen ({_dimension_text(spec)}); expected smaller radii"))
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
    code, hx, hy, height = _geometry(spec)
    _check_sizes(spec)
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
    drawn = _draw_radii(law, rmin, rmax, n, rng)
    scale = portable.cbrt_(compacity * vol / float(np.sum(4.0 / 3.0 * math.pi * portable.cube(drawn))))
    radius = drawn * scale
    dmin = _min_dimension(code, hx, hy, height)
    if 2.0 * float(radius.max()) >= dmin:
        key = "specimen.elements" if int(_get(spec, "elements", 0) or 0) > 0 else "specimen.radius_max"
        raise PackingError(Problem(
            key,
            f"{n} elements at specimen.compacity = {compacity} need radii up to {radius.max():.4g} m "
            f"(common factor {scale:.4g} on {rmin}..{rmax} m), larger than the container "
            f"({_dimension_text(spec)}); expected 2 x radius < {dmin} m"))

    with grow.threads_for(n):
        return _build(spec, seed, gamma, log, code, hx, hy, height, n, radius, scale, rng)


def _build(spec, seed, gamma, log, code, hx, hy, height, n, radius, scale, rng):
    law = spec.size_law
    rmin, rmax = float(spec.radius_min), float(spec.radius_max)
    compacity = float(spec.compacity)
    # Identical spheres on an FCC lattice, then disorder: radii shuffled onto the sites,
    # positions perturbed, then the geometric growth.
    a, sites = _fcc_lattice(code, hx, hy, height, n)
    if len(sites) < n:
        raise PackingError(Problem("specimen.elements", f"{n} elements do not fit on a lattice in {_dimension_text(spec)}"))
    if len(sites) > n:
        keep = np.sort(rng.choice(len(sites), size=n, replace=False))
        sites = sites[keep]
    pos = sites + rng.uniform(-PERTURBATION * a, PERTURBATION * a, size=sites.shape)
    _clamp_inside(pos, radius, code, hx, hy, height)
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
            f"{_dimension_text(spec)}: the geometric growth stalled after {sweeps} sweeps with the "
            f"radii fitting up to a compacity of {reach:.4f}; expected a lower compacity"))

    order = morton_order(pos)
    pos = pos[order]
    radius = radius[order]

    # Platens: one hexagonal layer each, of the specimen's mean radius, tangent to the faces.
    rp = float(radius.mean())
    layer = _platen_layer(code, hx, hy, rp)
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
        pos=all_pos, radius=all_rad, group=group, seed=seed, specimen=_specimen_dict(spec),
        quality=quality, histogram=radius_histogram(radius))
    return packing


def _clamp_inside(pos, radius, code, hx, hy, height):
    """Put perturbed centres back inside the container (at least a tenth of a radius in)."""
    m = 0.1 * radius
    if code == grow.SHAPE_CYLINDER:
        rho = np.sqrt(pos[:, 0] * pos[:, 0] + pos[:, 1] * pos[:, 1])
        lim = hx - m
        out = rho > lim
        pos[out, 0] *= lim[out] / rho[out]
        pos[out, 1] *= lim[out] / rho[out]
    else:
        pos[:, 0] = np.clip(pos[:, 0], -hx + m, hx - m)
        pos[:, 1] = np.clip(pos[:, 1], -hy + m, hy - m)
    pos[:, 2] = np.clip(pos[:, 2], m, height - m)


# ----------------------------------------------------------------------------------------
# Quality
# ----------------------------------------------------------------------------------------


def radius_histogram(radius, bins: int = HISTOGRAM_BINS) -> np.ndarray:
    """(bins, 3): lower edge, upper edge [m], number of elements (equal-width bins)."""
    radius = np.asarray(radius, dtype=np.float64)
    if radius.size == 0:
        return np.zeros((0, 3))
    lo, hi = float(radius.min()), float(radius.max())
    if hi <= lo:
        return np.array([[lo, hi, float(radius.size)]])
    counts, edges = np.histogram(radius, bins=bins, range=(lo, hi))
    return np.column_stack([edges[:-1], edges[1:], counts.astype(np.float64)])


def _ylm_sums(n, l):
    """|sum_a Y_lm(n_a)|^2 summed over m = -l..l, for unit vectors n (k, 3)."""
    z = np.clip(n[:, 2], -1.0, 1.0)
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = portable_kernels.arctan2(n[:, 1], n[:, 0])
    total = 0.0
    plm = np.empty_like(z)
    for m in range(0, l + 1):
        # Associated Legendre P_l^m(z) by the standard upward recurrence (one parallel pass).
        grow.legendre(z, s, l, m, plm)
        norm = math.sqrt((2 * l + 1) / (4 * math.pi) * math.factorial(l - m) / math.factorial(l + m))
        re = float(np.sum(norm * plm * portable_kernels.cos(m * phi)))
        im = float(np.sum(norm * plm * portable_kernels.sin(m * phi)))
        total += (re * re + im * im) * (1.0 if m == 0 else 2.0)
    return total


def bond_order(normals, l: int = 6) -> float:
    """Global bond-orientational order Q_l of a set of bond directions (Steinhardt et al. 1983):
    Q_l = sqrt(4 pi / (2l + 1) sum_m |<Y_lm>|^2), the average over all bonds."""
    normals = np.asarray(normals, dtype=np.float64)
    k = len(normals)
    if k == 0:
        return 0.0
    return math.sqrt(4.0 * math.pi / (2 * l + 1) * _ylm_sums(normals, l)) / k


def _fabric_of(nrm):
    """Eigenvalues (descending) of the fabric tensor <n n> of the unit vectors ``nrm``."""
    if len(nrm) == 0:
        return float("nan"), float("nan"), float("nan")
    k = len(nrm)
    fabric = [[float(np.sum(nrm[:, a] * nrm[:, b])) / k for b in range(3)] for a in range(3)]
    ev = portable.eigvalsh(fabric)[::-1]
    return float(ev[0]), float(ev[1]), float(ev[2])


def _interior_box(code, hx, hy, height, layer):
    """Inner region: the container less ``layer`` from every wall and face; None if empty."""
    ix, iy, z0, z1 = hx - layer, hy - layer, layer, height - layer
    if ix <= 0 or iy <= 0 or z1 <= z0:
        return None
    return ix, iy, z0, z1


def packing_quality(pos, radius, group, spec, gamma: float) -> dict:
    """Quality of a packing: flat dict of python floats/ints (definitions in docs/packing.md)."""
    with grow.threads_for(len(radius)):
        return _quality(pos, radius, group, spec, gamma)


def _branches(pos, radius, pi, pj):
    """(branch vectors, lengths, lengths / radius sums) of the pairs (grow.pair_branches)."""
    br = np.empty((len(pi), 3))
    d = np.empty(len(pi))
    rel = np.empty(len(pi))
    grow.pair_branches(pos, radius, pi, pj, br, d, rel)
    return br, d, rel


def _overlaps(pos, radius, sel):
    """(overlaps R_a + R_b - D > 0, their pairs i, j) of every pair with at least one
    element of ``sel`` (the specimen; platens included)."""
    pi, pj = find_pairs(pos, radius, 1.0, 0.0)
    keep = sel[pi] | sel[pj]
    pi, pj = pi[keep], pj[keep]
    _, d, _ = _branches(pos, radius, pi, pj)
    ov = radius[pi] + radius[pj] - d
    hit = ov > 0.0
    return ov[hit], pi[hit], pj[hit]


def _quality(pos, radius, group, spec, gamma: float) -> dict:
    code, hx, hy, height = _geometry(spec)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    group = np.asarray(group)
    sel = group == SPECIMEN
    ps, rs = np.ascontiguousarray(pos[sel]), np.ascontiguousarray(radius[sel])
    n = int(sel.sum())
    q: dict = {"elements": n, "platen_elements": int((~sel).sum())}
    if n == 0:
        return q
    vol = specimen_volume(spec)
    vols = 4.0 / 3.0 * math.pi * portable.cube(rs)
    rmean = float(rs.mean())
    rmax = float(rs.max())
    q["compacity_global"] = float(vols.sum() / vol)

    layer = 2.0 * rmax
    region = _interior_box(code, hx, hy, height, layer)
    q["interior_layer_m"] = float(layer)
    if region is None:
        q["compacity_interior"] = float("nan")
    else:
        ix, iy, z0, z1 = region
        inside = grow.region_volume(ps, rs, code, ix, iy, z0, z1, INTERIOR_GAUSS)
        rvol = (math.pi * ix * ix if code == grow.SHAPE_CYLINDER else 4.0 * ix * iy) * (z1 - z0)
        q["compacity_interior"] = float(inside / rvol)

    ov = _overlaps(pos, radius, sel)[0]
    q["overlap_max_rel"] = float(ov.max() / rmean) if ov.size else 0.0
    q["overlap_mean_rel"] = float(ov.mean() / rmean) if ov.size else 0.0
    q["overlapping_pairs"] = int(ov.size)
    clear = np.array([grow.wall_clearance_min(ps, rs, code, hx, hy, height)])
    q["container_excess_rel"] = float(max(0.0, -clear[0]) / rmean)

    # Specimen-specimen pairs up to the widest distance needed below.
    widest = max(1.0 + Q6_TOLERANCE, float(gamma), 1.0 + CONTACT_TOLERANCE)
    si, sj = find_pairs(ps, rs, widest, 0.0)
    br, d, rel = _branches(ps, rs, si, sj)
    contact = rel <= 1.0 + CONTACT_TOLERANCE
    q["contact_tolerance"] = CONTACT_TOLERANCE
    q["coordination_contact"] = float(2.0 * contact.sum() / n)
    q["gamma"] = float(gamma)
    linked = rel <= gamma
    q["coordination_gamma"] = float(2.0 * linked.sum() / n)
    if region is not None:
        ix, iy, z0, z1 = region
        if code == grow.SHAPE_CYLINDER:
            inner = np.sqrt(ps[:, 0] * ps[:, 0] + ps[:, 1] * ps[:, 1]) <= ix
        else:
            inner = (np.abs(ps[:, 0]) <= ix) & (np.abs(ps[:, 1]) <= iy)
        inner &= (ps[:, 2] >= z0) & (ps[:, 2] <= z1)
        if inner.any():
            deg = np.bincount(si[linked], minlength=n) + np.bincount(sj[linked], minlength=n)
            q["coordination_gamma_interior"] = float(deg[inner].mean())
            deg = np.bincount(si[contact], minlength=n) + np.bincount(sj[contact], minlength=n)
            q["coordination_contact_interior"] = float(deg[inner].mean())
    bonds = rel <= 1.0 + Q6_TOLERANCE
    # The bond directions serve the fabric and Q6 (the same array both computed before).
    normals = grow.unit_rows(br, d, bonds)
    q["fabric_1"], q["fabric_2"], q["fabric_3"] = _fabric_of(normals)
    contacts = grow.unit_rows(br, d, contact)
    q["fabric_contact_1"], q["fabric_contact_2"], q["fabric_contact_3"] = _fabric_of(contacts)
    if region is not None:
        both = bonds & inner[si] & inner[sj]
        q["fabric_interior_1"], q["fabric_interior_2"], q["fabric_interior_3"] = _fabric_of(
            grow.unit_rows(br, d, both))
    q["q6_tolerance"] = Q6_TOLERANCE
    q["q6"] = float(bond_order(normals, 6))

    q["radius_min"] = float(rs.min())
    q["radius_max"] = rmax
    q["radius_mean"] = rmean
    q["radius_volume_mean"] = portable.cbrt_(float(np.mean(portable.cube(rs))))
    return q


# ----------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------

_FILE_KEY = "specimen.packing_file"


def _digest(arrays: dict, seed, specimen: dict, quality: dict) -> str:
    from sdec_cli.integrity import content_digest

    return content_digest(arrays, {"seed": seed, "specimen": specimen, "quality": quality})


def write_packing_h5(path, packing: Packing) -> None:
    """HDF5: datasets pos, radius, group, histogram; attributes format, version, seed, sha256
    (of the datasets, the seed and both dicts); groups ``specimen`` and ``quality`` holding
    their dicts as attributes."""
    import h5py

    from sdec_cli.integrity import CHECKSUM_ATTR, plain

    arrays = {"pos": np.asarray(packing.pos, dtype=np.float64),
              "radius": np.asarray(packing.radius, dtype=np.float64),
              "group": np.asarray(packing.group, dtype=np.int8),
              "histogram": np.asarray(packing.histogram, dtype=np.float64).reshape(-1, 3)}
    with h5py.File(path, "w") as f:
        f.attrs["format"] = FORMAT_NAME
        f.attrs["version"] = FORMAT_VERSION
        f.attrs["seed"] = int(packing.seed)
        for name, a in arrays.items():
            f.create_dataset(name, data=a)
        meta = {}
        for name, d in (("specimen", packing.specimen), ("quality", packing.quality)):
            g = f.create_group(name)
            for k, v in d.items():
                if v is not None:
                    g.attrs[k] = v
            meta[name] = {k: plain(v) for k, v in g.attrs.items()}  # as a reader sees them
        f.attrs[CHECKSUM_ATTR] = _digest(arrays, int(packing.seed), meta["specimen"],
                                         meta["quality"])


_SHAPES = {"pos": "(n, 3)", "radius": "(n,)", "group": "(n,)", "histogram": "(nbins, 3)"}


def read_packing_h5(path) -> Packing:
    """Read a packing written by :func:`write_packing_h5`; DeckError naming
    ``specimen.packing_file`` if the file is not one, is damaged or fails its checksum.
    Shapes and declared sizes are checked before any array is read."""
    import h5py

    from sdec_cli.integrity import CHECKSUM_ATTR, oversized_dataset, plain

    def bad(msg):
        return DeckError(Problem(_FILE_KEY, f"{path}: {msg}"))

    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise bad("no such file") from None
    except OSError as e:
        raise bad(f"not a readable HDF5 file ({e}); expected a packing written by sdec") from None
    try:
        with f:
            missing = [k for k in _SHAPES if k not in f or not isinstance(f[k], h5py.Dataset)]
            if set(missing) - {"histogram"}:
                raise bad(f"missing dataset(s) {', '.join(missing)}; expected pos (n, 3), "
                          "radius (n,), group (n,), histogram (nbins, 3)")
            shapes = {k: f[k].shape if k in f else (0, 3) for k in _SHAPES}
            n = shapes["pos"][0] if len(shapes["pos"]) == 2 else -1
            want = {"pos": (n, 3), "radius": (n,), "group": (n,)}
            for k, shape in want.items():
                if shapes[k] != shape:
                    raise bad(f"dataset {k} has shape {shapes[k]}; expected {_SHAPES[k]}"
                              + (f" with n = {n}" if n >= 0 and k != "pos" else ""))
            if len(shapes["histogram"]) != 2 or shapes["histogram"][1] != 3:
                raise bad(f"dataset histogram has shape {shapes['histogram']}; expected (nbins, 3)")
            for k in _SHAPES:
                if k in f and f[k].dtype.kind not in "iuf":
                    raise bad(f"dataset {k} holds {f[k].dtype}; expected numbers")
            oversized = oversized_dataset(f, path)
            if oversized:
                raise bad(oversized)
            version = plain(f.attrs.get("version", 0))
            if plain(f.attrs.get("format", "")) != FORMAT_NAME or CHECKSUM_ATTR not in f.attrs:
                raise bad(f"packing format {version} without a checksum (written by an older "
                          f"sdec or not by sdec); this sdec reads format {FORMAT_VERSION}: "
                          "write it again with `sdec pack`")
            stored = plain(f.attrs[CHECKSUM_ATTR])
            raw = {"pos": np.asarray(f["pos"][()], dtype=np.float64),
                   "radius": np.asarray(f["radius"][()], dtype=np.float64),
                   "group": np.asarray(f["group"][()]),
                   "histogram": np.asarray(f["histogram"][()], dtype=np.float64)
                   if "histogram" in f else np.zeros((0, 3))}
            seed = plain(f.attrs.get("seed", 0))
            specimen = {k: plain(v) for k, v in f["specimen"].attrs.items()} if "specimen" in f else {}
            quality = {k: plain(v) for k, v in f["quality"].attrs.items()} if "quality" in f else {}
    except (OSError, ValueError, TypeError, KeyError, RuntimeError) as e:
        raise bad(f"damaged HDF5 file ({e}); expected a packing written by sdec") from None
    if raw["group"].dtype != np.int8 or stored != _digest(raw, seed, specimen, quality):
        raise bad("corrupt: its checksum does not match its content; write it again with "
                  "`sdec pack`")
    pos, radius, group_raw, hist = raw["pos"], raw["radius"], raw["group"], raw["histogram"]
    if not np.isin(group_raw, (0, 1, 2)).all():
        raise bad("dataset group must hold integers 0 (specimen), 1 (bottom platen), 2 (top platen)")
    if not (np.isfinite(pos).all() and np.isfinite(radius).all() and (radius > 0).all()):
        raise bad("positions and radii must be finite, radii > 0")
    overlap = _overlap_beyond_report(pos, radius, group_raw, quality)
    if overlap:
        raise bad(overlap)
    return Packing(pos=pos, radius=radius, group=group_raw.astype(np.int8), seed=int(seed),
                   specimen=specimen, quality=quality, histogram=hist)


def _overlap_beyond_report(pos, radius, group, quality: dict) -> str:
    """What overlaps more than the packing's own quality report says (``overlap_max_rel``,
    in mean specimen radii; no report: none allowed); "" when the report holds."""
    sel = np.asarray(group) == SPECIMEN
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    if not sel.any() or len(radius) > MAX_ELEMENTS or not np.isfinite(np.ptp(pos, axis=0)).all():
        return ""  # no specimen, or out of every scale: told by the geometry checks
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    with grow.threads_for(len(radius)):
        ov, pi, pj = _overlaps(pos, radius, sel)
    if not ov.size:
        return ""
    rmean = float(radius[sel].mean())
    reported = quality.get("overlap_max_rel", 0.0)
    reported = float(reported) if isinstance(reported, (int, float)) else 0.0
    k = int(np.argmax(ov))
    worst = float(ov[k]) / rmean
    if worst <= reported * (1.0 + 1e-9) + 1e-12:
        return ""
    return (f"elements {int(pi[k])} and {int(pj[k])} overlap by {worst:.3g} mean radii "
            f"({ov.size} overlapping pair(s)), but its quality report says overlap_max_rel = "
            f"{reported:.3g}; expected overlaps within the packing's own report: write it "
            "again with `sdec pack`")


def write_packing_vtu(path, packing: Packing) -> None:
    """VTU of the elements as points (vertex cells) with radius, group and id."""
    import meshio

    n = len(packing.radius)
    mesh = meshio.Mesh(
        points=np.asarray(packing.pos, dtype=np.float64),
        cells=[("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
        point_data={
            "radius": np.asarray(packing.radius, dtype=np.float64),
            "group": np.asarray(packing.group, dtype=np.int32),
            "id": np.arange(n, dtype=np.int64),
        },
    )
    meshio.write(str(path), mesh, file_format="vtu")


def write_histogram_csv(path, packing: Packing) -> None:
    """Radius histogram of the specimen elements: number and volume fraction per bin."""
    h = np.asarray(packing.histogram, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(packing.radius)[np.asarray(packing.group) == SPECIMEN]
    vol = portable.cube(r)
    total = float(vol.sum()) or 1.0
    lines = ["radius_lower_m,radius_upper_m,count,volume_fraction"]
    for k, (lo, hi, c) in enumerate(h):
        last = k == len(h) - 1
        m = (r >= lo) & ((r <= hi) if last else (r < hi))
        lines.append(f"{lo:.9e},{hi:.9e},{int(c)},{float(vol[m].sum()) / total:.6f}")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
