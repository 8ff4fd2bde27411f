"""[kernels] Leaves and pair order of the parallel step: scatter inside a leaf, gather across.

The elements are cut into :data:`LEAVES` leaves along the Morton curve of their initial
positions, of equal work (one per element plus one per link end).  A pair whose two elements
lie in one leaf is *interior* to it; a pair across two leaves is *cut* and belongs to the leaf
of its ``i``.  Links (at build) and contacts (at each rebuild) are stored leaf by leaf, each
leaf's interior pairs first, then its cut pairs, keeping their order within each part
(:func:`pair_order`; the checkpoint holds them in this order).

The step kernel (:func:`sdec_cli.kernels.integrate.advance`) computes the pairs leaf by leaf, the
leaves in parallel: an interior pair adds its force straight onto its two elements (only its
own leaf's thread writes them), a cut pair onto its ``i`` (in the same leaf) and into its own
slot, and its ``j`` adds it at the next kick, in the fixed order of :func:`incidence`.  So
every element sums its pair forces in one order whatever the number of threads (its leaf's
links, interior then cut ones, its leaf's contacts likewise, each by pair index, then the cut
links and contacts of other leaves that end on it): the bits do not depend on it, and the
leaves are the unit of parallel work (64 for up to 64 threads; about 38 % of the links are cut
on the 6200-element specimen).  Elements move during a run; that does not
matter, the leaves only have to be fixed.  Imports numba (via ``_jit``), numpy and
:mod:`neighbours`.
"""

from __future__ import annotations

import numpy as np

from sdec_cli._jit import njit
from sdec_cli.kernels.neighbours import morton_order

LEAVES = 64  # fixed, so that the pair order (hence the bits) is the same on every machine


def element_leaves(pos: np.ndarray, weight) -> np.ndarray:
    """Leaf (0 .. LEAVES-1) of each element: consecutive stretches of the Morton order of
    ``pos`` of equal total ``weight`` (integers, one per element)."""
    n = len(pos)
    leaf = np.zeros(n, dtype=np.int32)
    if n:
        order = morton_order(pos)
        w = np.asarray(weight, np.int64)[order]
        before = np.cumsum(w) - w
        leaf[order] = (before * LEAVES // max(int(w.sum()), 1)).astype(np.int32)
    return leaf


def link_weight(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    """Work of each element in the step: 1 plus the number of its link ends."""
    return 1 + np.bincount(i, minlength=n) + np.bincount(j, minlength=n)


def pair_order(i: np.ndarray, j: np.ndarray, leaf: np.ndarray):
    """``(order, ptr, cut)``: the stable permutation putting the pairs in leaf order, the
    pointer (2 LEAVES + 1,) int64 (after it, leaf c's interior pairs are
    ``[ptr[2c], ptr[2c+1])`` and its cut pairs ``[ptr[2c+1], ptr[2c+2])``) and the cut flag
    of each pair after it."""
    la = leaf[np.asarray(i)].astype(np.int64)
    lb = leaf[np.asarray(j)].astype(np.int64)
    key = 2 * la + (la != lb)
    order = np.argsort(key, kind="stable")
    ptr = np.zeros(2 * LEAVES + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=2 * LEAVES), out=ptr[1:])
    return order, ptr, (key[order] & 1).astype(bool)


@njit
def _incidence(j, keep, n):
    ptr = np.zeros(n + 1, np.int64)
    for p in range(j.shape[0]):
        if keep[p]:
            ptr[j[p] + 1] += 1
    for e in range(n):
        ptr[e + 1] += ptr[e]
    fill = ptr[:-1].copy()
    elem = np.empty(ptr[n], np.int32)
    pair = np.empty(ptr[n], np.int32)
    for p in range(j.shape[0]):
        if keep[p]:
            q = fill[j[p]]
            elem[q] = j[p]
            pair[q] = p
            fill[j[p]] += 1
    return ptr, elem, pair


def incidence(j: np.ndarray, n: int, keep):
    """``(ptr, elem, pair)``: the pairs flagged ``keep`` by their element j,
    each element's by increasing pair index: element e's are ``pair[ptr[e]:ptr[e+1]]`` (and
    ``elem`` holds e there); ``ptr`` (n + 1,) int64, ``elem`` and ``pair`` int32 (a counting
    sort)."""
    return _incidence(np.ascontiguousarray(j, np.int64), np.asarray(keep, bool), int(n))


def leaf_split(i: np.ndarray, j: np.ndarray, leaf: np.ndarray, n: int):
    """``(order, (ranges, ptr, elem, pair))``: :func:`pair_order` of the pairs, and after it
    the leaf ranges and the :func:`incidence` of the cut pairs (what the step kernel needs)."""
    order, ranges, cut = pair_order(i, j, leaf)
    return order, (ranges, *incidence(np.asarray(j)[order], n, cut))
