"""The leaves of the parallel step: a leaf's pairs (interior ones, and the cut ones at their i)
touch only its own elements, the incidence lists every cut pair once in pair order at its j,
the work is spread over 64 threads."""

import numpy as np

from sdec_cli.kernels import integrate, partition
from sdec_cli.kernels.neighbours import find_pairs, morton_order


def packing(n, seed=1):
    """A jittered cubic lattice of n elements in Morton order (as sdec packs them), its pairs
    within R_a + R_b."""
    g = np.stack(np.meshgrid(*[np.arange(int(np.ceil(n ** (1 / 3))))] * 3, indexing="ij"),
                 -1).reshape(-1, 3)
    pos = ((g + np.random.default_rng(seed).uniform(-0.1, 0.1, g.shape)) * 2e-3)[:n]
    pos = pos[morton_order(pos)]
    radius = np.full(n, 1.45e-3)  # face diagonals linked: ~9 pairs per element
    i, j = find_pairs(pos, radius, 1.0, 0.0)
    return pos, i, j


def test_leaves_own_disjoint_elements_and_every_pair_once():
    pos, i, j = packing(3000)
    n = len(pos)
    leaf = partition.element_leaves(pos, partition.link_weight(i, j, n))
    counts = np.bincount(leaf, minlength=partition.LEAVES)
    assert counts.min() > 0 and counts.max() < 2 * n / partition.LEAVES
    order, (ranges, ptr, elem, pair) = partition.leaf_split(i, j, leaf, n)
    i, j = i[order], j[order]
    assert ranges[0] == 0 and ranges[-1] == len(i) and np.all(np.diff(ranges) >= 0)
    cut = np.zeros(len(i), bool)
    for c in range(partition.LEAVES):
        inner = slice(ranges[2 * c], ranges[2 * c + 1])
        across = slice(ranges[2 * c + 1], ranges[2 * c + 2])
        # interior pairs: both ends in leaf c (written by leaf c's thread only)
        assert np.all(leaf[i[inner]] == c) and np.all(leaf[j[inner]] == c)
        # cut pairs: i in leaf c, j elsewhere
        assert np.all(leaf[i[across]] == c) and np.all(leaf[j[across]] != c)
        cut[across] = True
        # the order is stable: inside each part, pairs keep their (i, j) order
        for part in (inner, across):
            keys = i[part].astype(np.int64) * n + j[part]
            assert np.all(np.diff(keys) > 0)
    assert 0.1 < cut.mean() < 0.6, cut.mean()
    # the incidence holds the cut pairs only, each once, at its j
    assert len(pair) == cut.sum() and ptr[-1] == len(pair)
    assert np.array_equal(np.bincount(pair, minlength=len(i)), cut)
    assert np.array_equal(j[pair], elem)


def test_incidence_lists_every_pair_of_an_element_once_in_pair_order():
    rng = np.random.default_rng(4)
    n = 50
    i = rng.integers(0, n, 300)
    j = (i + rng.integers(1, n, 300)) % n
    keep = rng.random(300) < 0.7
    ptr, elem, pair = partition.incidence(j, n, keep)
    assert ptr.shape == (n + 1,) and pair.shape == elem.shape == (keep.sum(),)
    for e in range(n):
        assert np.all(elem[ptr[e]:ptr[e + 1]] == e)
        # the pairs of which e is the j, by increasing index
        np.testing.assert_array_equal(pair[ptr[e]:ptr[e + 1]], np.flatnonzero((j == e) & keep))


def leaves_of(i, j, leaf, n):
    order, (ranges, ptr, elem, pair) = partition.leaf_split(i, j, leaf, n)
    empty = np.zeros(2 * partition.LEAVES + 1, np.int64)
    return integrate.Leaves(ranges, empty, ptr, elem, pair, np.zeros(n + 1, np.int64),
                            elem[:0], pair[:0])


def test_every_parallel_region_is_spread_over_64_threads():
    """On a 6000-element packing each of the step's two parallel regions gives no thread more
    than 1.3 / 64 of its work (the former kernel's 16 leaves gave one thread all the pairs
    across the first cut, 4 % of them, in a region of their own)."""
    pos, i, j = packing(6000)
    n = len(pos)
    assert len(i) > 5 * n
    good = leaves_of(i, j, partition.element_leaves(pos, partition.link_weight(i, j, n)), n)
    for threads in (16, 64):
        shares = integrate.thread_shares(good, threads)
        assert set(shares) == {"elements", "pairs"}
        for region, share in shares.items():
            assert share <= 1.3 / threads, (threads, region, share)
    # the bound can fail: all elements in one leaf put every pair on one thread
    one = leaves_of(i, j, np.zeros(n, np.int32), n)
    assert integrate.thread_shares(one, 64)["pairs"] == 1.0
