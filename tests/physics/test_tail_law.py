"""The tail law (state.TAIL_LAW, sdec_cli/kernels/law_tail.py) on two elements, every branch against
numbers worked out by hand, its energy to rupture, and the build's ductility rules.

Set-up unless a test says otherwise: a at the origin, b on the x axis; D_eq = 1 mm; K_n = 1e6
N/m; xi = 0.5; T A = F_max = 2 N, so x_p = 2 um; beta = 9 gives the softening opening
w = beta x_p = 18 um and rupture at x_max = 20 um.  Petersson's knee (ks = 1/3, kw = 2/9):
at u = (x - x_p) / w = 2/9, x = 6 um, the force is F_max / 3 = 2/3 N.  Energy to rupture:
0.5 F_max x_p + F_max w (ks + kw) / 2 = 2e-6 + 2 * 18e-6 * 5/18 = 12e-6 J.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sdec_cli.kernels import forces
from sdec_cli.deck import parse_deck
from sdec_cli.kernels.law_tail import single_tail_link, tail_energy, tail_energy_factor
from sdec_cli.kernels.laws import BROKEN, INTACT, SOFTENING, single_link
from sdec_cli.specimen.links import tail_beta
from sdec_cli.simulation import build
from sdec_cli.state import PAPER_LAW, TAIL_LAW

D_EQ = 1e-3
KN = 1e6
FMAX = 2.0
TAN_I = math.tan(math.radians(4))
BASE = dict(d_eq=D_EQ, kn=KN, xi=0.5, fmax=FMAX, coh=1.0, tan_i=TAN_I,
            tan_c=math.tan(math.radians(40)), beta=9.0)
ZERO = (0.0, 0.0, 0.0)
KS, KW = 1.0 / 3.0, 2.0 / 9.0
G_LINK = 12e-6  # J, worked out above


def at(x, dx=0.0, **kw):
    """b at extension x on the x axis, having moved by dx along it over the step."""
    args = dict(BASE)
    args.update(kw)
    return single_tail_link((0, 0, 0), (D_EQ + x, 0, 0), ZERO, (dx / 1e-8, 0, 0), 1e-8, **args)


def test_elastic_up_to_the_peak():
    r = at(1e-6)
    assert r["fn"] == pytest.approx(-1.0, rel=1e-12)
    assert r["state"] == INTACT and r["s"] == 0.0
    assert at(-1e-6)["fn"] == pytest.approx(1.0, rel=1e-12)


def test_first_branch_is_steep():
    # x = 4 um: u = 2/18 = 1/9, g = 1 - (2/3)(1/9)/(2/9) = 2/3 -> -4/3 N
    r = at(4e-6)
    assert r["fn"] == pytest.approx(-4.0 / 3.0, rel=1e-12)
    assert r["state"] == SOFTENING and r["s"] == pytest.approx(4e-6)


def test_knee_at_a_third_of_the_strength():
    # x = 6 um: u = 2/9 -> F_max / 3, from both branches
    assert at(6e-6)["fn"] == pytest.approx(-2.0 / 3.0, rel=1e-9)
    assert at(6e-6 - 1e-15)["fn"] == pytest.approx(-2.0 / 3.0, rel=1e-8)
    assert at(6e-6 + 1e-15)["fn"] == pytest.approx(-2.0 / 3.0, rel=1e-8)


def test_long_low_tail():
    # x = 13 um: u = 11/18, g = (1/3)(7/18)/(7/9) = 1/6 -> -1/3 N
    r = at(13e-6)
    assert r["fn"] == pytest.approx(-1.0 / 3.0, rel=1e-12)
    # x = 19 um: u = 17/18, g = (1/3)(1/18)/(7/9) = 1/42
    assert at(19e-6)["fn"] == pytest.approx(-2.0 / 42.0, rel=1e-9)


def test_rupture_at_the_end_of_the_tail():
    r = at(20e-6 + 1e-12, state=SOFTENING, s=19e-6)
    assert r["state"] == BROKEN and r["fn"] == 0.0
    np.testing.assert_array_equal(r["fs"], ZERO)
    assert at(20e-6 - 1e-12)["state"] == SOFTENING


def test_secant_unloading_and_reloading():
    # s = 13 um, F(s) = 1/3 N: at x = 6.5 um the secant gives -1/6 N, the history kept
    r = at(6.5e-6, state=SOFTENING, s=13e-6)
    assert r["fn"] == pytest.approx(-1.0 / 6.0, rel=1e-12)
    assert r["s"] == 13e-6 and r["state"] == SOFTENING
    # reloading on the secant up to s, then the envelope: x = 13.5 um, u = 11.5/18,
    # g = (1/3)(6.5/18)/(7/9) = 6.5/42
    assert at(12e-6, state=SOFTENING, s=13e-6)["fn"] == pytest.approx(-12.0 / 39.0, rel=1e-12)
    r = at(13.5e-6, state=SOFTENING, s=13e-6)
    assert r["fn"] == pytest.approx(-2.0 * 6.5 / 42.0, rel=1e-12)
    assert r["s"] == pytest.approx(13.5e-6)


def test_compression_after_damage_is_the_sound_stiffness():
    r = at(-1e-6, state=SOFTENING, s=13e-6)
    assert r["fn"] == pytest.approx(1.0, rel=1e-12)
    assert r["state"] == SOFTENING and r["s"] == 13e-6


def test_shear_limit_falls_with_the_damage():
    # a trial shear force of 10 N (tangent, along y) is cut back to the limit
    big = (0.0, 10.0, 0.0)
    # damage d = 1 - g(u_s): at s = 13 um, 1 - d = 1/6; in tension (F_n = -1/3 N)
    r = at(13e-6, state=SOFTENING, s=13e-6, fs=big)
    lim = 1.0 / 6.0 * 1.0 - 1.0 / 3.0 * TAN_I
    assert r["fs"][1] == pytest.approx(lim, rel=1e-12)
    assert r["slip_energy"] == pytest.approx((100.0 - lim * lim) / (2 * 0.5 * KN), rel=1e-12)
    # in compression after the same damage: (1/6) c A + F_n tan(phi_i), F_n = 1 N
    r = at(-1e-6, state=SOFTENING, s=13e-6, fs=big)
    assert r["fs"][1] == pytest.approx(1.0 / 6.0 + TAN_I, rel=1e-12)
    # on the first branch at x = 4 um: 1 - d = 2/3
    r = at(4e-6, fs=big)
    assert r["fs"][1] == pytest.approx(2.0 / 3.0 - 4.0 / 3.0 * TAN_I, rel=1e-12)
    # undamaged: the paper's c A + F_n tan(phi_i)
    r = at(-1e-6, fs=big)
    assert r["fs"][1] == pytest.approx(1.0 + TAN_I, rel=1e-12)
    # near the end of the tail the capacity is gone: nothing left to release at rupture
    r = at(19.999e-6, fs=big)
    assert abs(r["fs"][1]) < 1e-4


def test_linear_knee_is_the_papers_law():
    # ks = 1 - kw: the envelope is the paper's straight line to (beta + 1) x_p
    for x, s in ((1e-6, 0.0), (5e-6, 0.0), (9e-6, 12e-6), (15e-6, 12e-6), (-1e-6, 12e-6)):
        state = SOFTENING if s else INTACT
        a = at(x, s=s, state=state, ks=0.6, kw=0.4)
        b = single_link((0, 0, 0), (D_EQ + x, 0, 0), ZERO, ZERO, 1e-8, s=s, state=state, **BASE)
        assert a["fn"] == pytest.approx(b["fn"], rel=1e-12, abs=1e-15)
        assert a["s"] == pytest.approx(b["s"], rel=1e-12)


def _path(points, step=1e-7):
    """Extensions from 0 through each of points in steps of about ``step`` (every point on
    the path, so the trapezoid rule is exact on the piecewise-linear force)."""
    xs = [0.0]
    for p in points:
        n = max(1, int(round(abs(p - xs[-1]) / step)))
        xs.extend(xs[-1] + (p - xs[-1]) * np.arange(1, n + 1) / n)
    return np.array(xs)


def test_energy_to_rupture_is_the_declared_link_energy():
    # loading through the peak and the knee, an unloading-reloading loop, on to rupture
    xs = _path([2e-6, 6e-6, 10e-6, 3e-6, 10e-6, 20e-6, 21e-6])
    state, s, work, fn_prev = INTACT, 0.0, 0.0, 0.0
    held = None
    for k, x in enumerate(xs):
        r = at(x, x - xs[k - 1] if k else 0.0, state=state, s=s)
        if k:
            work += -0.5 * (fn_prev + r["fn"]) * (x - xs[k - 1])
        if r["state"] == BROKEN and state != BROKEN:
            held = r["released_energy"]
            last = -0.5 * fn_prev * (x - xs[k - 1])
        state, s, fn_prev = r["state"], r["s"], r["fn"]
    assert state == BROKEN
    assert G_LINK == pytest.approx(FMAX * (0.5 * FMAX / KN + 18e-6 * tail_energy_factor(KS, KW)))
    assert work == pytest.approx(G_LINK, rel=1e-9)
    # the books: what the link held at its last step (stored + dissipated) leaves as rupture
    # energy; with the work of its last step it is the whole link energy
    assert held + last == pytest.approx(G_LINK, rel=1e-9)
    # and the energy function at the end of the tail is the whole of it
    st, di = tail_energy(D_EQ + 20e-6, D_EQ, KN, FMAX, 9.0, 1.0, D_EQ, 20e-6, KS, KW)
    assert st + di == pytest.approx(G_LINK, rel=1e-12)
    # on the way: stored on the secant, dissipated the area less it (x = 3 um after s = 13)
    st, di = tail_energy(D_EQ + 3e-6, D_EQ, KN, FMAX, 9.0, 1.0, D_EQ, 13e-6, KS, KW)
    area = 2e-6 + 0.5 * (2 + 2 / 3) * 4e-6 + 0.5 * (2 / 3 + 1 / 3) * 7e-6
    assert st == pytest.approx(0.5 * (1 / 3) * 3e-6 ** 2 / 13e-6, rel=1e-12)
    assert di == pytest.approx(area - 0.5 * (1 / 3) * 13e-6, rel=1e-12)


def _material(**kw):
    return SimpleNamespace(link_fracture_energy=5.0, knee_stress=KS, knee_opening=KW,
                           tensile_strength=4e6, **kw)


def test_ductility_rules_of_the_build():
    kappa = 6e10
    t = np.array([2e6, 4e6, 8e6, 4e6])
    d = np.array([1e-3, 1e-3, 1e-3, 2e-3])
    a = tail_energy_factor(KS, KW)
    x_p = t * d / kappa

    def energy(beta):
        return t * x_p * (0.5 + a * beta)

    beta = tail_beta(_material(link_ductility="energy"), t, d, kappa)
    np.testing.assert_allclose(energy(beta), 5.0, rtol=1e-12)
    # opening: the same w for every link; a link of the deck's T at the mean length has G_l
    beta = tail_beta(_material(link_ductility="opening"), t, d, kappa)
    w = beta * x_p
    np.testing.assert_allclose(w, w[0], rtol=1e-12)
    d_mean = d.mean()
    x0 = 4e6 * d_mean / kappa
    assert 4e6 * (0.5 * x0 + a * w[0]) == pytest.approx(5.0, rel=1e-12)
    # beta: the same beta for every link, energy ~ T^2 D
    beta = tail_beta(_material(link_ductility="beta"), t, d, kappa)
    np.testing.assert_allclose(beta, beta[0], rtol=0)
    assert 4e6 * x0 * (0.5 + a * beta[0]) == pytest.approx(5.0, rel=1e-12)


def _state(material, seed):
    """A small linked lattice disturbed at random: sound, softened, broken links."""
    r = 1e-3
    g = np.stack(np.meshgrid(*(np.arange(5),) * 3, indexing="ij"), -1).reshape(-1, 3) * 2 * r
    n = len(g)
    deck = parse_deck({"material": dict(interaction_range=1.5, unloading_factor=2.0,
                                        softening_law="bilinear", tensile_strength=4e6,
                                        link_fracture_energy=20.0, **material),
                       "loading": {"damping": 0.0}})
    sim = build(deck, SimpleNamespace(pos=g.astype(float), radius=np.full(n, r),
                                      group=np.zeros(n, np.int8)),
                float(n * 4 / 3 * math.pi * r ** 3) / 0.6)
    e, lk = sim.state.elements, sim.state.links
    rng = np.random.default_rng(seed)
    x_p = lk.tensile * lk.area / (sim.law.kappa * lk.area / lk.d_eq)
    u = rng.random(n)
    scale = np.where(u < 0.1, 30.0, np.where(u < 0.3, 3.0, 0.3))[:, None] * x_p.mean()
    e.pos += rng.normal(size=e.pos.shape) * scale
    case = rng.integers(0, 3, size=lk.m)
    lk.state[:] = np.select([case == 1, case == 2], [SOFTENING, BROKEN], INTACT)
    lk.soft[:] = np.where(case == 1, x_p * rng.uniform(1.5, 5.0, size=lk.m), 0.0)
    lk.fs[:] = rng.normal(size=(lk.m, 3)) * (0.3 * lk.cohesion * lk.area)[:, None]
    lk.fs[:] -= np.sum(lk.fs * (e.pos[lk.j] - e.pos[lk.i]), axis=1)[:, None] * (
        e.pos[lk.j] - e.pos[lk.i]) / np.sum((e.pos[lk.j] - e.pos[lk.i]) ** 2, axis=1)[:, None]
    return sim


@pytest.mark.parametrize("material", [{}, {"strength_distribution": "weibull",
                                           "strength_spread": 0.5,
                                           "link_ductility": "opening",
                                           "shear_fracture_energy": 1.0}],
                         ids=["uniform", "weibull opening shear rupture"])
def test_the_step_runs_each_tail_link_through_its_law(material):
    """A built state with the bilinear law: every link of law id TAIL_LAW, the scalar pass
    (law.paper_only False), and each link's force the two-element law's."""
    sim = _state(material, 3)
    lk = sim.state.links
    assert np.all(lk.law_id == TAIL_LAW) and not sim.law.paper_only
    assert sim.law.knee_stress == pytest.approx(KS) and sim.law.knee_opening == pytest.approx(KW)
    b, links, _, _ = sim.kernel_args()
    before = links._make(np.copy(x) for x in links)
    broke = forces.link_forces(b, links, sim.dt, sim.law, 7)
    pos, vel = b.pos, b.vel
    kn = sim.law.kappa * before.area / before.d_eq
    for l in range(lk.m):
        i, j = before.i[l], before.j[l]
        want = single_tail_link(
            pos[i], pos[j], vel[i], vel[j], sim.dt, d_eq=before.d_eq[l], kn=kn[l],
            xi=sim.law.xi, fmax=before.tensile[l] * before.area[l],
            coh=before.cohesion[l] * before.area[l], tan_i=sim.law.tan_i, tan_c=sim.law.tan_c,
            d0=min(before.d_eq[l], 2e-3) if before.state[l] == BROKEN else before.d_eq[l],
            beta=before.beta[l], alpha=sim.law.alpha, breakable=bool(before.breakable[l]),
            state=int(before.state[l]), fs=before.fs[l], d_min=before.d_min[l],
            s=before.soft[l], ks=KS, kw=KW)
        if links.rupture_mode[l] == 2 and before.state[l] != BROKEN and sim.law.g_shear > 0 \
                and want["state"] != BROKEN:
            continue  # broke by its shear fracture energy: the kernel's own branch
        assert links.fn[l] == want["fn"], l
        np.testing.assert_array_equal(links.fs[l], want["fs"])
    # the mode of a normal rupture: shear when the sliding dissipated more than the link held
    now = (before.state != BROKEN) & (links.state == BROKEN) & (
        links.rupture_work - before.rupture_work > 0)
    held = links.rupture_work - before.rupture_work
    normal = now & ~((links.rupture_mode == 2) & (sim.law.g_shear > 0)
                     & (links.slip_work >= sim.law.g_shear * links.area))
    assert normal.any()
    np.testing.assert_array_equal(links.rupture_mode[normal],
                                  np.where(links.slip_work[normal] > held[normal], 2, 1))
    states = set(zip(before.state.tolist(), links.state.tolist()))
    assert {(INTACT, SOFTENING), (SOFTENING, BROKEN), (BROKEN, BROKEN)} <= states
    assert broke == int(np.sum((before.state != BROKEN) & (links.state == BROKEN))) > 0


def test_the_papers_law_keeps_law_id_zero():
    deck = parse_deck({"material": {"softening_law": "fracture_energy"}})
    assert deck.material.softening_law == "fracture_energy"
    r = 1e-3
    g = np.stack(np.meshgrid(*(np.arange(3),) * 3, indexing="ij"), -1).reshape(-1, 3) * 2 * r
    s = build(deck, SimpleNamespace(pos=g.astype(float), radius=np.full(len(g), r),
                                    group=np.zeros(len(g), np.int8)), 1e-6)
    assert np.all(s.state.links.law_id == PAPER_LAW) and s.law.paper_only
