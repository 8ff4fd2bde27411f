"""Every branch of the interaction law on two elements, against numbers worked out by hand.

Set-up used throughout unless a test says otherwise: element a at the origin, element b on the
x axis; D_eq = 1 mm; K_n = 1e6 N/m; xi = 0.5 (K_s = 5e5 N/m); T A = F_max = 2 N, so the peak
extension is x_p = F_max / K_n = 2 um; beta = 1 gives x_max = (beta + 1) x_p = 4 um.
"""

import math

import numpy as np
import pytest

from sdec_cli.kernels.laws import BROKEN, INTACT, SOFTENING, rotate_shear, single_link

D_EQ = 1e-3
KN = 1e6
XI = 0.5
FMAX = 2.0
BASE = dict(d_eq=D_EQ, kn=KN, xi=XI, fmax=FMAX, coh=1.0, tan_i=math.tan(math.radians(4)),
            tan_c=math.tan(math.radians(40)))
ZERO = (0.0, 0.0, 0.0)


def at(d, **kw):
    """b at distance d on the x axis, both at rest over the step."""
    args = dict(BASE)
    args.update(kw)
    return single_link((0, 0, 0), (d, 0, 0), ZERO, ZERO, 1e-8, **args)


def test_elastic_compression_pushes_b_away():
    # D = D_eq - 1 um -> F_n = K_n * 1e-6 = 1 N (compression), b pushed along +x
    r = at(D_EQ - 1e-6)
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(r["force_on_b"], [1.0, 0, 0], rtol=1e-9, atol=1e-12)
    assert r["state"] == INTACT


def test_elastic_tension_below_peak_pulls_b_back():
    # x = 1 um < x_p = 2 um -> F_n = -1 N, force on b along -x
    r = at(D_EQ + 1e-6)
    assert r["fn"] == pytest.approx(-1.0, rel=1e-9)
    assert r["force_on_b"][0] == pytest.approx(-1.0, rel=1e-9)
    assert r["state"] == INTACT and r["s"] == 0.0


def test_softening_branch_eq11():
    # x = 3 um: F_n = K_n / beta (D - D_max) = 1e6 * (3e-6 - 4e-6) = -1 N
    r = at(D_EQ + 3e-6, beta=1.0)
    assert r["fn"] == pytest.approx(-1.0, rel=1e-9)
    assert r["state"] == SOFTENING
    assert r["s"] == pytest.approx(3e-6)
    # beta = 3: x_max = 8 um; x = 5 um -> F_n = 1e6/3 * (5e-6 - 8e-6) = -1 N
    r = at(D_EQ + 5e-6, beta=3.0)
    assert r["fn"] == pytest.approx(-1.0, rel=1e-9)


def test_unloading_from_softening_follows_secant():
    # after s = 3 um (force -1 N there), at x = 1.5 um the secant gives -1 * 1.5/3 = -0.5 N
    r = at(D_EQ + 1.5e-6, state=SOFTENING, s=3e-6)
    assert r["fn"] == pytest.approx(-0.5, rel=1e-9)
    assert r["s"] == pytest.approx(3e-6)  # history kept
    # reloading past s rejoins the envelope: x = 3.5 um -> -0.5 N
    r = at(D_EQ + 3.5e-6, state=SOFTENING, s=3e-6)
    assert r["fn"] == pytest.approx(-0.5, rel=1e-9)
    assert r["s"] == pytest.approx(3.5e-6)


def test_damaged_link_in_compression_has_full_stiffness():
    r = at(D_EQ - 1e-6, state=SOFTENING, s=3e-6)
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)


def test_rupture_at_d_max_eq12():
    r = at(D_EQ + 4e-6 + 1e-12)
    assert r["state"] == BROKEN
    assert r["fn"] == 0.0
    np.testing.assert_array_equal(r["fs"], [0.0, 0.0, 0.0])


def test_rupture_releases_what_the_link_held_before():
    # b jumps in one step from x = 1 um (elastic, 0.5 K_n x^2 = 5e-7 J stored) past x_max
    dt = 1e-8
    jump = 3e-6 + 1e-9
    r = single_link((0, 0, 0), (D_EQ + 1e-6 + jump, 0, 0), ZERO, (jump / dt, 0, 0), dt, **BASE)
    assert r["state"] == BROKEN
    assert r["released_energy"] == pytest.approx(5e-7, rel=1e-6)
    # from the softening branch at s = 3 um (F = -1 N): stored 0.5 * 1 * 3e-6 = 1.5e-6 J on the
    # secant, dissipated area 0.5*2*2e-6 + 0.5*(2+1)*1e-6 - 1.5e-6 = 2.0e-6 J: 3.5e-6 J held
    jump = 1e-6 + 1e-9
    r = single_link((0, 0, 0), (D_EQ + 3e-6 + jump, 0, 0), ZERO, (jump / dt, 0, 0), dt,
                    **dict(BASE, state=SOFTENING, s=3e-6))
    assert r["state"] == BROKEN
    assert r["released_energy"] == pytest.approx(3.5e-6, rel=1e-6)


def test_brittle_beta_zero_breaks_at_peak():
    r = at(D_EQ + 1.99e-6, beta=0.0)
    assert r["state"] == INTACT and r["fn"] == pytest.approx(-1.99, rel=1e-9)
    r = at(D_EQ + 2.0e-6 + 1e-12, beta=0.0)
    assert r["state"] == BROKEN and r["fn"] == 0.0


def test_glued_platen_link_never_breaks():
    r = at(D_EQ + 10e-6, breakable=False)
    assert r["state"] == INTACT
    assert r["fn"] == pytest.approx(-10.0, rel=1e-9)  # elastic K_n * 10 um
    # also between the peak and D_max: no softening on a glued link
    r = at(D_EQ + 3e-6, breakable=False)
    assert r["fn"] == pytest.approx(-3.0, rel=1e-9) and r["s"] == 0.0


def test_broken_link_is_a_contact_without_tension():
    # broken pair, radii sum larger than D_eq: D_0 = min(D_eq, R_a + R_b) = D_eq
    r = at(D_EQ + 1e-6, state=BROKEN, d0=D_EQ)
    assert r["fn"] == 0.0
    r = at(D_EQ - 1e-6, state=BROKEN, d0=D_EQ)
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)
    # separated pair (R_a + R_b = 0.9 mm < D_eq): pushes only below 0.9 mm
    r = at(0.95e-3, state=BROKEN, d0=0.9e-3)
    assert r["fn"] == 0.0
    r = at(0.9e-3 - 1e-6, state=BROKEN, d0=0.9e-3)
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)


def test_open_contact_releases_its_shear():
    # a broken pair that separates (D > D_0) carries nothing; the shear it held, 0.3 N, is
    # released as 0.3^2 / (2 K_s) = 9e-8 J, and further tangential motion builds nothing up
    dt = 1e-8
    u = 1e-6
    r = single_link((0, 0, 0), (D_EQ + 1e-6, u, 0), ZERO, (0, u / dt, 0), dt,
                    **dict(BASE, state=BROKEN, d0=D_EQ, fs=(0.0, 0.0, 0.3)))
    np.testing.assert_array_equal(r["fs"], [0.0, 0.0, 0.0])
    assert r["fn"] == 0.0
    assert r["slip_energy"] == pytest.approx(0.3 ** 2 / (2 * KN * XI), rel=1e-9)
    r = single_link((0, 0, 0), (D_EQ + 1e-6, u, 0), ZERO, (0, u / dt, 0), dt,
                    **dict(BASE, state=BROKEN, d0=D_EQ))
    assert r["slip_energy"] == 0.0


def test_rupture_while_overlapping_gives_no_force_jump():
    # R_a + R_b = 1.2 mm > D_eq: the elements overlap when the link breaks just past D_max.
    f_before = at(D_EQ + 4e-6 - 1e-9)["fn"]  # on the softening envelope, -1e-3 N
    assert f_before == pytest.approx(-1e-3, rel=1e-6)
    after = at(D_EQ + 4e-6 + 1e-9, d0=D_EQ)
    assert after["state"] == BROKEN and after["fn"] == 0.0
    # the contact then pushes only below D_0 = D_eq, continuously from zero
    r = at(D_EQ - 1e-9, state=BROKEN, d0=D_EQ)
    assert r["fn"] == pytest.approx(1e-3, rel=1e-6)


def test_irreversible_compression_alpha():
    # alpha = 2, compressed to D_min = D_eq - 2 um (2 N); unloading slope 2 K_n
    kw = dict(alpha=2.0, d_min=D_EQ - 2e-6)
    r = at(D_EQ - 1.5e-6, **kw)  # 2 N - 2e6 * 0.5e-6 = 1 N
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)
    # zero-force distance D_eq - (1 - 1/alpha)(D_eq - D_min) = D_eq - 1 um
    r = at(D_EQ - 1e-6, **kw)
    assert abs(r["fn"]) < 1e-9
    # beyond it, tension from the shifted zero with K_n: x = 0.5 um -> -0.5 N
    r = at(D_EQ - 0.5e-6, **kw)
    assert r["fn"] == pytest.approx(-0.5, rel=1e-9)
    # virgin loading beyond D_min moves D_min: D = D_eq - 3 um -> 3 N, D_min updated
    r = at(D_EQ - 3e-6, **kw)
    assert r["fn"] == pytest.approx(3.0, rel=1e-9) and r["d_min"] == pytest.approx(D_EQ - 3e-6)
    # alpha = 1 is elastic: same distance, same force, whatever D_min
    r = at(D_EQ - 1.5e-6, alpha=1.0, d_min=D_EQ - 2e-6)
    assert r["fn"] == pytest.approx(1.5, rel=1e-9)


def test_incremental_shear_eq5():
    # b moves by u = 0.1 um along y over the step; F_s = -K_s dU_s, tangent part of u
    u = 1e-7
    dt = 1e-8
    pb = np.array([D_EQ, u, 0.0])
    r = single_link((0, 0, 0), pb, ZERO, (0, u / dt, 0), dt, **BASE)
    n = pb / np.linalg.norm(pb)
    du = np.array([0, u, 0]) - u * n[1] * n
    np.testing.assert_allclose(r["fs"], -KN * XI * du, rtol=1e-9)
    assert abs(np.dot(r["fs"], n)) < 1e-12
    # magnitude by hand: ~ K_s u = 5e5 * 1e-7 = 0.05 N
    assert np.linalg.norm(r["fs"]) == pytest.approx(0.05, rel=1e-7)


def test_cohesive_mohr_coulomb_limit_eq13():
    # compression 1 N: F_s_max = c A + F_n tan(phi_i) = 1 + 1 * tan 4 deg = 1.069927 N
    fs_max = 1.0 + 1.0 * math.tan(math.radians(4))
    dt = 1e-8
    u = 1e-5  # trial K_s u = 5 N >> F_s_max
    pb = np.array([D_EQ - 1e-6, u, 0.0])
    d = np.linalg.norm(pb)
    r = single_link((0, 0, 0), pb, ZERO, (0, u / dt, 0), dt, **dict(BASE, d_eq=d + 1e-6))
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)
    assert np.linalg.norm(r["fs"]) == pytest.approx(fs_max, rel=1e-9)
    trial = KN * XI * u * (D_EQ - 1e-6) / d  # |tangent part of u| = u * cos(angle)
    # the slip removes the shear energy above the limit: (trial^2 - F_s_max^2) / (2 K_s)
    assert r["slip_energy"] == pytest.approx((trial ** 2 - fs_max ** 2) / (2 * KN * XI), rel=1e-6)
    assert r["state"] == INTACT  # sliding does not break a link


def test_cohesive_limit_uses_softened_normal_force():
    # on the softening branch, F_n = -1 N: F_s_max = 1 - tan(4 deg) = 0.930073 N
    dt = 1e-8
    u = 1e-5
    pb = np.array([D_EQ + 3e-6, u, 0.0])
    d = np.linalg.norm(pb)
    r = single_link((0, 0, 0), pb, ZERO, (0, u / dt, 0), dt, **dict(BASE, d_eq=d - 3e-6))
    assert r["fn"] == pytest.approx(-1.0, rel=1e-9)
    assert np.linalg.norm(r["fs"]) == pytest.approx(1 - math.tan(math.radians(4)), rel=1e-9)


def test_contact_friction_limit_eq16():
    # broken link compressed by 1 um: F_n = 1 N, F_s_max = tan 40 deg = 0.839100 N
    dt = 1e-8
    u = 1e-5
    pb = np.array([D_EQ - 1e-6, u, 0.0])
    d = np.linalg.norm(pb)
    r = single_link((0, 0, 0), pb, ZERO, (0, u / dt, 0), dt,
                    **dict(BASE, d_eq=d + 1e-6, state=BROKEN, d0=d + 1e-6))
    assert r["fn"] == pytest.approx(1.0, rel=1e-9)
    assert np.linalg.norm(r["fs"]) == pytest.approx(math.tan(math.radians(40)), rel=1e-9)
    # no normal force, no friction
    r = single_link((0, 0, 0), (D_EQ + 1e-6, u, 0), ZERO, (0, u / dt, 0), dt,
                    **dict(BASE, state=BROKEN))
    np.testing.assert_array_equal(r["fs"], [0.0, 0.0, 0.0])


def _rot_z(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_rigid_rotation_keeps_shear_magnitude_and_tangency():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n0 = rng.standard_normal(3)
        n0 /= np.linalg.norm(n0)
        fs = rng.standard_normal(3)
        fs -= fs.dot(n0) * n0
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        theta = rng.uniform(-2.5, 2.5)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + math.sin(theta) * k + (1 - math.cos(theta)) * k @ k
        n1 = rot @ n0
        out = np.array(rotate_shear(*fs, *n0, *n1))
        assert np.linalg.norm(out) == pytest.approx(np.linalg.norm(fs), rel=1e-9)
        assert abs(out.dot(n1)) < 1e-12 * max(1.0, np.linalg.norm(fs))
        if abs(axis.dot(n0)) < 1e-9:  # rotation about an axis normal to n0: exactly R fs
            np.testing.assert_allclose(out, rot @ fs, atol=1e-12)
    # a pair rotated about z in 1000 small steps carries its shear force rigidly
    n = np.array([1.0, 0, 0])
    fs = np.array([0, 0.3, 0.4])
    step = _rot_z(math.pi / 2 / 1000)
    for _ in range(1000):
        n_new = step @ n
        fs = np.array(rotate_shear(*fs, *n, *n_new))
        n = n_new
    np.testing.assert_allclose(fs, _rot_z(math.pi / 2) @ np.array([0, 0.3, 0.4]), atol=1e-12)


def test_fast_normal_path_selects_the_branch_and_declines_the_rare_ones():
    # elastic_normal computes every common branch and selects one: the same bits as
    # cohesive_normal where it accepts (ok), and it declines softening, rupture, the secant of
    # a damaged link in tension and NaN (the link loop then calls cohesive_normal).
    # alpha = 2, D_min = D_eq - 2 um: D_z = D_eq - (1 - 1/2) 2 um = D_eq - 1 um.
    from sdec_cli.kernels.laws import cohesive_normal, elastic_normal

    d_min = D_EQ - 2e-6
    cases = [  # (D, s, ok, F_n by hand)
        (D_EQ - 3e-6, 0.0, True, 3.0),    # virgin compression below D_min: K_n (D_eq - D)
        (D_EQ - 1.5e-6, 0.0, True, 1.0),  # unloading line: K_n 2 um - 2 K_n 0.5 um = 1 N
        (D_EQ + 0.5e-6, 0.0, True, -1.5),  # tension, x = 1.5 um < x_p: -K_n x = -1.5 N
        (D_EQ + 2e-6, 0.0, False, None),  # x = 3 um: softening envelope
        (D_EQ + 4e-6, 0.0, False, None),  # x = 5 um >= x_max = 4 um: rupture
        (D_EQ + 1e-6, 3e-6, False, None),  # damaged link in tension: secant
        (D_EQ - 1.5e-6, 3e-6, True, 1.0),  # damaged link in compression: full stiffness
        (float("nan"), 0.0, False, None),
    ]
    for d, s, ok, f_hand in cases:
        f, dm, accepted = elastic_normal(d, D_EQ, KN, FMAX, 1.0, 2.0, d_min, s)
        assert bool(accepted) == ok, (d, s)
        if ok:
            ref = cohesive_normal(d, D_EQ, KN, FMAX, 1.0, 2.0, d_min, s)
            assert (f, dm) == (ref[0], ref[1]) and not ref[3], (d, s)
            assert f == pytest.approx(f_hand, rel=1e-9), (d, s)
