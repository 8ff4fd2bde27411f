"""Geometric growing kernels: the force-biased packing of Moscinski & Bargiel (1989) and
Bezrukov, Bargiel & Stoyan (2002), in the spirit of Jodrey & Tory (1985).

Owns the relaxation sweeps only; the lattice, the radii and the schedule's parameters live in
``sdec_cli.specimen``.  Kernel module: imports numba (thread count only), numpy and ``sdec_cli._jit``.

Vocabulary (radii are the *target* radii ``r_i``; a common factor scales them all):
- ``f_out`` the outer factor: spheres of radii ``f_out r_i`` are pushed apart where they overlap;
  it contracts towards ``f_floor`` (just above 1) as the iterations go.
- ``f_in`` the inner factor: the largest common factor at which no two spheres overlap and no
  sphere crosses the container, ``min(D_ij / (r_i + r_j), wall clearance / r_i)``.
The growth ends when ``f_in >= 1``: the target radii then fit without any overlap.

One sweep (all pairs at once): every sphere's push is the sum over its overlapping neighbours
of ``-overlap_ij / 2 * n_ij`` (``n_ij`` from i to j), the negative gradient of the total
squared overlap; the walls (cylinder or box sides, the platen faces z = 0 and z = H) are hard,
moves are projected back inside and pushes into a wall are dropped.  The moves are
accelerated by the FIRE rule (Bitzek et al. 2006) -- an iteration memory, not dynamics: no
mass, no contact law, no time.  A sphere gathers its pushes from a full neighbour list in a
fixed order and FIRE's sums are serial, so the sweep is parallel and bit-reproducible.

Also the measuring kernels of the quality report (wall clearance, volume inside a region,
pair geometry, unit bond vectors, Legendre functions).
"""

from __future__ import annotations

import contextlib

import numba
import numpy as np

from sdec_cli._jit import njit, pjit, prange

# Below this many spheres a sweep is a few hundred microseconds: waking threads twice per
# sweep costs more than it saves (and ten times more on a busy machine), so run on one.
SERIAL_BELOW = 50_000


@contextlib.contextmanager
def threads_for(n):
    """Run the parallel kernels on one thread for small inputs (restored on exit)."""
    old = numba.get_num_threads()
    if n < SERIAL_BELOW and old > 1:
        numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(old)

SHAPE_CYLINDER = 0
SHAPE_BOX = 1

STATUS_DONE = 0
STATUS_REBUILD = 1
STATUS_BUDGET = 2
STATUS_JAMMED = 3


@njit
def _wall_clearance(x, y, z, r, shape, half_x, half_y, height):
    """Largest factor f such that the sphere (x, r f) is inside the container."""
    if shape == SHAPE_CYLINDER:
        c = (half_x - np.sqrt(x * x + y * y)) / r
    else:
        c = (half_x - abs(x)) / r
        cy = (half_y - abs(y)) / r
        if cy < c:
            c = cy
    cz = z / r
    if cz < c:
        c = cz
    cz = (height - z) / r
    if cz < c:
        c = cz
    return c


@njit
def _project(x, y, z, r, shape, half_x, half_y, height):
    """The nearest point to (x, y, z) where a sphere of radius r is inside the container
    (its centre clamped to the container shrunk by r; to the axis if r exceeds the half-width)."""
    if shape == SHAPE_CYLINDER:
        lim = half_x - r
        if lim < 0.0:
            lim = 0.0
        rho = np.sqrt(x * x + y * y)
        if rho > lim:
            if rho > 0.0:
                x *= lim / rho
                y *= lim / rho
    else:
        lim = half_x - r
        if lim < 0.0:
            lim = 0.0
        x = min(max(x, -lim), lim)
        lim = half_y - r
        if lim < 0.0:
            lim = 0.0
        y = min(max(y, -lim), lim)
    lo = r
    hi = height - r
    if hi < lo:
        lo = hi = 0.5 * height
    z = min(max(z, lo), hi)
    return x, y, z


@pjit
def sweep(pos, radius, f_out, start, stop, idx, shape, half_x, half_y, height, push, ratio):
    """Force-biased pushes at the outer factor: ``push[i]`` is the sum over the neighbours j
    overlapping i of ``-overlap_ij / 2 * n_ij`` (the separation shared equally), less what a
    wall blocks; ``ratio[i]`` is sphere i's own inner factor (pairs in the list and walls).
    The neighbours of i are ``idx[start[i]:stop[i]]``, in increasing order."""
    n = pos.shape[0]
    for i in prange(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        ri = radius[i]
        ux = 0.0
        uy = 0.0
        uz = 0.0
        fmin = _wall_clearance(xi, yi, zi, ri, shape, half_x, half_y, height)
        # Branch-free over the pairs (whether a listed pair overlaps is a coin toss for the
        # branch predictor): a pair that does not overlap adds w = 0, which leaves the push's
        # bits unchanged (its components never hold -0.0); min() is exact.  Unsigned
        # indices: no negative-index wrap-around on every access.
        ui = np.uint64(i)
        for k in range(np.uint64(start[i]), np.uint64(stop[i])):
            j = np.uint64(idx[k])
            rj = radius[j]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            dz = pos[j, 2] - zi
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            s = ri + rj
            fmin = min(fmin, d / s)
            ov = f_out * s - d
            if d > 1e-12 * s:
                w = 0.5 * max(ov, 0.0) / d
                ux -= w * dx
                uy -= w * dy
                uz -= w * dz
            elif ov > 0.0:
                # Coincident centres: a fixed direction, opposite for the two members.
                ux -= 0.5 * ov if j > ui else -0.5 * ov
        # A push into a wall is blocked: keep only the part of it the wall lets through.
        x, y, z = _project(xi + ux, yi + uy, zi + uz, f_out * ri, shape, half_x, half_y, height)
        push[i, 0] = x - xi
        push[i, 1] = y - yi
        push[i, 2] = z - zi
        ratio[i] = fmin


@pjit
def _advance(pos, vel, push, dt, mix, radius, f_out, max_step, shape, half_x, half_y, height, pos_ref, drift):
    """One accelerated step: v <- (1 - a) v + a |v| push / |push| (``mix`` holds
    ``1 - a`` and ``a |v| / |push|``), v <- v + dt push, x <- project(x + dt v) and v is
    reset to the move actually made (so a sphere stopped by a wall loses that component).
    A step is at most ``max_step`` radii long: a few fast spheres would otherwise force a
    rebuild of the neighbour list every few sweeps."""
    n = pos.shape[0]
    keep = mix[0]
    steer = mix[1]
    for i in prange(n):
        r = f_out * radius[i]
        old0 = pos[i, 0]
        old1 = pos[i, 1]
        old2 = pos[i, 2]
        v0 = keep * vel[i, 0] + steer * push[i, 0] + dt * push[i, 0]
        v1 = keep * vel[i, 1] + steer * push[i, 1] + dt * push[i, 1]
        v2 = keep * vel[i, 2] + steer * push[i, 2] + dt * push[i, 2]
        s0 = dt * v0
        s1 = dt * v1
        s2 = dt * v2
        cap = max_step * radius[i]
        step2 = s0 * s0 + s1 * s1 + s2 * s2
        if step2 > cap * cap:
            c = cap / np.sqrt(step2)
            s0 *= c
            s1 *= c
            s2 *= c
        x, y, z = _project(old0 + s0, old1 + s1, old2 + s2, r, shape, half_x, half_y, height)
        pos[i, 0] = x
        pos[i, 1] = y
        pos[i, 2] = z
        vel[i, 0] = (x - old0) / dt
        vel[i, 1] = (y - old1) / dt
        vel[i, 2] = (z - old2) / dt
        e0 = x - pos_ref[i, 0]
        e1 = y - pos_ref[i, 1]
        e2 = z - pos_ref[i, 2]
        drift[i] = e0 * e0 + e1 * e1 + e2 * e2


@njit
def _two_largest_sum(drift):
    """Sum of the two largest displacements, from their squares ``drift``: no two spheres
    have come closer than this since the list was built."""
    a = 0.0
    b = 0.0
    for i in range(drift.shape[0]):
        v = drift[i]
        if v > b:
            if v > a:
                b = a
                a = v
            else:
                b = v
    return np.sqrt(a) + np.sqrt(b)


# FIRE constants (Bitzek et al. 2006), in units where a push is a length and dt is a number.
FIRE_DT_MAX = 0.5
FIRE_DT_START = 0.1
FIRE_DT_MIN = 1e-3
FIRE_N_MIN = 5
FIRE_F_INC = 1.1
FIRE_F_DEC = 0.5
FIRE_ALPHA_START = 0.1
FIRE_F_ALPHA = 0.99


@njit
def relax(pos, vel, fire, radius, pos_ref, start, stop, idx, shape, half_x, half_y, height,
          f_out, f_floor, f_done, contraction, skin, max_iter, push_tol, max_step):
    """Sweeps until the target radii fit with the outer factor down to ``f_done``
    (``STATUS_DONE``), the two largest displacements from ``pos_ref``, where the neighbour
    list was built, add up to more than the skin (``STATUS_REBUILD``: two spheres may then have
    come closer than the list's cut-off less the skin), ``max_iter``
    sweeps were made (``STATUS_BUDGET``) or the outer factor reached ``f_floor`` and every push
    fell below ``push_tol`` [m] while the target radii still overlap (``STATUS_JAMMED``: a
    jammed state, the target compacity is beyond this packing's reach).

    Each sweep moves the spheres along their force-biased pushes, accelerated with the FIRE
    rule (``vel`` and ``fire = [dt, alpha, steps since the last reset]`` carry the memory from
    call to call), then contracts the outer factor:
    ``f_out <- f_floor + (f_out - f_floor)(1 - contraction)``.  The sums are serial, so the
    result is bit-reproducible.  Returns ``(status, sweeps, f_out, f_in)``."""
    n = pos.shape[0]
    push = np.empty((n, 3))
    ratio = np.empty(n)
    drift = np.empty(n)
    mix = np.empty(2)
    limit = 0.25 * skin * skin
    f_in = 0.0
    dt = fire[0]
    alpha = fire[1]
    calm = fire[2]
    for it in range(max_iter):
        sweep(pos, radius, f_out, start, stop, idx, shape, half_x, half_y, height, push, ratio)
        f_in = ratio.min()
        if f_in >= 1.0 and f_out <= f_done:
            fire[0] = dt
            fire[1] = alpha
            fire[2] = calm
            return STATUS_DONE, it, f_out, f_in
        power = 0.0
        vv = 0.0
        pp = 0.0
        for i in range(n):
            for a in range(3):
                power += push[i, a] * vel[i, a]
                vv += vel[i, a] * vel[i, a]
                pp += push[i, a] * push[i, a]
        if f_out <= f_floor and pp <= n * push_tol * push_tol:
            fire[0] = dt
            fire[1] = alpha
            fire[2] = calm
            return STATUS_JAMMED, it, f_out, f_in
        if power >= 0.0:
            mix[0] = 1.0 - alpha
            mix[1] = alpha * np.sqrt(vv / pp) if pp > 0.0 else 0.0
            calm += 1
            if calm > FIRE_N_MIN:
                dt = min(dt * FIRE_F_INC, FIRE_DT_MAX)
                alpha *= FIRE_F_ALPHA
        else:
            # Uphill: stop every sphere and take shorter steps.
            mix[0] = 0.0
            mix[1] = 0.0
            dt = max(dt * FIRE_F_DEC, FIRE_DT_MIN)
            alpha = FIRE_ALPHA_START
            calm = 0
        _advance(pos, vel, push, dt, mix, radius, f_out, max_step, shape, half_x, half_y, height, pos_ref, drift)
        f_out = f_floor + (f_out - f_floor) * (1.0 - contraction)
        if f_out - f_floor < 1e-9 * f_floor:
            f_out = f_floor
        if drift.max() > limit and _two_largest_sum(drift) > skin * (1.0 - 1e-12):
            fire[0] = dt
            fire[1] = alpha
            fire[2] = calm
            return STATUS_REBUILD, it + 1, f_out, f_in
    fire[0] = dt
    fire[1] = alpha
    fire[2] = calm
    return STATUS_BUDGET, max_iter, f_out, f_in


# --- measuring kernels (the packing's quality report) ---------------------------------------


@njit
def wall_clearance_min(pos, radius, shape, half_x, half_y, height):
    """min over spheres of (distance from the sphere's surface to the container's wall): a
    negative value is the largest protrusion [m]."""
    c = np.inf
    for i in range(pos.shape[0]):
        r = radius[i]
        v = (_wall_clearance(pos[i, 0], pos[i, 1], pos[i, 2], r, shape, half_x, half_y, height) - 1.0) * r
        if v < c:
            c = v
    return c


@pjit
def pair_branches(pos, radius, pi, pj, branch, dist, rel):
    """For the pairs (pi[k], pj[k]): ``branch[k]`` = x_j - x_i, ``dist[k]`` its length and
    ``rel[k]`` = dist / (r_i + r_j), in one parallel pass; the same bits as the numpy
    expressions ``pos[pj] - pos[pi]``, ``np.linalg.norm(branch, axis=1)`` (which adds the
    squares from the first component on) and ``dist / (radius[pi] + radius[pj])``."""
    for k in prange(pi.shape[0]):
        a = pi[k]
        b = pj[k]
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dz = pos[b, 2] - pos[a, 2]
        branch[k, 0] = dx
        branch[k, 1] = dy
        branch[k, 2] = dz
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        dist[k] = d
        rel[k] = d / (radius[a] + radius[b])


@pjit
def legendre(z, s, l, m, out):
    """``out[i]`` = the associated Legendre function P_l^m(z[i]) (``s`` = sqrt(1 - z^2)) by
    the upward recurrence, the same floating-point operations in the same order as the numpy
    expressions of ``packing._ylm_sums`` (so the same bits), without their temporaries."""
    c_mm = float(2 * m + 1)
    for i in prange(z.shape[0]):
        zi = z[i]
        si = s[i]
        pmm = 1.0
        fact = 1.0
        for _ in range(m):
            pmm = -pmm * fact * si
            fact += 2.0
        if l == m:
            out[i] = pmm
            continue
        pm1 = zi * c_mm * pmm
        p_prev = pmm
        p_cur = pm1
        for ll in range(m + 2, l + 1):
            p_next = (float(2 * ll - 1) * zi * p_cur - float(ll + m - 1) * p_prev) / float(ll - m)
            p_prev = p_cur
            p_cur = p_next
        out[i] = p_cur


@njit
def unit_rows(branch, dist, mask):
    """``branch[mask] / dist[mask, None]`` (the rows where mask holds, each divided by its
    length), the same bits, without numpy's slow boolean indexing of rows."""
    m = 0
    for k in range(mask.shape[0]):
        m += mask[k]
    out = np.empty((m, 3))
    m = 0
    for k in range(mask.shape[0]):
        if mask[k]:
            d = dist[k]
            out[m, 0] = branch[k, 0] / d
            out[m, 1] = branch[k, 1] / d
            out[m, 2] = branch[k, 2] / d
            m += 1
    return out


@njit
def _chord_inside(x, yc, c, shape, half_x, half_y):
    """Length of the segment {x} x [yc - c, yc + c] inside the region's cross-section."""
    if shape == SHAPE_CYLINDER:
        q = half_x * half_x - x * x
        if q <= 0.0:
            return 0.0
        ylim = np.sqrt(q)
    else:
        if abs(x) > half_x:
            return 0.0
        ylim = half_y
    lo = max(yc - c, -ylim)
    hi = min(yc + c, ylim)
    return hi - lo if hi > lo else 0.0


@pjit
def _region_parts(pos, radius, shape, half_x, half_y, z0, z1, nodes, weights, part):
    n = pos.shape[0]
    m = nodes.shape[0]
    for i in prange(n):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        r = radius[i]
        vol = 4.0 / 3.0 * np.pi * r * r * r
        if shape == SHAPE_CYLINDER:
            rho = np.sqrt(x * x + y * y)
            depth = half_x - rho
            gone = rho - half_x >= r
        else:
            depth = min(half_x - abs(x), half_y - abs(y))
            gone = abs(x) - half_x >= r or abs(y) - half_y >= r
        depth = min(depth, z - z0, z1 - z)
        gone = gone or z0 - z >= r or z - z1 >= r
        if depth >= r:
            part[i] = vol
            continue
        if gone:
            part[i] = 0.0
            continue
        # Cut by the boundary: Gauss-Legendre in z over the sphere's slices inside [z0, z1],
        # and in x over each slice's disc, with the exact chord length in y.
        zlo = max(z - r, z0)
        zhi = min(z + r, z1)
        total = 0.0
        for a in range(m):
            zz = 0.5 * (zlo + zhi) + 0.5 * (zhi - zlo) * nodes[a]
            q = r * r - (zz - z) * (zz - z)
            if q <= 0.0:
                continue
            rs = np.sqrt(q)
            xlo = x - rs
            xhi = x + rs
            xlo = max(xlo, -half_x)
            xhi = min(xhi, half_x)
            if xhi <= xlo:
                continue
            area = 0.0
            for b in range(m):
                xx = 0.5 * (xlo + xhi) + 0.5 * (xhi - xlo) * nodes[b]
                c2 = q - (xx - x) * (xx - x)
                if c2 <= 0.0:
                    continue
                area += weights[b] * _chord_inside(xx, y, np.sqrt(c2), shape, half_x, half_y)
            total += weights[a] * 0.5 * (xhi - xlo) * area
        part[i] = min(vol, 0.5 * (zhi - zlo) * total)


def region_volume(pos, radius, shape, half_x, half_y, z0, z1, m):
    """Volume [m^3] of the spheres inside the region (a cylinder of radius ``half_x`` or a
    box ``|x| <= half_x, |y| <= half_y``, with z0 <= z <= z1), taking the spheres as disjoint
    (overlaps are < 1e-3 radii).  Spheres inside count exactly; a sphere cut by the boundary
    is integrated with ``m``-point Gauss-Legendre rules in z and x and the exact chord in y."""
    part = np.empty(pos.shape[0])
    nodes, weights = np.polynomial.legendre.leggauss(int(m))
    _region_parts(np.ascontiguousarray(pos, dtype=np.float64), np.ascontiguousarray(radius, dtype=np.float64),
                  shape, float(half_x), float(half_y), float(z0), float(z1), nodes, weights, part)
    return float(np.sum(part))
