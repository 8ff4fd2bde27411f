"""The whole engine: free flight, energy conservation, wave speed, element stress, moduli."""

import hashlib
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sdec_cli.kernels import forces, integrate
from sdec_cli.deck import parse_deck
from sdec_cli.observables import element_stress, energies, kinetic_energy
from sdec_cli.simulation import build


def digest(arrays: dict) -> str:
    """sha256 of named arrays in key order: the bits of a state (the thread-count tests)."""
    h = hashlib.sha256()
    for key in sorted(arrays):
        h.update(key.encode() + np.ascontiguousarray(arrays[key]).tobytes())
    return h.hexdigest()

STRONG = {"tensile_strength": 1e15, "cohesion": 1e15}


def make_sim(pos, radius, group, material=None, volume=None, damping=0.0, safety=0.5):
    deck = parse_deck({"material": dict(material or {}),
                       "loading": {"damping": damping},
                       "run": {"timestep_safety": safety}})
    pos = np.asarray(pos, float)
    radius = np.asarray(radius, float)
    group = np.asarray(group, np.int8)
    if volume is None:
        volume = float(np.sum(4 / 3 * np.pi * radius[group == 0] ** 3)) / 0.6
    return build(deck, SimpleNamespace(pos=pos, radius=radius, group=group), volume)


def cubic_lattice(nx, ny, nz, r):
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    return g.reshape(-1, 3) * 2.0 * r


def test_free_element_keeps_its_velocity():
    r = 1e-3
    pos = [[0, 0, 0], [0.1, 0, 0]]  # far apart: no link, no contact
    sim = make_sim(pos, [r, r], [0, 0])
    assert sim.state.links.m == 0
    v = np.array([[1.5, -0.5, 0.25], [0.0, 0.0, -2.0]])
    sim.state.elements.vel[:] = v
    x0 = sim.state.elements.pos.copy()
    sim.advance(1000)
    np.testing.assert_array_equal(sim.state.elements.vel, v)
    np.testing.assert_allclose(sim.state.elements.pos, x0 + 1000 * sim.dt * v, rtol=1e-12)


def test_undamped_energy_drift_is_small():
    """A vibrating bonded block (a smooth initial velocity field), no damping: E_kin + E_el
    constant."""
    r = 0.5e-3
    rng = np.random.default_rng(7)
    pos = cubic_lattice(6, 6, 6, r) + rng.uniform(-0.05 * r, 0.05 * r, (216, 3))
    radius = r * rng.uniform(0.9, 1.1, 216)
    sim = make_sim(pos, radius, np.zeros(216), material=dict(STRONG, interaction_range=1.5))
    z = pos[:, 2]
    sim.state.elements.vel[:, 2] = 0.05 * np.cos(np.pi * (z - z.min()) / np.ptp(z))
    sim.state.elements.vel[:, 0] = 0.02 * np.sin(np.pi * (z - z.min()) / np.ptp(z))
    e0 = kinetic_energy(sim.state, sim.dt)
    totals = []
    for _ in range(50):
        sim.advance(200)  # 10 000 steps in all
        en = energies(sim.state, sim.law)
        totals.append(kinetic_energy(sim.state, sim.dt) + en["elastic"])
    totals = np.array(totals)
    assert sim.state.clock.step == 10_000
    assert np.all(np.abs(totals - e0) / e0 < 5e-3), (totals.min() / e0, totals.max() / e0)
    # energy really moved between kinetic and elastic, so the test could fail
    assert energies(sim.state, sim.law)["elastic"] > 0.1 * e0


def test_compression_wave_speed_in_a_bonded_chain():
    """A chain of equal spheres driven at one end: the front travels at c = D sqrt(K_n / m)."""
    r = 1e-3
    n = 301
    pos = np.zeros((n, 3))
    pos[:, 2] = np.arange(n) * 2 * r
    group = np.zeros(n, np.int8)
    # element 0 is the driven platen; it must come after the specimen elements
    order = np.r_[1:n, 0]
    pos, group = pos[order], group[order]
    group[-1] = 1
    sim = make_sim(pos, np.full(n, r), group, material=dict(STRONG, interaction_range=1.2),
                   volume=n * 8 * r ** 3, safety=0.3)
    lk = sim.state.links
    assert lk.m == n - 1  # nearest neighbours only
    kn = sim.law.kappa * lk.area[0] / lk.d_eq[0]
    m = sim.state.elements.mass[0]
    c = 2 * r * math.sqrt(kn / m)
    v0 = 1e-3
    sim.set_table(np.array([[0.0, v0], [1.0, v0]]))
    sim.prescribe(1, integrate.TABLE, [1])
    z0 = sim.state.elements.pos0[:, 2]
    probes = [100, 200]  # distance in elements from the driven end
    idx = [int(np.argmin(np.abs(z0 - k * 2 * r))) for k in probes]
    arrival = {}
    while len(arrival) < 2 and sim.state.clock.step < 200_000:
        sim.advance(5)
        for k, e in zip(probes, idx):
            if k not in arrival and sim.state.elements.vel[e, 2] > 0.5 * v0:
                arrival[k] = sim.state.clock.time
    speed = (probes[1] - probes[0]) * 2 * r / (arrival[probes[1]] - arrival[probes[0]])
    assert speed == pytest.approx(c, rel=0.05)


def test_uniform_stretch_gives_eq19_element_stress():
    r = 1e-3
    pos = cubic_lattice(5, 5, 5, r)
    n = len(pos)
    sim = make_sim(pos, np.full(n, r), np.zeros(n), material=dict(STRONG, interaction_range=1.2))
    e, lk = sim.state.elements, sim.state.links
    strain = 1e-4
    e.pos[:, 2] *= 1 + strain
    bodies, links, _, _ = sim.kernel_args()
    forces.link_forces(bodies, links, sim.dt, sim.law, 0)
    sig = element_stress(sim.state, sim.phi_g)
    centre = int(np.argmin(np.linalg.norm(pos - pos.mean(0), axis=1)))
    # by hand: two z links, each with tension T = K_n * strain * 2r and lever arm D/2
    kn = sim.law.kappa * math.pi * r ** 2 / (2 * r)
    d = 2 * r * (1 + strain)
    tension = kn * (d - 2 * r)
    vol = 4 / 3 * math.pi * r ** 3 / sim.phi_g
    expected = 2 * tension * (d / 2) / vol
    assert sig[centre, 2, 2] == pytest.approx(expected, rel=1e-9)
    assert abs(sig[centre, 0, 0]) < 1e-9 * expected and abs(sig[centre, 0, 2]) < 1e-9 * expected


def test_critical_timestep_of_a_two_mass_spring():
    """Two free equal masses on one link: omega^2 = 2 K_n / m exactly."""
    r = 1e-3
    sim = make_sim([[0, 0, 0], [0, 0, 2 * r]], [r, r], [0, 0])
    kn = sim.law.kappa * math.pi * r ** 2 / (2 * r)
    m = sim.state.elements.mass[0]
    assert sim.dt_crit == pytest.approx(2 / math.sqrt(2 * kn / m), rel=1e-6)
    assert sim.dt_crit_bound <= sim.dt_crit * (1 + 1e-12)


def test_deck_timestep_above_critical_is_refused():
    from sdec_cli.errors import DeckError

    r = 1e-3
    deck = parse_deck({"run": {"timestep": 1.0}})
    with pytest.raises(DeckError, match="run.timestep"):
        build(deck, SimpleNamespace(pos=np.array([[0, 0, 0], [0, 0, 2 * r]], float),
                                    radius=np.array([r, r]), group=np.zeros(2, np.int8)), 1e-8)


def test_verlet_list_catches_every_contact_as_elements_move():
    """Unlinked elements flying through each other: after many steps and rebuilds, every
    touching pair is in the contact list (compared with an O(n^2) search)."""
    rng = np.random.default_rng(11)
    n = 150
    r = rng.uniform(0.2e-3, 1.0e-3, n)  # size ratio 5, as the Hopkinson deck
    pos = rng.uniform(0, 0.012, (n, 3))
    sim = make_sim(pos, r, np.zeros(n), material={"interaction_range": 1.0})
    lk = sim.state.links
    sim.state.elements.vel[:] = rng.standard_normal((n, 3)) * 2.0
    linked = set(zip(lk.i.tolist(), lk.j.tolist()))
    for _ in range(20):
        sim.advance(50)
        p = sim.state.elements.pos
        rad = sim.state.elements.radius
        d = np.linalg.norm(p[:, None] - p[None], axis=2)
        ii, jj = np.nonzero(np.triu(d < rad[:, None] + rad[None], 1))
        touching = {(a, b) for a, b in zip(ii.tolist(), jj.tolist())} - linked
        c = sim.state.contacts
        listed = set(zip(c.i.tolist(), c.j.tolist()))
        assert touching <= listed
    assert sim.rebuilds > 3  # the list really was rebuilt as elements moved


@pytest.mark.parametrize("softening_law", ["paper", "fracture_energy"])
def test_link_blocks_give_the_bits_of_the_scalar_law(softening_law):
    """The step's link pass (forces.link_leaves: blocks of links in their common case, the
    whole law for the others) gives, link for link, the bits of forces.link_forces (the whole
    law, link_one, on every link), on links in every state: intact in tension and compression,
    unloading (alpha = 2), softening, near the peak, rupturing, broken, sliding, glued."""
    from sdec_cli.kernels import partition
    from sdec_cli.kernels.laws import BROKEN, INTACT, SOFTENING

    r = 1e-3
    pos = cubic_lattice(6, 6, 6, r)
    n = len(pos)
    sim = make_sim(pos, np.full(n, r), np.zeros(n),
                   material=dict(interaction_range=1.5, unloading_factor=2.0,
                                 softening_law=softening_law))
    e, lk = sim.state.elements, sim.state.links
    rng = np.random.default_rng(7)
    m = lk.m
    kn = sim.law.kappa * lk.area / lk.d_eq
    x_p = lk.tensile * lk.area / kn
    e.pos += rng.normal(scale=0.3 * x_p.mean(), size=e.pos.shape)
    e.vel[:] = rng.normal(scale=0.05 * x_p.mean() / sim.dt, size=e.vel.shape)
    lk.state[:] = rng.choice([INTACT, INTACT, INTACT, SOFTENING, BROKEN], size=m)
    soft = lk.state == SOFTENING
    lk.soft[soft] = x_p[soft] * rng.uniform(1.0, 1.5, size=soft.sum())
    lk.d_min[:] = lk.d_eq - x_p * rng.uniform(0.0, 1.0, size=m) * (rng.random(m) < 0.5)
    lk.fs[:] = rng.normal(scale=lk.cohesion[:, None] * lk.area[:, None]
                          * rng.choice([0.01, 0.01, 0.01, 2.0], size=m)[:, None], size=(m, 3))
    lk.breakable[:] = rng.random(m) < 0.9
    b, links, _, g = sim.kernel_args()
    ref = links._make(x.copy() for x in links)
    forces.link_forces(b, ref, sim.dt, sim.law, 5)
    got = links._make(x.copy() for x in links)
    fast = b._replace(leaf_force=np.zeros_like(b.leaf_force))
    forces.link_leaves(0, partition.LEAVES, g.links, fast, got, sim.dt, sim.law, 5)
    for name in links._fields:
        assert np.array_equal(getattr(got, name), getattr(ref, name)), name
    # every case was there
    assert {INTACT, SOFTENING, BROKEN} <= set(np.unique(ref.state))
    assert np.any(ref.broken_step == 5) or softening_law != "paper"  # longer softening
    assert np.any(ref.slip_work > links.slip_work)
    assert np.any(ref.d_min < links.d_min) and np.any(~ref.breakable)
    assert np.any(ref.fn > 0) and np.any(ref.fn < 0)


def test_kernel_call_stops_for_a_rebuild_as_soon_as_the_trigger_is_crossed():
    """One free element at 50 m/s, the other at rest: the call returns REBUILD after the first
    step k with k v dt > trigger (hand: k = floor(trigger / (v dt)) + 1), not at its end; and an
    element flying at another from beyond the skin within one long call hits it (a rebuild
    in the call put the pair in the contact list: the one at rest moves off)."""
    import numba

    r = 1e-3
    v = 50.0
    threads = numba.get_num_threads()
    try:
        for k in sorted({1, threads}):
            numba.set_num_threads(k)
            sim = make_sim([[0, 0, 0], [0.1, 0, 0]], [r, r], [0, 0])
            sim.state.elements.vel[0] = [v, 0.0, 0.0]
            expected = math.floor(sim.law.trigger / (v * sim.dt)) + 1
            assert 10 < expected < 1000
            b, lk, c, g = sim.kernel_args()
            status, made, _ = integrate.advance(1000, sim.dt, 0, b, lk, c, g, sim.law, sim.bc,
                                                sim.acc, k)
            assert (status, made) == (integrate.REBUILD, expected), f"{k} thread(s)"
            # 3 mm apart (gap 1 mm, beyond the skin), 100 m/s: touches after about 100 steps
            sim = make_sim([[0, 0, 0], [3 * r, 0, 0]], [r, r], [0, 0])
            assert sim.state.contacts.i.size == 0
            sim.state.elements.vel[0] = [100.0, 0.0, 0.0]
            sim.advance(int(4 * r / (100.0 * sim.dt)))
            assert sim.state.elements.vel[1, 0] > 1.0, f"{k} thread(s): passed through"
    finally:
        numba.set_num_threads(threads)
