"""The nested-dissection pair order: groups of one level never share an element."""

import numpy as np

from sdec_cli import partition
from sdec_cli.neighbours import find_pairs


def test_groups_of_a_level_share_no_element_and_cover_every_pair():
    rng = np.random.default_rng(2)
    n = 3000
    pos = rng.uniform(0, 0.03, (n, 3))
    radius = np.full(n, 0.9e-3)
    i, j = find_pairs(pos, radius, 1.0, 0.0)
    leaf = partition.element_leaves(pos)
    assert np.bincount(leaf, minlength=partition.PARTS).min() >= n // partition.PARTS
    order, ptr = partition.group_order(i, j, leaf)
    i, j = i[order], j[order]
    assert ptr[0] == 0 and ptr[-1] == len(i) and np.all(np.diff(ptr) >= 0)
    lp = partition.LEVEL_PTR
    for lev in range(partition.LEVELS):
        owner = np.full(n, -1)
        for g in range(lp[lev], lp[lev + 1]):
            ends = np.unique(np.concatenate([i[ptr[g]:ptr[g + 1]], j[ptr[g]:ptr[g + 1]]]))
            assert np.all(owner[ends] == -1), f"level {lev}: group {g} shares elements"
            owner[ends] = g
    # most pairs are inside a leaf; the serial top level is a small share
    top = ptr[-1] - ptr[lp[-2]]
    assert ptr[lp[1]] > 0.5 * len(i) and top < 0.1 * len(i), (ptr[lp[1]], top, len(i))
    # the order is stable: inside a group, pairs keep their (i, j) order
    for g in range(partition.GROUPS):
        keys = i[ptr[g]:ptr[g + 1]].astype(np.int64) * n + j[ptr[g]:ptr[g + 1]]
        assert np.all(np.diff(keys) > 0)
