"""The packing: quality measured on real specimens, containment, determinism, files, errors."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sdec_cli.kernels import grow
from sdec_cli.errors import DeckError, PackingError
from sdec_cli.kernels.neighbours import find_pairs
from sdec_cli.specimen.files import read_packing_h5, write_histogram_csv, write_packing_h5, \
    write_packing_vtu
from sdec_cli.specimen.geometry import Packing, mean_element_volume, specimen_section, \
    specimen_volume
from sdec_cli.specimen.growth import build_packing
from sdec_cli.specimen.quality import bond_order, packing_quality


def spec(**kw):
    d = dict(shape="cylinder", diameter=0.016, width=None, depth=None, height=0.032,
             radius_min=0.5e-3, radius_max=1.0e-3, size_law="uniform", elements=2000, compacity=0.605)
    d.update(kw)
    return SimpleNamespace(**d)


TINY = dict(diameter=0.008, height=0.012, elements=300, compacity=0.55)
BOX = dict(shape="box", diameter=None, width=0.010, depth=0.008, height=0.010, elements=400, compacity=0.55)
HOPKINSON = dict(diameter=0.036, height=0.036, elements=6200, radius_min=0.45e-3, radius_max=2.35e-3,
                 size_law="fuller", compacity=0.64)


@pytest.fixture(scope="module")
def tiny():
    return build_packing(spec(**TINY), seed=1)


@pytest.fixture(scope="module")
def c2000():
    return build_packing(spec(), seed=1)


def check_container(p, s, tol=1e-3):
    """Every specimen element inside its container, platens where they belong."""
    sel = p.group == 0
    pos, r = p.pos[sel], p.radius[sel]
    rmean = r.mean()
    if s.shape == "cylinder":
        assert np.all(np.hypot(pos[:, 0], pos[:, 1]) + r <= s.diameter / 2 + tol * rmean)
    else:
        assert np.all(np.abs(pos[:, 0]) + r <= s.width / 2 + tol * rmean)
        assert np.all(np.abs(pos[:, 1]) + r <= s.depth / 2 + tol * rmean)
    assert np.all(pos[:, 2] - r >= -tol * rmean)
    assert np.all(pos[:, 2] + r <= s.height + tol * rmean)
    # Order: specimen, bottom platen, top platen; platens tangent to the faces.
    g = p.group
    assert g.dtype == np.int8
    assert np.all(np.diff(g) >= 0) and set(np.unique(g)) == {0, 1, 2}
    rp = r.mean()
    np.testing.assert_allclose(p.radius[g > 0], rp)
    np.testing.assert_allclose(p.pos[g == 1, 2], -rp)
    np.testing.assert_allclose(p.pos[g == 2, 2], s.height + rp)


def check_no_overlap(p, tol=1e-3):
    i, j = find_pairs(p.pos, p.radius, 1.0, 0.0)
    d = np.linalg.norm(p.pos[j] - p.pos[i], axis=1)
    ov = p.radius[i] + p.radius[j] - d
    spec_pair = (p.group[i] == 0) | (p.group[j] == 0)
    assert np.all(ov[spec_pair] <= tol * p.radius[p.group == 0].mean())
    assert p.quality["overlap_max_rel"] <= tol


def test_tiny_quality(tiny):
    s = spec(**TINY)
    q = tiny.quality
    assert q["elements"] == 300
    check_container(tiny, s)
    check_no_overlap(tiny)
    assert q["compacity_global"] == pytest.approx(0.55, rel=1e-9)
    assert q["q6"] < 0.1
    for k in (1, 2, 3):
        assert abs(q[f"fabric_{k}"] - 1 / 3) < 0.05
    assert q["container_excess_rel"] <= 1e-3
    assert 0.58 < q["compacity_interior"] < 0.70
    assert q["coordination_gamma"] > 8


def test_2000_element_cylinder_quality(c2000):
    """SPEC section 2 targets: interior compacity >= 0.64 (radius ratio 2), no lattice left,
    isotropic contact fabric, overlaps <= 1e-3 mean radius, all inside the container."""
    s = spec()
    q = c2000.quality
    check_container(c2000, s)
    check_no_overlap(c2000)
    assert q["elements"] == 2000
    assert q["compacity_global"] == pytest.approx(0.605, rel=1e-9)
    assert q["compacity_interior"] >= 0.64
    assert q["q6"] < 0.1
    for k in (1, 2, 3):
        assert abs(q[f"fabric_{k}"] - 1 / 3) <= 0.03
        assert abs(q[f"fabric_contact_{k}"] - 1 / 3) <= 0.03
    assert 10.0 < q["coordination_gamma"] < 14.0
    assert 12.0 < q["coordination_gamma_interior"] < 14.5
    assert 5.0 < q["coordination_contact_interior"] < 7.0
    # The drawn radii times a common factor: range close to the deck's.
    assert q["radius_min"] == pytest.approx(0.5e-3 * q["radius_scale"], rel=1e-3)
    assert q["radius_max"] == pytest.approx(1.0e-3 * q["radius_scale"], rel=1e-3)
    assert abs(q["radius_scale"] - 1.0) < 0.01
    h = c2000.histogram
    assert h.shape[1] == 3 and h[:, 2].sum() == 2000


def test_hopkinson_specimen_fuller():
    s = spec(**HOPKINSON)
    p = build_packing(s, seed=1)
    q = p.quality
    check_container(p, s)
    check_no_overlap(p)
    assert q["elements"] == 6200
    assert q["compacity_interior"] >= 0.65
    assert q["q6"] < 0.05
    for k in (1, 2, 3):
        assert abs(q[f"fabric_{k}"] - 1 / 3) <= 0.03
    # Fuller: many small, few large (number-weighted density ~ r^-3.5).
    r = p.radius[p.group == 0]
    mid = 0.5 * (r.min() + r.max())
    assert np.sum(r < mid) > 8 * np.sum(r >= mid)


def test_box_shape():
    s = spec(**BOX)
    p = build_packing(s, seed=3)
    check_container(p, s)
    check_no_overlap(p)
    q = p.quality
    assert q["compacity_global"] == pytest.approx(0.55, rel=1e-9)
    assert q["q6"] < 0.1
    assert specimen_section(s) == pytest.approx(0.010 * 0.008)
    assert specimen_volume(s) == pytest.approx(0.010 * 0.008 * 0.010)
    # The platen layers cover the rectangular face.
    bottom = p.pos[p.group == 1]
    assert bottom[:, 0].min() < -0.004 and bottom[:, 0].max() > 0.004
    assert bottom[:, 1].min() < -0.003 and bottom[:, 1].max() > 0.003


def test_same_seed_bit_identical_other_seed_differs(tiny):
    again = build_packing(spec(**TINY), seed=1)
    for name in ("pos", "radius", "group", "histogram"):
        a, b = getattr(tiny, name), getattr(again, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    assert tiny.quality == again.quality
    other = build_packing(spec(**TINY), seed=2)
    assert other.pos.shape != tiny.pos.shape or not np.array_equal(other.pos, tiny.pos)
    assert abs(other.quality["compacity_interior"] - tiny.quality["compacity_interior"]) < 0.03
    assert other.quality["q6"] < 0.1


def test_count_from_sizes_keeps_the_deck_radii():
    s = spec(**dict(TINY, elements=0, size_law="fuller", radius_min=0.3e-3, radius_max=0.9e-3))
    vol = specimen_volume(s)
    n = round(0.55 * vol / mean_element_volume("fuller", 0.3e-3, 0.9e-3))
    p = build_packing(s, seed=4)
    assert p.quality["elements"] == n
    assert abs(p.quality["radius_scale"] - 1.0) < 0.01
    assert p.quality["radius_min"] >= 0.3e-3 * 0.99 and p.quality["radius_max"] <= 0.9e-3 * 1.01


@pytest.mark.parametrize("law", ["uniform", "fuller"])
def test_mean_element_volume_matches_sampling(law):
    from sdec_cli.specimen.geometry import _inverse_cdf

    u = (np.arange(200000) + 0.5) / 200000
    r = _inverse_cdf(law, 0.45e-3, 2.35e-3, u)
    assert np.all(np.diff(r) > 0) and r[0] >= 0.45e-3 and r[-1] <= 2.35e-3
    assert mean_element_volume(law, 0.45e-3, 2.35e-3) == pytest.approx(np.mean(4 / 3 * np.pi * r ** 3), rel=1e-3)
    if law == "fuller":
        # Volume passing ~ sqrt(d / d_max): half the volume below d_max / 4 (here, with d_min > 0,
        # the truncated law puts it at (sqrt(r_min) + sqrt(r_max))^2 / 4 instead).
        v = r ** 3
        cum = np.cumsum(v) / v.sum()
        r_half = r[np.searchsorted(cum, 0.5)]
        assert r_half == pytest.approx((math.sqrt(0.45e-3) + math.sqrt(2.35e-3)) ** 2 / 4, rel=0.01)


def test_bond_order_fcc_and_random():
    # FCC's 12 nearest-neighbour directions: Q6 = 0.5745.
    nn = np.array([[1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0], [1, 0, 1], [1, 0, -1],
                   [-1, 0, 1], [-1, 0, -1], [0, 1, 1], [0, 1, -1], [0, -1, 1], [0, -1, -1]], float)
    nn /= np.linalg.norm(nn, axis=1)[:, None]
    assert bond_order(nn) == pytest.approx(0.5745, abs=1e-3)
    # Against the addition theorem: Q6^2 = mean over bond pairs of P6(cos).
    rng = np.random.default_rng(0)
    v = rng.normal(size=(300, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    c = np.clip(v @ v.T, -1, 1)
    p6 = (231 * c ** 6 - 315 * c ** 4 + 105 * c ** 2 - 5) / 16
    assert bond_order(v) == pytest.approx(math.sqrt(p6.mean()), rel=1e-9)
    assert bond_order(v) < 0.15


def test_region_volume_exact_and_cut():
    pos = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 0.3]])
    r = np.array([1.0, 1.0])
    # Box |x|,|y| <= 10, z in [0, 10]: sphere 0 inside (exact), sphere 1 cut by z = 0.
    v = grow.region_volume(pos, r, grow.SHAPE_BOX, 10.0, 10.0, 0.0, 10.0, 24)
    h = 1.3  # cap height above the plane
    cap = math.pi * h * h * (3 - h) / 3
    assert v == pytest.approx(4 / 3 * math.pi + cap, rel=1e-4)


def test_quality_on_given_arrays(tiny):
    s = spec(**TINY)
    q = packing_quality(tiny.pos, tiny.radius, tiny.group, s, 1.55)
    assert q["gamma"] == 1.55
    assert q["coordination_gamma"] > tiny.quality["coordination_gamma"]
    assert q["compacity_global"] == tiny.quality["compacity_global"]


def test_h5_round_trip_and_views(tiny, tmp_path):
    path = tmp_path / "packing.h5"
    write_packing_h5(path, tiny)
    back = read_packing_h5(path)
    assert isinstance(back, Packing)
    for name in ("pos", "radius", "group", "histogram"):
        assert getattr(back, name).tobytes() == getattr(tiny, name).tobytes()
    assert back.seed == tiny.seed
    assert back.specimen == tiny.specimen
    assert back.quality == tiny.quality
    assert all(type(v) in (int, float, str) for v in back.quality.values())

    import meshio

    write_packing_vtu(tmp_path / "packing.vtu", tiny)
    mesh = meshio.read(tmp_path / "packing.vtu")
    np.testing.assert_array_equal(mesh.points, tiny.pos)
    np.testing.assert_array_equal(mesh.point_data["radius"], tiny.radius)

    write_histogram_csv(tmp_path / "hist.csv", tiny)
    rows = (tmp_path / "hist.csv").read_text().strip().splitlines()
    assert rows[0] == "radius_lower_m,radius_upper_m,count,volume_fraction"
    counts = [int(r.split(",")[2]) for r in rows[1:]]
    fractions = [float(r.split(",")[3]) for r in rows[1:]]
    assert sum(counts) == 300
    assert sum(fractions) == pytest.approx(1.0, abs=1e-4)


def test_bad_packing_files(tmp_path):
    import h5py

    text = tmp_path / "not.h5"
    text.write_text("hello")
    with pytest.raises(DeckError) as e:
        read_packing_h5(text)
    assert e.value.problems[0].key == "specimen.packing_file"
    with pytest.raises(DeckError) as e:
        read_packing_h5(tmp_path / "missing.h5")
    assert e.value.problems[0].key == "specimen.packing_file"
    wrong = tmp_path / "wrong.h5"
    with h5py.File(wrong, "w") as f:
        f["pos"] = np.zeros((5, 2))
        f["radius"] = np.ones(5)
        f["group"] = np.zeros(5, np.int8)
    with pytest.raises(DeckError) as e:
        read_packing_h5(wrong)
    assert e.value.problems[0].key == "specimen.packing_file"
    assert "(n, 3)" in str(e.value)
    with h5py.File(wrong, "w") as f:
        f["pos"] = np.zeros((5, 3))
        f["radius"] = np.ones(4)
        f["group"] = np.zeros(5, np.int8)
    with pytest.raises(DeckError, match="radius"):
        read_packing_h5(wrong)
    with h5py.File(wrong, "w") as f:
        f["pos"] = np.zeros((5, 3))
    with pytest.raises(DeckError, match="missing"):
        read_packing_h5(wrong)


@pytest.mark.parametrize("kw,key", [
    (dict(compacity=0.8), "specimen.compacity"),
    (dict(compacity=0.72), "specimen.compacity"),
    (dict(compacity=0.0), "specimen.compacity"),
    (dict(radius_min=2e-3, radius_max=1e-3), "specimen.radius_min"),
    (dict(radius_max=9e-3, radius_min=8e-3, elements=0), "specimen.radius_max"),
    (dict(elements=1), "specimen.elements"),
    (dict(size_law="gaussian"), "specimen.size_law"),
    (dict(shape="sphere"), "specimen.shape"),
    (dict(diameter=None), "specimen.diameter"),
    (dict(elements=-3), "specimen.elements"),
])
def test_impossible_specimens(kw, key):
    with pytest.raises(PackingError) as e:
        build_packing(spec(**dict(TINY, **kw)), seed=1)
    keys = [p.key for p in e.value.problems]
    assert key in keys
    assert key in str(e.value)


def test_compacity_beyond_reach_is_reported():
    # The tiny cylinder (6 diameters across) jams well below 0.66.
    with pytest.raises(PackingError) as e:
        build_packing(spec(**dict(TINY, compacity=0.66)), seed=1)
    assert e.value.problems[0].key == "specimen.compacity"
    assert "out of reach" in str(e.value)


def test_region_volume_cylinder_against_sampling():
    # A sphere cut by the curved wall and a face at once, against dense Monte Carlo.
    pos = np.array([[0.8, 0.3, 0.2]])
    r = np.array([0.5])
    v = grow.region_volume(pos, r, grow.SHAPE_CYLINDER, 1.0, 1.0, 0.0, 5.0, 32)
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, size=(2_000_000, 3))
    p = p[(p ** 2).sum(1) <= 1.0] * 0.5 + pos[0]
    frac = np.mean((np.hypot(p[:, 0], p[:, 1]) <= 1.0) & (p[:, 2] >= 0.0))
    assert v == pytest.approx(frac * 4 / 3 * np.pi * 0.125, rel=3e-3)
