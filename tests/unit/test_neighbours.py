"""find_pairs and the full rows against a naive O(n^2) numpy reference; morton_order is a permutation."""

import numpy as np
import pytest

from sdec_cli.kernels.neighbours import RowBuilder, find_pairs, morton_order, neighbour_rows


def naive_pairs(pos, radius, factor, skin):
    """Obviously correct: every pair i < j tested on squares, like the kernel."""
    n = len(radius)
    i, j = np.triu_indices(n, 1)
    d2 = ((pos[j] - pos[i]) ** 2).sum(axis=1)
    cut = factor * (radius[i] + radius[j]) + skin
    keep = d2 <= cut * cut
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


def polydisperse(n, ratio, seed, box=1.0, rmax=0.08):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-box, box, size=(n, 3))
    radius = rng.uniform(rmax / ratio, rmax, size=n)
    return pos, radius


def assert_same(got, want):
    assert got[0].dtype == np.int64 and got[1].dtype == np.int64
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


@pytest.mark.parametrize("factor,skin", [(1.0, 0.0), (1.4, 0.0), (1.0, 0.03), (1.55, 0.01), (0.0, 0.1), (3.0, 0.0)])
@pytest.mark.parametrize("ratio", [1.0, 2.0, 5.0])
def test_matches_naive(factor, skin, ratio):
    pos, radius = polydisperse(700, ratio, seed=int(10 * factor + 100 * skin + ratio))
    assert_same(find_pairs(pos, radius, factor, skin), naive_pairs(pos, radius, factor, skin))


def test_dense_fuller_like_ratio_five():
    # Many small, few large (number density ~ r^-3.5), packed densely: every pair must be found.
    rng = np.random.default_rng(7)
    n = 1500
    u = rng.random(n)
    rmin, rmax = 0.01, 0.05
    radius = (rmin ** -2.5 - u * (rmin ** -2.5 - rmax ** -2.5)) ** -0.4
    pos = rng.uniform(0.0, 0.6, size=(n, 3))
    for factor, skin in [(1.0, 0.0), (1.4, 0.0), (1.0, 0.005)]:
        assert_same(find_pairs(pos, radius, factor, skin), naive_pairs(pos, radius, factor, skin))


def test_sorted_unique_and_i_lt_j():
    pos, radius = polydisperse(500, 3.0, seed=3)
    i, j = find_pairs(pos, radius, 1.2, 0.02)
    assert len(i) > 0
    assert np.all(i < j)
    key = i * len(radius) + j
    assert np.all(np.diff(key) > 0)


def test_empty_and_single():
    for n in (0, 1):
        i, j = find_pairs(np.zeros((n, 3)), np.ones(n), 1.0, 0.1)
        assert i.shape == (0,) and j.shape == (0,)
        assert i.dtype == np.int64 and j.dtype == np.int64


def test_two_elements_at_the_cut():
    pos = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    radius = np.array([1.0, 1.0])
    i, j = find_pairs(pos, radius, 1.0, 0.0)  # tangent: D == R_a + R_b counts
    assert list(i) == [0] and list(j) == [1]
    i, j = find_pairs(pos, radius, 0.99, 0.0)
    assert len(i) == 0
    i, j = find_pairs(pos, radius, 0.99, 0.021)
    assert len(i) == 1


def test_equal_radii_and_coincident_points():
    pos = np.zeros((4, 3))
    radius = np.full(4, 0.5)
    i, j = find_pairs(pos, radius, 1.0, 0.0)
    assert list(zip(i, j)) == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    # Zero reach: only coincident points pair.
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    i, j = find_pairs(pos, np.zeros(3), 1.0, 0.0)
    assert list(zip(i, j)) == [(0, 1)]


def test_flat_and_sparse_clouds():
    rng = np.random.default_rng(11)
    # All in a plane, and a sparse cloud (few pairs, a large bounding box).
    pos = np.column_stack([rng.uniform(0, 1, 400), rng.uniform(0, 1, 400), np.zeros(400)])
    radius = rng.uniform(0.01, 0.03, 400)
    assert_same(find_pairs(pos, radius, 1.0, 0.0), naive_pairs(pos, radius, 1.0, 0.0))
    pos = rng.uniform(-1e3, 1e3, size=(300, 3))
    pos[:10] = pos[0] + rng.uniform(-0.01, 0.01, size=(10, 3))
    radius = np.full(300, 0.01)
    assert_same(find_pairs(pos, radius, 1.0, 0.0), naive_pairs(pos, radius, 1.0, 0.0))


def test_deterministic_and_order_independent_of_input_permutation():
    pos, radius = polydisperse(600, 4.0, seed=5)
    a = find_pairs(pos, radius, 1.4, 0.0)
    b = find_pairs(pos.copy(), radius.copy(), 1.4, 0.0)
    assert_same(a, b)
    perm = np.random.default_rng(0).permutation(len(radius))
    inv = np.argsort(perm)
    i, j = find_pairs(pos[perm], radius[perm], 1.4, 0.0)
    # Map back to the original indices: the same set of pairs.
    oi, oj = perm[i], perm[j]
    got = {(min(x, y), max(x, y)) for x, y in zip(oi, oj)}
    assert got == set(zip(*a))
    assert len(inv) == len(radius)


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        find_pairs(np.zeros((3, 2)), np.ones(3))
    with pytest.raises(ValueError):
        find_pairs(np.zeros((3, 3)), np.ones(2))
    with pytest.raises(ValueError):
        find_pairs(np.zeros((3, 3)), np.ones(3), factor=-1.0)
    with pytest.raises(ValueError):
        find_pairs(np.full((3, 3), np.nan), np.ones(3))


def test_morton_order_is_a_stable_permutation_with_locality():
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 1, size=(5000, 3))
    perm = morton_order(pos)
    assert perm.dtype == np.int64
    np.testing.assert_array_equal(np.sort(perm), np.arange(5000))
    np.testing.assert_array_equal(perm, morton_order(pos.copy()))
    # Consecutive points along the curve are much closer than random pairs.
    step = np.linalg.norm(np.diff(pos[perm], axis=0), axis=1).mean()
    rand = np.linalg.norm(np.diff(pos, axis=0), axis=1).mean()
    assert step < 0.25 * rand
    assert morton_order(np.zeros((0, 3))).shape == (0,)
    np.testing.assert_array_equal(morton_order(np.zeros((3, 3))), [0, 1, 2])


# --- the growth's full rows (neighbours.neighbour_rows, RowBuilder) --------------------------


def rows_of(pairs, n):
    """The full rows (both directions, increasing) of pairs i < j, from the naive reference."""
    i, j = pairs
    a = np.concatenate([i, j])
    b = np.concatenate([j, i])
    order = np.lexsort((b, a))
    a, b = a[order], b[order]
    rows = np.zeros(n + 1, dtype=np.int64)
    np.add.at(rows, a + 1, 1)
    return np.cumsum(rows), b


@pytest.mark.parametrize("factor,skin", [(1.0, 0.0), (1.4, 0.0), (1.1, 0.03), (0.0, 0.1), (3.0, 0.0)])
@pytest.mark.parametrize("ratio", [1.0, 2.0, 5.0])
def test_full_rows_match_naive(factor, skin, ratio):
    pos, radius = polydisperse(600, ratio, seed=int(10 * factor + 100 * skin + ratio) + 1)
    rows, nbr = neighbour_rows(pos, radius, factor, skin)
    want_rows, want = rows_of(naive_pairs(pos, radius, factor, skin), len(radius))
    np.testing.assert_array_equal(rows, want_rows)
    np.testing.assert_array_equal(nbr, want)


def test_full_rows_flat_sparse_coincident_and_tiny():
    rng = np.random.default_rng(11)
    flat = np.column_stack([rng.uniform(0, 3, 400), rng.uniform(0, 3, 400), np.zeros(400)])
    sparse = rng.uniform(-1e3, 1e3, size=(300, 3))
    same = np.zeros((5, 3))
    for pos, r in [(flat, np.full(400, 0.1)), (sparse, rng.uniform(1, 40, 300)), (same, np.ones(5)),
                   (np.zeros((1, 3)), np.ones(1)), (np.zeros((0, 3)), np.ones(0))]:
        rows, nbr = neighbour_rows(pos, r, 1.0, 0.05)
        want_rows, want = rows_of(naive_pairs(pos, r, 1.0, 0.05), len(r))
        np.testing.assert_array_equal(rows, want_rows)
        np.testing.assert_array_equal(nbr, want)


def test_row_builder_reuses_room_and_overflows_correctly():
    """Rebuilt after moves (the room of the last build, then rows that outgrow it): every
    build is the naive list; the rows are at ``nbr[begin:end]``."""
    rng = np.random.default_rng(5)
    pos, radius = polydisperse(800, 2.0, seed=9, box=0.6)
    builder = RowBuilder()
    for step, scale in enumerate([0.0, 0.01, 0.3, 0.0]):
        pos = pos + rng.normal(0.0, scale * 0.05, size=pos.shape)
        if step == 2:
            pos *= 0.7  # denser: rows grow beyond the room of the last build
        begin, end, nbr = builder.build(pos, radius, 1.1, 0.02)
        want_rows, want = rows_of(naive_pairs(pos, radius, 1.1, 0.02), len(radius))
        np.testing.assert_array_equal(end - begin, np.diff(want_rows))
        got = np.concatenate([nbr[b:e] for b, e in zip(begin, end)])
        np.testing.assert_array_equal(got, want)
