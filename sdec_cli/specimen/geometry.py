"""The specimen's container and its size law: shape, volume and section, the checks of the
specimen's parameters, the radius distributions; the :class:`Packing` every part of
``sdec_cli.specimen`` makes, measures or reads.

``spec`` is any object with the attributes ``shape, diameter, width, depth, height, radius_min,
radius_max, size_law, elements, compacity`` (see ``docs/packing.md``).  Coordinates: the
specimen occupies z in [0, height]; a cylinder's axis is the z axis, a box spans x in
[-width/2, width/2] and y in [-depth/2, depth/2].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdec_cli.kernels import grow, portable_kernels
from sdec_cli import portable
from sdec_cli.errors import PackingError, Problem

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


def spec_value(spec, name, default=None):
    return getattr(spec, name, default)


def positive(value) -> bool:
    try:
        return value is not None and math.isfinite(float(value)) and float(value) > 0.0
    except (TypeError, ValueError):
        return False


def container(spec):
    """(shape code, half_x, half_y, height) of the container; raises on a malformed shape."""
    problems = []
    shape = spec_value(spec, "shape")
    if shape not in SHAPES:
        problems.append(Problem("specimen.shape", f"got {shape!r}; expected one of {', '.join(SHAPES)}"))
    height = spec_value(spec, "height")
    if not positive(height):
        problems.append(Problem("specimen.height", f"got {height!r}; expected a length > 0 [m]"))
    if shape == "cylinder":
        d = spec_value(spec, "diameter")
        if not positive(d):
            problems.append(Problem("specimen.diameter", f"got {d!r}; expected a length > 0 [m] for a cylinder"))
    elif shape == "box":
        for key in ("width", "depth"):
            v = spec_value(spec, key)
            if not positive(v):
                problems.append(Problem(f"specimen.{key}", f"got {v!r}; expected a length > 0 [m] for a box"))
    if problems:
        raise PackingError(problems)
    if shape == "cylinder":
        r = 0.5 * float(spec.diameter)
        return grow.SHAPE_CYLINDER, r, r, float(height)
    return grow.SHAPE_BOX, 0.5 * float(spec.width), 0.5 * float(spec.depth), float(height)


def specimen_volume(spec) -> float:
    """Nominal volume of the specimen [m^3]."""
    return specimen_section(spec) * float(container(spec)[3])


def specimen_section(spec) -> float:
    """Nominal cross-section normal to z [m^2]."""
    code, hx, hy, _ = container(spec)
    if code == grow.SHAPE_CYLINDER:
        return math.pi * hx * hx
    return 4.0 * hx * hy


def min_dimension(code, hx, hy, height) -> float:
    return min(2.0 * hx, 2.0 * hy, height)


def dimension_text(spec) -> str:
    if spec.shape == "cylinder":
        return f"specimen.diameter = {spec.diameter} m, specimen.height = {spec.height} m"
    return f"specimen.width = {spec.width} m, specimen.depth = {spec.depth} m, specimen.height = {spec.height} m"


def check_sizes(spec):
    problems = []
    rmin, rmax = spec_value(spec, "radius_min"), spec_value(spec, "radius_max")
    if not positive(rmin):
        problems.append(Problem("specimen.radius_min", f"got {rmin!r}; expected a radius > 0 [m]"))
    if not positive(rmax):
        problems.append(Problem("specimen.radius_max", f"got {rmax!r}; expected a radius > 0 [m]"))
    if positive(rmin) and positive(rmax) and float(rmin) > float(rmax):
        problems.append(Problem(
            "specimen.radius_min",
            f"{rmin} m is larger than specimen.radius_max = {rmax} m; expected radius_min <= radius_max"))
    law = spec_value(spec, "size_law")
    if law not in SIZE_LAWS:
        problems.append(Problem("specimen.size_law", f"got {law!r}; expected one of {', '.join(SIZE_LAWS)}"))
    phi = spec_value(spec, "compacity")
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
                f"({dimension_text(spec)}): it would take more than {MAX_ELEMENTS} elements; "
                "expected larger radii"))
    n = spec_value(spec, "elements", 0)
    if n is None:
        n = 0
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        problems.append(Problem("specimen.elements", f"got {n!r}; expected an integer >= 0 (0: from the sizes)"))
    if problems:
        raise PackingError(problems)


def specimen_dict(spec) -> dict:
    out = {}
    for k in SPEC_KEYS:
        v = spec_value(spec, k)
        if v is None:
            continue
        if isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = float(v)
        out[k] = v
    return out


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


def draw_radii(law, rmin, rmax, n, rng):
    """Stratified draw: one radius per number quantile stratum ((k + U_k) / n), shuffled.
    The sample then follows the law closely, so the common factor stays near 1."""
    u = (np.arange(n) + rng.random(n)) / n
    return _inverse_cdf(law, rmin, rmax, u[rng.permutation(n)])
