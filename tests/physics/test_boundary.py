"""Boundary conditions as data: prescribed groups in any direction, applied forces, and the
per-link strengths (distributions, the fracture-energy softening), checked by hand."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sdec_cli.kernels import integrate
from sdec_cli.deck import parse_deck
from sdec_cli.specimen.links import link_strengths, strength_factors
from sdec_cli.simulation import build


def make_sim(pos, radius, group, material=None, safety=0.3):
    deck = parse_deck({"material": dict(material or {}), "loading": {"damping": 0.0},
                       "run": {"timestep_safety": safety}})
    pos = np.asarray(pos, float)
    radius = np.asarray(radius, float)
    group = np.asarray(group, np.int8)
    volume = float(np.sum(4 / 3 * np.pi * radius[group == 0] ** 3)) / 0.6
    return build(deck, SimpleNamespace(pos=pos, radius=radius, group=group), volume)


def test_prescribed_group_moves_along_any_direction():
    """A group prescribed along (1, 1, 0) / sqrt 2 at 2 m/s moves 2 dt per step that way."""
    r = 1e-3
    sim = make_sim([[0, 0, 0], [0.1, 0, 0]], [r, r], [0, 1])  # far apart: no link
    sim.prescribe(1, integrate.RAMP, [2.0, 0.0, math.inf], direction=(1.0, 1.0, 0.0))
    x0 = sim.state.elements.pos[1].copy()
    sim.advance(100)
    moved = sim.state.elements.pos[1] - x0
    s = 2.0 * 100 * sim.dt / math.sqrt(2)
    np.testing.assert_allclose(moved, [s, s, 0.0], rtol=1e-9)
    assert sim.group_speed(1) == 2.0
    np.testing.assert_array_equal(sim.state.elements.pos[0], [0, 0, 0])  # free, no force


def test_ramp_then_stop():
    """RAMP [v, t_r, t_stop]: speed v t / t_r, then v, then 0 from t_stop (times at mid-step)."""
    r = 1e-3
    sim = make_sim([[0, 0, 0], [0.1, 0, 0]], [r, r], [0, 1])
    dt = sim.dt
    sim.prescribe(1, integrate.RAMP, [3.0, 100 * dt, 300 * dt])
    sim.advance(10)
    assert sim.group_speed(1) == pytest.approx(3.0 * 9.5 / 100)
    sim.advance(190)
    assert sim.group_speed(1) == pytest.approx(3.0)
    sim.advance(110)
    assert sim.group_speed(1) == 0.0


def test_applied_force_accelerates_a_free_element_and_does_work():
    """F = (0, 0, 2 N) on a free element of mass m: v = F t / m and work F . dx (leapfrog)."""
    r = 1e-3
    sim = make_sim([[0, 0, 0], [0.1, 0, 0]], [r, r], [0, 0])
    e = sim.state.elements
    e.ext_force[0] = [0.0, 0.0, 2.0]
    sim.applied_forces_changed()
    assert sim.law.has_ext
    z0 = e.pos[0, 2]
    sim.advance(1000)
    m = e.mass[0]
    assert e.vel[0, 2] == pytest.approx(2.0 * 1000 * sim.dt / m, rel=1e-9)
    assert sim.external_work() == pytest.approx(2.0 * (e.pos[0, 2] - z0), rel=1e-9)
    assert e.vel[1, 2] == 0.0


def test_strength_factors_have_mean_one_and_the_asked_spread():
    rng = np.random.default_rng(3)
    for law in ("weibull", "lognormal"):
        f = strength_factors(400_000, law, 0.3, rng)
        assert f.mean() == pytest.approx(1.0, abs=3e-3)
        assert f.std() / f.mean() == pytest.approx(0.3, rel=1e-2)
        assert f.min() > 0
    np.testing.assert_array_equal(strength_factors(5, "none", 0.3, rng), np.ones(5))


def test_fracture_energy_softening_by_hand():
    """G_l = 20 J/m^2, T = 5 MPa, kappa = 60 GPa, D = 1 mm: x_max = 2 G_l / T = 8 um,
    x_p = T D / kappa = 0.0833 um, so beta = x_max / x_p - 1 = 95; a 0.1 m link is too long
    for its energy: brittle (beta = 0), counted."""
    mat = SimpleNamespace(strength_distribution="none", strength_spread=0.0,
                          tensile_strength=5e6, cohesion=1e6, softening_law="fracture_energy",
                          link_fracture_energy=20.0, softening_factor=1.0)
    t, c, beta, clamped = link_strengths(mat, np.array([1e-3, 0.1]), 60e9, seed=1)
    np.testing.assert_array_equal(t, [5e6, 5e6])
    np.testing.assert_array_equal(c, [1e6, 1e6])
    assert beta[0] == pytest.approx(2 * 20.0 / 5e6 / (5e6 * 1e-3 / 60e9) - 1)
    assert beta[0] == pytest.approx(95.0)
    assert beta[1] == 0.0 and clamped == 1
    # a glued (unbreakable) platen link is not counted, even when too long for its G_l
    *_, clamped = link_strengths(mat, np.array([1e-3, 0.1]), 60e9, seed=1,
                                 breakable=np.array([True, False]))
    assert clamped == 0
    # the paper's law: every link the deck's beta, whatever its length
    mat.softening_law = "paper"
    _, _, beta, clamped = link_strengths(mat, np.array([1e-3, 0.1]), 60e9, seed=1)
    np.testing.assert_array_equal(beta, [1.0, 1.0])


def test_link_dissipates_its_fracture_energy():
    """A link of the fracture_energy law pulled apart dissipates G_l A (rupture energy)."""
    r = 1e-3
    g_l = 5.0
    # specimen element b on bottom-platen element a; b is put in the top group: any element
    # can be prescribed, the groups are data
    sim = make_sim([[0, 0, 2 * r], [0, 0, 0]], [r, r], [0, 1],
                   material={"softening_law": "fracture_energy", "link_fracture_energy": g_l,
                             "tensile_strength": 5e6, "cohesion": 5e6,
                             "platen_links": "breakable"})
    lk = sim.state.links
    assert lk.m == 1
    sim.set_groups([2, 1])
    sim.prescribe(2, integrate.RAMP, [0.05, 0.0, math.inf])  # b pulled along +z
    while lk.state[0] != 2 and sim.step < 200_000:
        sim.advance(50)
    assert lk.state[0] == 2 and lk.broken_step[0] > 0
    assert float(lk.rupture_work[0] + lk.slip_work[0]) == pytest.approx(
        g_l * lk.area[0], rel=2e-2)


def test_shear_rupture_after_the_shear_fracture_energy():
    """b slides along x on a with no normal force: the link slides at F_s = c A and breaks,
    mode shear, once the slip has dissipated G_II A.  Each sliding step of du dissipates the
    trial overshoot, F_s_max du + K_s du^2 / 2, so the slip is G_II A / (F_s_max + K_s du / 2),
    after the elastic shear displacement F_s_max / K_s; what the link held is then released."""
    r = 1e-3
    g2, coh = 50.0, 5e6
    sim = make_sim([[0, 0, 2 * r], [0, 0, 0]], [r, r], [0, 1],
                   material={"shear_fracture_energy": g2, "cohesion": coh,
                             "tensile_strength": 5e6, "internal_friction": 0.0,
                             "platen_links": "breakable"})
    lk = sim.state.links
    sim.set_groups([2, 1])
    v = 0.2
    sim.prescribe(2, integrate.RAMP, [v, 0.0, math.inf], direction=(1.0, 0.0, 0.0))
    ks = sim.law.xi * sim.law.kappa * lk.area[0] / lk.d_eq[0]
    while lk.state[0] != 2 and sim.step < 400_000:
        sim.advance(20)
    assert lk.state[0] == 2 and lk.rupture_mode[0] == 2
    moved = lk.broken_step[0] * sim.dt * v
    fs_max = coh * lk.area[0]
    du = v * sim.dt
    expect = g2 * lk.area[0] / (fs_max + 0.5 * ks * du) + fs_max / ks
    assert moved == pytest.approx(expect, rel=0.01)
    assert 0 <= lk.slip_work[0] - g2 * lk.area[0] <= fs_max * du + ks * du * du
    assert lk.rupture_work[0] == pytest.approx(0.5 * fs_max ** 2 / ks, rel=0.05)


def test_shear_rupture_of_a_compressed_link_keeps_its_contact_force_and_the_books():
    """A link compressed, then sheared until it breaks in shear: the pair keeps pushing as a
    contact (no force jump at the rupture) and the energy balance stays closed."""
    from sdec_cli.observables import balance_row

    r = 1e-3
    sim = make_sim([[0, 0, 2 * r], [0, 0, 0]], [r, r], [0, 1],
                   material={"shear_fracture_energy": 5.0, "cohesion": 5e6,
                             "tensile_strength": 5e6, "internal_friction": 0.0,
                             "contact_friction": 0.0, "platen_links": "breakable"})
    lk = sim.state.links
    sim.set_groups([2, 1])
    n_comp = 200
    sim.prescribe(2, integrate.RAMP, [-0.2e-6 / (n_comp * sim.dt), 0.0, n_comp * sim.dt])
    sim.advance(n_comp + 2)
    fn_before = float(lk.fn[0])
    assert fn_before > 0  # compressed
    # slowly: the step's work on the vanishing shear force is counted by the trapezoid rule, an
    # O(du) term (F_s du / 2) at the rupture step
    sim.prescribe(2, integrate.RAMP, [0.02, 0.0, math.inf], direction=(1.0, 0.0, 0.0))
    sim.bc.params[2, 2] = math.inf
    err_before = None
    while lk.state[0] != 2 and sim.step < 400_000:
        # (sliding itself books F du + K_s du^2 / 2 a step against F du of work: a drift of
        # the balance proportional to the step, the same before and after the rupture)
        err_before = balance_row(sim)["energy_error"]
        sim.advance(1)
    assert lk.rupture_mode[0] == 2
    # the contact force right after the rupture: the same compression, no jump
    assert float(lk.fn[0]) == pytest.approx(fn_before, rel=2e-2)
    assert balance_row(sim)["energy_error"] == pytest.approx(err_before, abs=3e-3)
    sim.advance(1)
    assert float(lk.fn[0]) == pytest.approx(fn_before, rel=2e-2)
    assert balance_row(sim)["energy_error"] == pytest.approx(err_before, abs=3e-3)
