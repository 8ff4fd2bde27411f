"""The quality report of a packing (definitions in docs/packing.md): solid fractions (global,
interior), overlaps and container excess, coordination numbers, fabric tensors, the bond order
Q6, the radius statistics and histogram; the overlaps of a packing measured again on reading.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli.kernels import grow, portable_kernels
from sdec_cli import portable
from sdec_cli.kernels.neighbours import find_pairs
from sdec_cli.specimen.geometry import container, specimen_volume
from sdec_cli.state import SPECIMEN

# --- quality measures --------------------------------------------------------------------
CONTACT_TOLERANCE = 1e-2  # a contact: D <= (1 + tol)(R_a + R_b)
Q6_TOLERANCE = 0.2  # a bond for Q6: D <= (1 + tol)(R_a + R_b)
HISTOGRAM_BINS = 20
INTERIOR_GAUSS = 32  # Gauss-Legendre points per axis for a sphere cut by the interior region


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


def overlaps(pos, radius, sel):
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
    code, hx, hy, height = container(spec)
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

    ov = overlaps(pos, radius, sel)[0]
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
