"""The lattice the growth starts from and the platens: FCC sites inside the container at
the largest spacing that holds n elements, the perturbed centres put back inside, and the
hexagonal layers of touching spheres of the platens (and the Brazilian test's strips)."""

from __future__ import annotations

import math

import numpy as np

from sdec_cli.kernels import grow
from sdec_cli import portable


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


def fcc_lattice(code, hx, hy, height, n):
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


def platen_layer(code, hx, hy, r):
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
    return platen_layer(grow.SHAPE_BOX, half_x, half_y, r)


def clamp_inside(pos, radius, code, hx, hy, height):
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
