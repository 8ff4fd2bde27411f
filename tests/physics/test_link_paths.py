"""The two codings of the link law cannot drift apart: the vectorised common case
(forces.link_block) against the whole law (forces.link_one), link for link, to the bit.

Random states cover every branch of the law: elastic in tension and compression, unloading
(alpha = 2), softening and its secant, rupture in tension and in shear (shear fracture energy),
the contact of a broken link (touching and open), sliding on the Mohr-Coulomb limit, glued
platen links.  Wherever link_block says a link is in its common case, its numbers must be the
bits link_one gives and link_one must change nothing else of the link; and the common case
must really be taken (else the vectorised pass would be dead weight and this test empty).
"""

import math
from types import SimpleNamespace

import numba
import numpy as np
import pytest

from sdec_cli.kernels import forces
from sdec_cli.deck import parse_deck
from sdec_cli.kernels.laws import BROKEN, INTACT, SOFTENING
from sdec_cli.simulation import build

B = forces.BLOCK


@numba.njit
def _blocks(pos, vel, dt, L, law):
    """link_block over every link, block by block; returns the (m, rows) buffer contents."""
    m = L.i.shape[0]
    out = np.zeros((m, forces._ROWS))
    buf = np.zeros(B * forces._ROWS)
    fsf = L.fs.reshape(m * 3)
    for l0 in range(0, m, B):
        n = min(B, m - l0)
        forces.link_block(l0, n, buf, pos, vel, dt, L.i, L.j, L.d_eq, L.area, L.state, fsf,
                          L.d_min, L.soft, L.breakable, L.tensile, L.cohesion, L.beta, law)
        for k in range(n):
            for r in range(forces._ROWS):
                out[l0 + k, r] = buf[r * B + k]
    return out


def _random_state(material, seed):
    r = 1e-3
    g = np.stack(np.meshgrid(*(np.arange(7),) * 3, indexing="ij"), -1).reshape(-1, 3) * 2 * r
    n = len(g)
    deck = parse_deck({"material": dict(interaction_range=1.5, unloading_factor=2.0,
                                        **material),
                       "loading": {"damping": 0.0}, "run": {"timestep_safety": 0.5}})
    volume = float(n * 4 / 3 * math.pi * r ** 3) / 0.6
    sim = build(deck, SimpleNamespace(pos=g.astype(float), radius=np.full(n, r),
                                      group=np.zeros(n, np.int8)), volume)
    e, lk = sim.state.elements, sim.state.links
    rng = np.random.default_rng(seed)
    m = lk.m
    kn = sim.law.kappa * lk.area / lk.d_eq
    x_p = lk.tensile * lk.area / kn
    # most elements a little off, some past the peak, some past rupture (x_max)
    u = rng.random(n)
    far = 2.0 * (1.0 + float(np.mean(lk.beta)))
    scale = np.where(u < 0.08, far, np.where(u < 0.2, 1.5, 0.3))[:, None] * x_p.mean()
    e.pos += rng.normal(size=e.pos.shape) * scale
    e.vel[:] = rng.normal(scale=0.05 * x_p.mean() / sim.dt, size=e.vel.shape)
    # each link in one case: 0 sound, 1 compacted (alpha line), 2 softened, 3 broken,
    # 4 loaded in shear far past its limit
    case = rng.integers(0, 5, size=m)
    lk.state[:] = np.select([case == 2, case == 3], [SOFTENING, BROKEN], INTACT)
    lk.soft[:] = np.where(case == 2, x_p * rng.uniform(1.0, 1.5, size=m), 0.0)
    lk.d_min[:] = lk.d_eq - np.where(case == 1, x_p * rng.uniform(0.0, 1.0, size=m), 0.0)
    shear = np.where(case == 4, 2.0, 0.01) * lk.cohesion * lk.area
    lk.fs[:] = rng.normal(size=(m, 3)) * shear[:, None]
    g_shear = sim.law.g_shear
    if g_shear > 0:  # some links close to their shear fracture energy
        lk.slip_work[:] = g_shear * lk.area * rng.uniform(0.5, 1.0, size=m)
    lk.breakable[:] = rng.random(m) < 0.9
    return sim


CASES = {
    "paper": {},
    "fracture energy, shear rupture": dict(softening_law="fracture_energy",
                                           shear_fracture_energy=2e-3),
    "weibull strengths": dict(strength_distribution="weibull", strength_spread=0.3),
}


@pytest.mark.parametrize("material", CASES.values(), ids=CASES.keys())
@pytest.mark.parametrize("seed", [1, 2])
def test_link_block_gives_the_bits_of_link_one_wherever_it_says_so(material, seed):
    sim = _random_state(material, seed)
    b, links, _, _ = sim.kernel_args()
    before = links._make(np.copy(x) for x in links)
    buf = _blocks(b.pos, b.vel, sim.dt, links, sim.law)
    ref = links._make(np.copy(x) for x in links)
    broke = forces.link_forces(b, ref, sim.dt, sim.law, 5)
    ok = buf[:, forces._OK] != 0.0
    assert set(np.unique(buf[:, forces._OK])) <= {0.0, 1.0}
    # where the block says "common case": the same bits, and nothing else of the link changed
    for row, name in ((forces._FN, "fn"), (forces._DM, "d_min")):
        got, want = buf[ok, row], getattr(ref, name)[ok]
        assert np.array_equal(got.view(np.int64), want.view(np.int64)), name
    for k, row in enumerate((forces._F0, forces._F1, forces._F2)):
        assert np.array_equal(buf[ok, row].view(np.int64), ref.fs[ok, k].view(np.int64))
    for k, row in enumerate((forces._V0, forces._V1, forces._V2)):
        assert np.array_equal(buf[ok, row].view(np.int64), ref.fvec[ok, k].view(np.int64))
    for name in ("state", "soft", "slip_work", "rupture_work", "broken_step", "rupture_mode"):
        assert np.array_equal(getattr(ref, name)[ok], getattr(before, name)[ok]), name
    # every branch of the law was there (classified by what link_one did)
    was, now = before.state, ref.state
    glued = ~before.breakable
    p = sim.state.elements.pos
    d = np.sqrt(np.sum((p[before.j] - p[before.i]) ** 2, axis=1))
    broke_now = (was != BROKEN) & (now == BROKEN)
    cases = {
        "glued": glued,
        "compression": ~glued & (was != BROKEN) & (ref.fn > 0),
        "elastic tension": ~glued & (was == INTACT) & (now == INTACT) & (ref.fn < 0),
        "unloading line": ~glued & (was != BROKEN) & (ref.fn > 0) & (ref.d_min < d),
        "softening envelope": ~glued & (ref.soft > before.soft),
        "secant": ~glued & (was == SOFTENING) & (now == SOFTENING) & (ref.fn < 0)
        & (ref.soft == before.soft),
        "rupture in tension": broke_now & (ref.rupture_mode == 1),
        "rupture in shear": broke_now & (ref.rupture_mode == 2),
        "contact of a broken link": ~glued & (was == BROKEN) & (ref.fn > 0),
        "open broken link": ~glued & (was == BROKEN) & (ref.fn == 0),
        "sliding": ~glued & (ref.slip_work > before.slip_work) & (was != BROKEN),
    }
    missing = [k for k, v in cases.items() if not v.any()]
    assert not missing, missing
    assert broke == int(broke_now.sum()) > 0
    # the common case is taken: every glued link, most links on their elastic lines
    assert ok[glued].all()
    elastic = cases["compression"] | cases["elastic tension"]
    elastic &= ~cases["sliding"] & ~broke_now & (now == was) & (ref.soft == before.soft)
    assert ok[elastic].mean() > 0.9
    # and never where the law does something else
    assert not ok[broke_now | cases["softening envelope"] | (was == BROKEN) & ~glued].any()
    assert not ok[cases["sliding"]].any()


def test_a_link_of_another_law_is_never_taken_as_the_papers():
    """The law-id switch (forces.link_law): with every link in the block's common case, the
    links given a law id that no law has yet are left as they were by the step's link pass
    and by the scalar reference, the others get their force."""
    from sdec_cli.kernels import partition
    from sdec_cli.state import LAWS, shortcuts

    sim = _random_state({}, 3)
    lk = sim.state.links
    lk.state[:] = INTACT
    lk.soft[:] = 0.0
    lk.fs[:] = 0.0
    other = np.zeros(lk.m, bool)
    other[::3] = True
    lk.law_id[other] = len(LAWS)
    sim.law = sim.law._replace(**shortcuts(lk))
    assert not sim.law.paper_only
    b, links, _, g = sim.kernel_args()
    before = links._make(np.copy(x) for x in links)
    buf = _blocks(b.pos, b.vel, sim.dt, links, sim.law)
    assert (buf[other, forces._OK] != 0).mean() > 0.5  # the block alone would take them
    ref = links._make(np.copy(x) for x in links)
    forces.link_forces(b, ref, sim.dt, sim.law, 5)
    fast = b._replace(leaf_force=np.zeros_like(b.leaf_force))
    # the step's pass of a mixed state (integrate.variant: the marker `mixed`)
    forces.law_leaves(0, partition.LEAVES, g.links, fast, links, sim.dt, sim.law, 5)
    for got in (ref, links):
        for name in ("fn", "fs", "fvec", "d_min", "state", "soft"):
            a, w = getattr(got, name), getattr(before, name)
            assert np.array_equal(a[other], w[other]), name
        assert np.any(got.fvec[~other] != before.fvec[~other], axis=1).mean() > 0.5
    for name in links._fields:  # the scalar pass of a mixed state gives the reference's bits
        assert np.array_equal(getattr(links, name), getattr(ref, name)), name
