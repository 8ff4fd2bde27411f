"""Nested-dissection order of the pairs: a race-free parallel force scatter with serial bits.

The elements are cut into :data:`PARTS` leaves of equal counts along the Morton curve of their
initial positions.  A pair whose elements lie in leaves ``la`` and ``lb`` belongs to level
``L = bit_length(la ^ lb)`` and to group ``la >> L`` of that level: level 0 holds the pairs
inside one leaf, level 1 those joining two sibling leaves, and so on up to the one group of the
pairs that cross the first cut.  Two groups of one level share no element.

Links and contacts are numbered level by level and group by group, keeping their order within
a group.  The step kernel then runs the groups of a level in parallel, each adding the forces of
its links, then of its contacts, straight onto its own elements, with a barrier between levels.
Every element receives its pair forces in the same order whatever the number of threads, so
the sums have the same bits: results do not depend on the thread count.  The serial share is the
top level, the pairs across the first cut (a few per cent).  Elements move during a run; that
does not matter, the leaves only have to be fixed.  Imports numpy and :mod:`neighbours`.
"""

from __future__ import annotations

import numpy as np

from sdec_cli.neighbours import morton_order

PARTS = 16  # leaves; fixed, so that the pair order (hence the bits) is the same on every machine
LEVELS = PARTS.bit_length()  # levels 0 .. log2(PARTS)
_BIT_LENGTH = np.array([int(v).bit_length() for v in range(PARTS)], dtype=np.int64)
# first group of each level, level-major: PARTS groups at level 0, PARTS/2 at level 1, ...
LEVEL_PTR = np.concatenate([[0], np.cumsum([PARTS >> k for k in range(LEVELS)])]).astype(
    np.int64)
GROUPS = int(LEVEL_PTR[-1])


def element_leaves(pos: np.ndarray) -> np.ndarray:
    """Leaf (0 .. PARTS-1) of each element: equal shares of the Morton order of ``pos``."""
    n = len(pos)
    leaf = np.zeros(n, dtype=np.int32)
    if n:
        leaf[morton_order(pos)] = (np.arange(n, dtype=np.int64) * PARTS // n).astype(np.int32)
    return leaf


def pair_groups(i: np.ndarray, j: np.ndarray, leaf: np.ndarray) -> np.ndarray:
    """Group number (level-major) of each pair (i, j)."""
    la = leaf[i].astype(np.int64)
    lb = leaf[j].astype(np.int64)
    level = _BIT_LENGTH[la ^ lb]
    return LEVEL_PTR[level] + (la >> level)


def group_order(i: np.ndarray, j: np.ndarray, leaf: np.ndarray):
    """``(order, ptr)``: the stable permutation putting the pairs in group order, and the
    CSR pointer (GROUPS + 1,) of the pair range of each group after it."""
    gid = pair_groups(np.asarray(i), np.asarray(j), leaf)
    order = np.argsort(gid, kind="stable")
    ptr = np.zeros(GROUPS + 1, dtype=np.int64)
    np.cumsum(np.bincount(gid, minlength=GROUPS), out=ptr[1:])
    return order, ptr
