"""Neighbour search: every pair of spheres closer than a per-pair interaction distance.

Owns the cell list and the space-filling-curve order.  Kernel module: imports numpy and
``sdec_cli._jit`` only (never click, h5py, meshio or the deck).

``find_pairs(pos, radius, factor, skin)`` returns all pairs ``i < j`` with
``|x_j - x_i| <= factor (r_i + r_j) + skin`` (tested on squares: ``d^2 <= cut^2``), sorted by
``(i, j)``.  The same call serves the packing (``factor = 1``), the cohesive links
(``factor = gamma``) and the contact Verlet list (``factor = 1``, ``skin > 0``).

Polydispersity.  A single cell size of the largest interaction distance makes every small
sphere scan 27 big cells full of other small spheres; with a radius ratio of 5 that is most of
the work.  Instead each pair is found by its *larger* member only (rank: radius, then index):
sphere ``i`` scans the cells within ``2 factor r_i + skin``, which covers every partner that is
not larger than itself.  Small spheres scan a small neighbourhood, the few large ones a larger
one, and the cell size is chosen by a cost estimate among a few quantiles of the radii.

Determinism.  Two passes (count, then fill) over the spheres in parallel, each sphere writing
its own segment in a fixed scan order; then a serial transpose to rows of the smaller index
and a sort of each row.  The result does not depend on the number of threads.
"""

from __future__ import annotations

import numpy as np

from sdec_cli import portable
from sdec_cli._jit import njit, njit_inline, pjit, prange

# Cells are capped at this many per sphere (plus a constant) so that sparse inputs stay cheap.
_MAX_CELLS_PER_ELEMENT = 4
_MAX_CELLS_MIN = 4096


@njit
def _bin_cells(cell, ncell):
    """Counting sort of the spheres by cell (stable: index order within a cell)."""
    start = np.empty(ncell + 1, dtype=np.int64)
    order = np.empty(cell.shape[0], dtype=np.int64)
    _bin_cells_into(cell, start, order, np.empty(ncell, dtype=np.int64))
    return start, order


@njit
def _bin_cells_into(cell, start, order, fill):
    """:func:`_bin_cells` into given arrays (``start`` ncell + 1, ``order`` n, ``fill`` ncell)."""
    n = cell.shape[0]
    ncell = fill.shape[0]
    start[:] = 0
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
        fill[c] = start[c]
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1


@njit
def _scan_range(x, e, origin, inv_h, dim):
    lo = int(np.floor((x - e - origin) * inv_h))
    hi = int(np.floor((x + e - origin) * inv_h))
    if lo < 0:
        lo = 0
    if hi >= dim:
        hi = dim - 1
    return lo, hi


@pjit
def _scan(spos, srad, order, factor, skin, origin, inv_h, dims, start, offsets, partners, fill):
    """Pass 1 (``fill`` False): count the smaller partners of the sphere in sorted slot q into
    ``offsets[q + 1]``.  Pass 2 (``fill`` True): write their original indices into
    ``partners[offsets[q]:offsets[q + 1]]``.  Arrays prefixed ``s`` are in cell order."""
    n = spos.shape[0]
    for q in prange(n):
        i = order[q]
        ri = srad[q]
        xi = spos[q, 0]
        yi = spos[q, 1]
        zi = spos[q, 2]
        # The reach of i towards partners no larger than itself, a hair wider than needed so
        # that rounding in the cell index can never drop a pair at the exact cut-off.
        e = (2.0 * factor * ri + skin) * (1.0 + 1e-9) + 1e-300
        x0, x1 = _scan_range(xi, e, origin[0], inv_h, dims[0])
        y0, y1 = _scan_range(yi, e, origin[1], inv_h, dims[1])
        z0, z1 = _scan_range(zi, e, origin[2], inv_h, dims[2])
        k = 0
        if fill:
            k = offsets[q]
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                row = (cz * dims[1] + cy) * dims[0]
                # The cells x0..x1 of one row are contiguous in cell order; unsigned indices:
                # no negative-index wrap-around on every access.
                for p in range(np.uint64(start[row + x0]), np.uint64(start[row + x1 + 1])):
                    rj = srad[p]
                    j = order[p]
                    # j must rank below i: smaller radius, or equal radius and lower index.
                    if rj > ri or (rj == ri and j >= i):
                        continue
                    dx = spos[p, 0] - xi
                    dy = spos[p, 1] - yi
                    dz = spos[p, 2] - zi
                    d2 = dx * dx + dy * dy + dz * dz
                    cut = factor * (ri + rj) + skin
                    if d2 <= cut * cut:
                        if fill:
                            partners[k] = j
                        k += 1
        if not fill:
            offsets[q + 1] = k


@njit
def _transpose(offsets, partners, order, n):
    """Pairs (finder, partner) -> rows of the smaller original index (CSR ``rows``, ``pj``)."""
    m = partners.shape[0]
    rows = np.zeros(n + 1, dtype=np.int64)
    for q in range(n):
        f = order[q]
        for p in range(offsets[q], offsets[q + 1]):
            a = partners[p]
            if f < a:
                a = f
            rows[a + 1] += 1
    for a in range(n):
        rows[a + 1] += rows[a]
    fill = rows[:-1].copy()
    pj = np.empty(m, dtype=np.int64)
    for q in range(n):
        f = order[q]
        for p in range(offsets[q], offsets[q + 1]):
            a = partners[p]
            b = f
            if f < a:
                b = a
                a = f
            pj[fill[a]] = b
            fill[a] += 1
    return rows, pj


@pjit
def _sort_rows(rows, pj, pi):
    n = rows.shape[0] - 1
    for a in prange(n):
        s = rows[a]
        e = rows[a + 1]
        if e - s > 32:
            pj[s:e].sort()
        else:
            # Insertion sort: rows are short, and this allocates nothing.
            for p in range(s + 1, e):
                v = pj[p]
                k = p - 1
                while k >= s and pj[k] > v:
                    pj[k + 1] = pj[k]
                    k -= 1
                pj[k + 1] = v
        for p in range(s, e):
            pi[p] = a


def _choose_cell(lo, hi, radius, factor, skin, n):
    """Cell size minimising an estimate of the work: candidates scanned plus cells visited."""
    span = np.maximum(hi - lo, 0.0)
    reach = 2.0 * factor * radius + skin
    rmax_reach = float(reach.max())
    tiny = max(float(span.max()) * 1e-9, 1e-300)
    if rmax_reach <= tiny:
        # Only coincident points can pair: any cell size works, make cells ~ one per sphere.
        vol = float(np.prod(np.maximum(span, tiny)))
        return max(portable.cbrt_(vol / max(n, 1)), tiny)
    sample = reach if n <= 20000 else reach[:: max(1, n // 20000)]
    quantiles = np.quantile(sample, [0.5, 0.75, 0.9, 0.97])
    candidates = sorted({float(q) for q in quantiles} | {rmax_reach, 0.5 * rmax_reach, rmax_reach / 3.0})
    max_cells = _MAX_CELLS_PER_ELEMENT * n + _MAX_CELLS_MIN
    best_h, best_cost = rmax_reach, np.inf
    for h in candidates:
        if h <= tiny:
            continue
        dims = np.floor(span / h) + 1.0
        ncell = float(np.prod(dims))
        if ncell > max_cells:
            continue
        per_cell = n / ncell
        cells_scanned = np.prod(np.minimum(2.0 * sample[:, None] / h + 1.0, dims[None, :]), axis=1)
        cost = n * float(np.mean(cells_scanned)) * (1.0 + per_cell) + ncell
        if cost < best_cost:
            best_h, best_cost = h, cost
    # A sparse cloud may exceed the cell budget even at the largest reach: widen the cells.
    while float(np.prod(np.floor(span / best_h) + 1.0)) > max_cells:
        best_h *= 1.5
    return best_h


def cell_size(pos, radius, factor: float = 1.0, skin: float = 0.0) -> float:
    """The cell size :func:`find_pairs` would choose for these spheres [m]."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    return float(_choose_cell(pos.min(axis=0), pos.max(axis=0), radius, float(factor),
                              float(skin), len(radius)))


def find_pairs(pos, radius, factor: float = 1.0, skin: float = 0.0, cell: float = 0.0):
    """All pairs ``i < j`` with ``|x_j - x_i| <= factor (r_i + r_j) + skin``.

    pos: (n, 3) float [m]; radius: (n,) float >= 0 [m]; factor >= 0; skin >= 0 [m];
    cell [m]: a cell size to use (e.g. the one of an earlier search of the same spheres, see
    :func:`cell_size`) instead of choosing one, unless it gives too many cells; any size gives
    the same pairs, only the speed depends on it.  Returns ``(i, j)``, two int64 arrays sorted lexicographically by
    ``(i, j)``.
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"find_pairs: pos must have shape (n, 3), got {pos.shape}")
    n = pos.shape[0]
    if radius.shape != (n,):
        raise ValueError(f"find_pairs: radius must have shape ({n},), got {radius.shape}")
    factor = float(factor)
    skin = float(skin)
    if not (np.isfinite(factor) and factor >= 0.0 and np.isfinite(skin) and skin >= 0.0):
        raise ValueError(f"find_pairs: factor and skin must be finite and >= 0, got {factor}, {skin}")
    empty = np.empty(0, dtype=np.int64)
    if n < 2:
        return empty, empty.copy()
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(radius)) and radius.min() >= 0.0):
        raise ValueError("find_pairs: positions and radii must be finite, radii >= 0")
    lo = pos.min(axis=0)
    hi = pos.max(axis=0)
    h = float(cell)
    if not (h > 0.0 and float(np.prod(np.floor((hi - lo) / h) + 1.0))
            <= _MAX_CELLS_PER_ELEMENT * n + _MAX_CELLS_MIN):
        h = _choose_cell(lo, hi, radius, factor, skin, n)
    dims = (np.floor((hi - lo) / h) + 1.0).astype(np.int64)
    dims = np.maximum(dims, 1)
    inv_h = 1.0 / h
    cell = np.empty(n, dtype=np.int64)
    _cell_index_par(pos, lo, np.full(3, h), dims, cell)
    start, order = _bin_cells(cell, int(np.prod(dims)))
    spos = pos[order]
    srad = radius[order]
    offsets = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int64)
    _scan(spos, srad, order, factor, skin, lo, inv_h, dims, start, offsets, dummy, False)
    np.cumsum(offsets, out=offsets)
    partners = np.empty(offsets[-1], dtype=np.int64)
    _scan(spos, srad, order, factor, skin, lo, inv_h, dims, start, offsets, partners, True)
    rows, pj = _transpose(offsets, partners, order, n)
    pi = np.empty_like(pj)
    _sort_rows(rows, pj, pi)
    return pi, pj


@njit
def _spread_bits(v):
    # Interleave the 21 low bits of v with two zero bits each (3-D Morton code).
    v = v & 0x1FFFFF
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@njit
def _morton_codes(pos, lo, scale):
    n = pos.shape[0]
    code = np.empty(n, dtype=np.int64)
    top = (1 << 21) - 1
    for i in range(n):
        c = np.int64(0)
        for a in range(3):
            q = int((pos[i, a] - lo[a]) * scale)
            if q < 0:
                q = 0
            elif q > top:
                q = top
            c |= _spread_bits(np.int64(q)) << a
        code[i] = c
    return code


def morton_order(pos) -> np.ndarray:
    """Permutation (int64) putting the points in Z-order (Morton curve, 21 bits per axis over
    the bounding cube).  Ties keep index order, so the permutation is deterministic."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"morton_order: pos must have shape (n, 3), got {pos.shape}")
    n = pos.shape[0]
    if n == 0:
        return np.empty(0, dtype=np.int64)
    lo = pos.min(axis=0)
    span = float((pos.max(axis=0) - lo).max())
    scale = ((1 << 21) - 1) / span if span > 0.0 else 0.0
    code = _morton_codes(pos, lo, scale)
    return np.argsort(code, kind="stable").astype(np.int64)


# --- full neighbour rows (the growth's Verlet list) ----------------------------------------


@njit
def _gap(x, lo, hi, margin):
    """Distance from x to the interval [lo, hi], less a margin (0 inside or nearly inside)."""
    if x < lo:
        g = lo - x - margin
    elif x > hi:
        g = x - hi - margin
    else:
        return 0.0
    return g if g > 0.0 else 0.0


# Spheres per task of the row scan: each task owns a scratch row for the sort.
_ROW_BLOCK = 256


@pjit
def _scan_rows(spos, srad, order, rmax, factor, skin, origin, h, dims, start, first, cap, nbr, count):
    """Every sphere finds *all* its partners (the full, symmetric list): the sphere in sorted
    slot q (original index i = order[q]) writes them into ``nbr[first[i]:first[i] + cap[i]]``
    and their number into ``count[i]``; a row that fits (count <= cap) is sorted.  A row that
    does not fit is counted only (cap = 0: a counting pass).  The pair test is the one of
    :func:`_scan` (``d^2 <= (factor (r_i + r_j) + skin)^2``, symmetric in i and j to the bit),
    so the rows hold exactly the pairs of :func:`find_pairs`.  Cells are ``h[0] x h[1] x
    h[2]``; a row of cells along x whose (y, z) distance exceeds the reach is skipped, the
    others are scanned over the x extent of the reach's circle at that distance."""
    n = spos.shape[0]
    nblock = (n + _ROW_BLOCK - 1) // _ROW_BLOCK
    for blk in prange(nblock):
        q0 = blk * _ROW_BLOCK
        q1 = min(n, q0 + _ROW_BLOCK)
        width = 1
        for q in range(q0, q1):
            width = max(width, cap[order[q]])
        scratch = np.empty(width, dtype=nbr.dtype)
        for q in range(q0, q1):
            _scan_row(spos, srad, order, rmax, factor, skin, origin, h, dims, start, first, cap,
                      nbr, count, q, scratch)


@njit_inline
def _scan_row(spos, srad, order, rmax, factor, skin, origin, h, dims, start, first, cap, nbr, count, q, scratch):
    """The row of the sphere in sorted slot q (see :func:`_scan_rows`)."""
    i = order[q]
    ri = srad[q]
    xi = spos[q, 0]
    yi = spos[q, 1]
    zi = spos[q, 2]
    e = (factor * (ri + rmax) + skin) * (1.0 + 1e-9) + 1e-300
    e2 = e * e
    y0, y1 = _scan_range(yi, e, origin[1], 1.0 / h[1], dims[1])
    z0, z1 = _scan_range(zi, e, origin[2], 1.0 / h[2], dims[2])
    # A point's cell is floor((x - origin) / h), a few ulps from the exact one: margins.
    my = 1e-9 * h[1] + 1e-15 * (abs(yi) + abs(origin[1]) + e)
    mz = 1e-9 * h[2] + 1e-15 * (abs(zi) + abs(origin[2]) + e)
    s = first[i]
    k = s
    end = k + cap[i]
    self_slot = np.uint64(q)
    # Branch-free tests (a candidate is a pair about one time in five: a branch on it is
    # mispredicted often); every candidate's slot is written at the row's next free place,
    # which advances only past a pair and is never written beyond the row's end.  Unsigned
    # indices: no negative-index wrap-around on every access of this innermost loop.
    for cz in range(z0, z1 + 1):
        gz = _gap(zi, origin[2] + cz * h[2], origin[2] + (cz + 1) * h[2], mz)
        for cy in range(y0, y1 + 1):
            gy = _gap(yi, origin[1] + cy * h[1], origin[1] + (cy + 1) * h[1], my)
            r2 = gy * gy + gz * gz
            if r2 > e2:
                continue
            w = np.sqrt(e2 - r2) * (1.0 + 1e-9) + 1e-9 * h[0]
            x0, x1 = _scan_range(xi, w, origin[0], 1.0 / h[0], dims[0])
            row = (cz * dims[1] + cy) * dims[0]
            for p in range(np.uint64(start[row + x0]), np.uint64(start[row + x1 + 1])):
                dx = spos[p, 0] - xi
                dy = spos[p, 1] - yi
                dz = spos[p, 2] - zi
                d2 = dx * dx + dy * dy + dz * dz
                cut = factor * (ri + srad[p]) + skin
                hit = (d2 <= cut * cut) & (p != self_slot)
                if k < end:
                    nbr[np.uint64(k)] = p
                k += hit
    c = k - s
    count[i] = c
    if k <= end:
        # Slots to indices, then sorted by rank (the partners are distinct): a branch-free
        # count per entry instead of an insertion sort's unpredictable branches.
        for m in range(c):
            scratch[m] = order[nbr[s + m]]
        for m in range(c):
            v = scratch[m]
            rank = 0
            for l in range(c):
                rank += scratch[l] < v
            nbr[s + rank] = v


@pjit
def _cell_index_par(pos, origin, h, dims, cell):
    for i in prange(pos.shape[0]):
        c = 0
        for a in range(2, -1, -1):
            k = int(np.floor((pos[i, a] - origin[a]) * (1.0 / h[a])))
            if k < 0:
                k = 0
            elif k >= dims[a]:
                k = dims[a] - 1
            c = c * dims[a] + k
        cell[i] = c


@njit
def _bounds(pos):
    """(lo, hi): the bounding box, as pos.min(axis=0), pos.max(axis=0) (which stride)."""
    lo = pos[0].copy()
    hi = pos[0].copy()
    for i in range(1, pos.shape[0]):
        for a in range(3):
            v = pos[i, a]
            if v < lo[a]:
                lo[a] = v
            if v > hi[a]:
                hi[a] = v
    return lo, hi


@pjit
def _gather(pos, radius, order, spos, srad):
    for q in prange(order.shape[0]):
        i = order[q]
        spos[q, 0] = pos[i, 0]
        spos[q, 1] = pos[i, 1]
        spos[q, 2] = pos[i, 2]
        srad[q] = radius[i]


# the rows' cells, as fractions of the widest reach along x, y, z
_ROW_CELL_FRACTIONS = (0.25, 1.0, 1.0)


class RowBuilder:
    """Builds the full neighbour rows of :func:`find_pairs`' pairs again and again for spheres
    that move a little between builds (the growth's Verlet list).  ``build(pos, radius,
    factor, skin)`` returns ``(begin, end, nbr)``: the partners of sphere a are
    ``nbr[begin[a]:end[a]]``, in increasing order (int32 below 2**31 - 1 spheres).  Each row
    gets room for the partners it had at the last build and a margin, so one scan usually
    fills them; rows that overflow make a second scan.  The arrays returned are work arrays of
    the builder: the next build overwrites them."""

    def __init__(self):
        self.count = None
        self._buffers = {}

    def build(self, pos, radius, factor: float, skin: float):
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        radius = np.ascontiguousarray(radius, dtype=np.float64)
        n = pos.shape[0]
        factor = float(factor)
        skin = float(skin)
        itype = np.int32 if n < 2 ** 31 - 1 else np.int64
        if n < 2:
            z = np.zeros(n, dtype=np.int64)
            return z, z.copy(), np.empty(0, dtype=itype)
        lo, hi = _bounds(pos)
        rmax = float(radius.max())
        reach = 2.0 * factor * rmax + skin
        tiny = max(float((hi - lo).max()) * 1e-9, 1e-300)
        h = np.maximum(np.array(_ROW_CELL_FRACTIONS) * reach, tiny)
        max_cells = _MAX_CELLS_PER_ELEMENT * n + _MAX_CELLS_MIN
        while float(np.prod(np.floor((hi - lo) / h) + 1.0)) > max_cells:
            h *= 1.5
        dims = np.maximum((np.floor((hi - lo) / h) + 1.0).astype(np.int64), 1)
        ncell = int(np.prod(dims))
        # The work arrays are kept from build to build: a fresh array of this size costs a
        # page fault per 4 KiB on its first writes.
        cell = self._buffer("cell", n, np.int64)
        _cell_index_par(pos, lo, h, dims, cell)
        start = self._buffer("start", ncell + 1, np.int64)
        order = self._buffer("order", n, np.int64)
        _bin_cells_into(cell, start, order, self._buffer("fill", ncell, np.int64))
        spos = self._buffer("spos", 3 * n, np.float64).reshape(n, 3)
        srad = self._buffer("srad", n, np.float64)
        _gather(pos, radius, order, spos, srad)
        count = self._buffer("count", n, np.int64)
        cap = self._buffer("cap", n, np.int64)
        first = self._buffer("first", n, np.int64)
        # The room of each row: none (a counting pass) the first time, then the partners of
        # the last build and a margin; rows that outgrow it make a second scan with the
        # exact room (the rows are then contiguous, as neighbour_rows needs).
        mode = _ROOM_NONE if self.count is None or len(self.count) != n else _ROOM_MARGIN
        for _ in range(2):
            total = _room(cap if mode == _ROOM_NONE else self.count, mode, cap, first)
            nbr = self._buffer("nbr", total, itype, spare=0.1)
            _scan_rows(spos, srad, order, rmax, factor, skin, lo, h, dims, start, first, cap, nbr, count)
            if _fits(count, cap):
                break
            mode = _ROOM_EXACT
            self.count = count
        self.count = count.copy()
        end = self._buffer("end", n, np.int64)
        np.add(first, count, out=end)
        return first, end, nbr

    def _buffer(self, name, size, dtype, spare=0.0):
        """A work array of ``size`` elements, the one of the last build when it is large
        enough (``spare``: the share of room added when it is allocated anew)."""
        a = self._buffers.get(name)
        if a is None or a.dtype != dtype or a.size < size:
            a = np.empty(int(size * (1.0 + spare)) + 1, dtype=dtype)
            self._buffers[name] = a
        return a[:size]


_ROOM_NONE = 0
_ROOM_MARGIN = 1
_ROOM_EXACT = 2


@njit
def _room(last, mode, cap, first):
    """Each row's room ``cap`` (none, the partners of ``last`` and a margin, or exactly them)
    and where it starts (``first``); returns the total."""
    n = cap.shape[0]
    total = 0
    for i in range(n):
        c = 0
        if mode == _ROOM_MARGIN:
            c = last[i] + (4 + last[i] // 4)
        elif mode == _ROOM_EXACT:
            c = last[i]
        cap[i] = c
        first[i] = total
        total += c
    return total


@njit
def _fits(count, cap):
    for i in range(count.shape[0]):
        if count[i] > cap[i]:
            return False
    return True


def neighbour_rows(pos, radius, factor: float, skin: float):
    """The full neighbour list of :func:`find_pairs` (both directions), compact: ``(rows,
    nbr)``, the partners of sphere a are ``nbr[rows[a]:rows[a + 1]]`` in increasing order;
    ``rows`` int64, ``nbr`` int32 (int64 above 2**31 - 1 spheres).  Same pairs as
    ``find_pairs(pos, radius, factor, skin)``, built in parallel without a transpose (each
    sphere scans for partners of any size: meant for radius ratios up to a few)."""
    n = len(radius)
    begin, end, nbr = RowBuilder().build(pos, radius, factor, skin)
    rows = np.zeros(n + 1, dtype=np.int64)
    rows[1:] = end
    return rows, nbr
