"""Free rotations (material.rotations = "free", sdec_cli/kernels/rotations.py): two-element cases
worked out by hand (rolling and twisting moments, their plastic limits, the torque of a shear
force, a rigid rotation of a pair), a whole specimen rotated rigidly, energy conservation
without damping, thread-count independence and the critical step.

Elements are made very heavy where the velocities are prescribed by hand: their kicks then
change nothing and the step follows the given motion exactly."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdec_cli.observables import (element_stress, energies, kinetic_energy,
                                  rotational_kinetic_energy)

from sdec_cli.kernels.laws import BROKEN

from test_engine import STRONG, cubic_lattice, make_sim

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
R = 1e-3
HEAVY = 1e30
FREE = {"rotations": "free"}


def pair(material=None, gap=0.0):
    """Two equal elements linked along x (D = 2R + gap), both free, very heavy."""
    mat = dict(STRONG, rotations="free", **(material or {}))
    sim = make_sim([[0, 0, 0], [2 * R + gap, 0, 0]], [R, R], [0, 0], material=mat)
    assert sim.state.links.m == 1
    heavy(sim)
    return sim


def heavy(sim):
    e = sim.state.elements
    e.mass[:] = HEAVY
    e.inertia[:] = HEAVY


def stiffnesses(sim):
    lk, law = sim.state.links, sim.law
    kn = law.kappa * lk.area[0] / lk.d_eq[0]
    ks = law.xi * kn
    return kn, ks, ks * R * R  # K_n, K_s, K_s R_a R_b


def test_opposite_spins_make_the_rolling_moment_by_hand_and_no_force():
    sim = pair({"rolling_strength": 100.0})
    e = sim.state.elements
    w = 2.0  # rad/s about y, a and b opposite: the contact point does not move
    e.angvel[0] = (0, -w, 0)
    e.angvel[1] = (0, w, 0)
    sim.advance(100)
    _, _, k0 = stiffnesses(sim)
    theta = 2 * w * 100 * sim.dt  # relative rotation of b about y
    m = -1.0 * k0 * theta  # rolling_stiffness 1
    np.testing.assert_allclose(e.torque[1], [0, m, 0], rtol=1e-9, atol=1e-12 * abs(m))
    np.testing.assert_allclose(e.torque[0], [0, -m, 0], rtol=1e-9, atol=1e-12 * abs(m))
    assert np.abs(sim.state.links.fvec).max() < 1e-9 * abs(m) / R
    en = energies(sim.state, sim.law)
    assert en["moment"] == pytest.approx(0.5 * m * m / k0, rel=1e-9)
    assert en["rolling"] == 0.0


def test_rolling_moment_stops_at_its_strength_and_books_the_plastic_work():
    eta = 1e-3
    sim = pair({"rolling_strength": eta, "tensile_strength": 7e6})
    e, lk = sim.state.elements, sim.state.links
    _, _, k0 = stiffnesses(sim)
    limit = eta * R * 7e6 * lk.area[0]  # eta_r R_min (T A + F_n), F_n = 0
    dtheta = limit / (k0 * 500.5)  # at its strength after 500.5 steps
    w = 0.5 * dtheta / sim.dt
    e.angvel[0] = (0, -w, 0)
    e.angvel[1] = (0, w, 0)
    sim.advance(500)
    assert np.linalg.norm(lk.mr[0]) == pytest.approx(500 * k0 * dtheta, rel=1e-9)
    assert lk.roll_work[0] == 0.0
    sim.advance(1500)
    np.testing.assert_allclose(np.linalg.norm(lk.mr[0]), limit, rtol=1e-12)
    theta = dtheta * 2000
    # the work of the moment at its limit over the plastic rotation (within K_r dtheta / 2
    # per step: 1e-3 of it)
    plastic = limit * (theta - limit / k0)
    # the work of the applied moments (the trapezoid over each step): the plastic work to
    # 1e-6 (the booking of the spring's trial energy was 1e-3 above it, K_r dtheta / 2 a step)
    assert lk.roll_work[0] == pytest.approx(plastic, rel=1e-6)
    en = energies(sim.state, sim.law)
    assert en["moment"] == pytest.approx(0.5 * limit * limit / k0, rel=1e-9)


def test_twisting_moment_and_its_limit_from_the_shear_strength():
    eta = 1e-3
    sim = pair({"twisting_strength": eta, "cohesion": 3.5e6, "tensile_strength": 1e15})
    e, lk = sim.state.elements, sim.state.links
    _, _, k0 = stiffnesses(sim)
    limit = eta * R * 3.5e6 * lk.area[0]  # eta_t R_min (c A + F_n tan phi_i), F_n = 0
    dtheta = limit / (k0 * 200.5)
    w = 0.5 * dtheta / sim.dt  # about the link's axis x
    e.angvel[0] = (-w, 0, 0)
    e.angvel[1] = (w, 0, 0)
    sim.advance(10)
    theta = 10 * dtheta
    assert lk.mt[0] == pytest.approx(-k0 * theta, rel=1e-9)
    np.testing.assert_allclose(e.torque[1], [-k0 * theta, 0, 0], rtol=1e-9)
    np.testing.assert_allclose(e.torque[0], [k0 * theta, 0, 0], rtol=1e-9)
    assert np.abs(lk.mr[0]).max() < 1e-12 * k0 * theta and np.abs(lk.fvec[0]).max() == 0.0
    sim.advance(600)
    assert lk.mt[0] == pytest.approx(-limit, rel=1e-12)
    assert lk.roll_work[0] == pytest.approx(limit * (610 * dtheta - limit / k0), rel=1e-5)


def test_an_open_contact_that_rolls_takes_no_moment_and_no_work():
    """A broken link whose elements are apart lets go of its moment: turning its elements
    against each other applies no torque, so it dissipates nothing (the booking of each step's
    trial spring energy, K_r dtheta^2 / 2, made work out of nothing: the energy books of free
    rotations after a rupture were off by many times the work done)."""
    sim = pair()
    e, lk = sim.state.elements, sim.state.links
    lk.state[0] = BROKEN
    e.pos[1, 0] += 0.1 * R  # apart: an open contact
    w = 50.0
    e.angvel[0] = (0, -w, w)
    e.angvel[1] = (w, w, 0)
    sim.advance(300)
    assert np.abs(lk.mr[0]).max() == 0.0 and lk.mt[0] == 0.0
    assert np.abs(e.torque).max() == 0.0
    assert lk.roll_work[0] == 0.0


def test_a_shear_force_makes_the_torques_of_its_lever_arms():
    sim = pair(gap=0.2 * R)  # D = 2.2 R: the contact point in the middle, arms 1.1 R
    e, lk = sim.state.elements, sim.state.links
    e.vel[1] = (0, 0, 0.01)  # b slides along z
    sim.advance(50)
    f = lk.fvec[0]
    _, ks, _ = stiffnesses(sim)
    assert f[2] == pytest.approx(-ks * 0.01 * 50 * sim.dt, rel=1e-3)
    n = (e.pos[1] - e.pos[0]) / np.linalg.norm(e.pos[1] - e.pos[0])
    arm = 0.5 * np.linalg.norm(e.pos[1] - e.pos[0])
    np.testing.assert_allclose(e.torque[1], -arm * np.cross(n, f), rtol=1e-9)
    np.testing.assert_allclose(e.torque[0], -arm * np.cross(n, f), rtol=1e-9)
    # angular momentum: the torques and the moment of the force pair sum to 0
    total = e.torque[0] + e.torque[1] + np.cross(e.pos[1] - e.pos[0], f)
    assert np.abs(total).max() < 1e-12 * np.abs(e.torque[1]).max()
    assert e.torque[1][1] < 0  # pushed along -z at its point -l_b x: a torque about -y


def test_a_spin_of_one_element_shears_its_contact_point():
    """b spinning alone about z moves its contact point (-R n) along -w R y: the shear of a
    displacement -w R t y, the force on b +K_s w R t y."""
    sim = pair()
    e, lk = sim.state.elements, sim.state.links
    w = 1.0
    e.angvel[1] = (0, 0, w)
    sim.advance(20)
    _, ks, k0 = stiffnesses(sim)
    t = 20 * sim.dt
    np.testing.assert_allclose(lk.fvec[0], [0, ks * w * R * t, 0], rtol=1e-9,
                               atol=1e-12 * ks * w * R * t)
    assert lk.mr[0][2] == pytest.approx(-k0 * w * t, rel=1e-9)


def rotate_rigidly(sim, omega, steps):
    """Move every element as one rigid body turning at ``omega`` (rad/s, a vector) about the
    centre: each step the chord velocity that puts it on its circle, and the spin omega."""
    e = sim.state.elements
    axis = np.asarray(omega, float)
    rate = np.linalg.norm(axis)
    k = axis / rate
    c = e.pos.mean(axis=0)
    ang = rate * sim.dt
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rot = np.eye(3) + math.sin(ang) * kx + (1 - math.cos(ang)) * kx @ kx
    for _ in range(steps):
        x = e.pos - c
        e.vel[:] = (x @ rot.T - x) / sim.dt
        if len(e.angvel):
            e.angvel[:] = axis
        sim.advance(1)


def test_a_pair_turned_rigidly_makes_no_force_and_no_moment():
    sim = pair()
    omega = np.array([0.3, -1.0, 0.5]) * 100.0
    steps = 400
    rotate_rigidly(sim, omega, steps)
    lk = sim.state.links
    _, ks, _ = stiffnesses(sim)
    theta = np.linalg.norm(omega) * steps * sim.dt  # about 0.01 rad
    scale = ks * 2 * R * theta  # what a blocked rotation makes (K_s D theta)
    assert np.abs(lk.fvec[0]).max() < 1e-9 * scale
    assert np.abs(lk.mr[0]).max() < 1e-9 * scale * R and abs(lk.mt[0]) < 1e-9 * scale * R
    blocked = make_sim([[0, 0, 0], [2 * R, 0, 0]], [R, R], [0, 0], material=STRONG)
    heavy_blocked = blocked.state.elements
    heavy_blocked.mass[:] = HEAVY
    rotate_rigidly(blocked, omega, steps)
    assert np.linalg.norm(blocked.state.links.fvec[0]) > 0.5 * scale  # the test can fail


def specimen(material, n=5, seed=3):
    r = 0.5e-3
    rng = np.random.default_rng(seed)
    pos = cubic_lattice(n, n, n, r) + rng.uniform(-0.05 * r, 0.05 * r, (n ** 3, 3))
    radius = r * rng.uniform(0.9, 1.1, n ** 3)
    return make_sim(pos, radius, np.zeros(n ** 3),
                    material=dict(STRONG, interaction_range=1.5, **material))


@pytest.mark.parametrize("rotations", ["free", "blocked"])
def test_a_specimen_turned_rigidly_by_1e_3_rad_carries_no_stress(rotations):
    sim = specimen({"rotations": rotations})
    e = sim.state.elements
    e.mass[:] = HEAVY
    if len(e.inertia):
        e.inertia[:] = HEAVY
    steps = 250
    omega = np.array([1.0, 2.0, -0.5])
    omega *= 1e-3 / (np.linalg.norm(omega) * steps * sim.dt)  # 1e-3 rad in all
    rotate_rigidly(sim, omega, steps)
    young = 30e9
    peak = np.abs(element_stress(sim.state, sim.phi_g)).max()
    if rotations == "free":
        assert peak < 1e-6 * young, peak / young
    else:  # the paper's blocked rotations resist a rigid rotation: the test can fail
        assert peak > 1e-5 * young, peak / young


def test_undamped_free_rotations_conserve_energy():
    sim = specimen(FREE)
    e = sim.state.elements
    z = e.pos[:, 2]
    phase = np.pi * (z - z.min()) / np.ptp(z)
    e.vel[:, 0] = 0.05 * np.sin(phase)
    e.angvel[:, 1] = 50.0 * np.cos(phase)

    def total():
        en = energies(sim.state, sim.law)
        return (kinetic_energy(sim.state, sim.dt) + rotational_kinetic_energy(sim.state, sim.dt)
                + en["elastic"] + en["moment"]), en

    e0, _ = total()
    totals = []
    for _ in range(20):
        sim.advance(100)
        t, en = total()
        totals.append(t)
    assert np.all(np.abs(np.array(totals) - e0) / e0 < 1e-4)
    assert en["moment"] > 0.01 * e0 and en["elastic"] > 0.05 * e0  # energy moved around
    assert rotational_kinetic_energy(sim.state, sim.dt) > 0.01 * e0


def test_damping_of_the_rotations_is_booked():
    sim = specimen(FREE)
    sim.law = sim.law._replace(damping=0.4)
    e = sim.state.elements
    e.angvel[:, 1] = 50.0 * np.cos(np.arange(e.n))
    en0 = rotational_kinetic_energy(sim.state, sim.dt)
    sim.advance(1000)
    en = energies(sim.state, sim.law)
    held = (kinetic_energy(sim.state, sim.dt) + rotational_kinetic_energy(sim.state, sim.dt)
            + en["elastic"] + en["moment"])
    damped = e.damp_work.sum() + e.spin_damp_work.sum()
    assert e.spin_damp_work.sum() > 0.1 * en0
    assert held + damped == pytest.approx(en0, rel=1e-4)


def test_critical_step_counts_the_rotations_and_bounds_it():
    free = specimen(FREE)
    blocked = specimen({})
    assert free.dt_crit < blocked.dt_crit  # the rotations add stiff modes
    assert free.dt_crit_bound <= free.dt_crit
    # a step of 0.95 of the critical one stays stable without damping, 1.1 of it grows
    for factor, stable in ((0.95, True), (1.1, False)):
        sim = specimen(FREE)
        sim.dt = factor * sim.dt_crit
        rng = np.random.default_rng(1)
        sim.state.elements.vel[:] = rng.standard_normal((sim.state.elements.n, 3)) * 1e-3
        sim.state.elements.angvel[:] = rng.standard_normal((sim.state.elements.n, 3))
        sim.advance(2000)
        top = np.abs(sim.state.elements.angvel).max()
        assert (top < 100.0) if stable else (top > 1e6), (factor, top)


PROBE = """
import json, sys
sys.path[:0] = [{root!r}, {here!r}]
import numba
import numpy as np
from test_engine import digest, make_sim

out = {{}}
for k in (1, 2, 16):
    rng = np.random.default_rng(5)
    n = 200
    r = rng.uniform(0.3e-3, 0.9e-3, n)
    pos = rng.uniform(0, 0.01, (n, 3))
    sim = make_sim(pos, r, np.zeros(n), material={{"interaction_range": 1.0,
                   "tensile_strength": 3e7, "cohesion": 6e7, "rotations": "free",
                   "rolling_strength": 0.05, "twisting_strength": 0.05}})
    sim.state.elements.vel[:] = rng.standard_normal((n, 3)) * 2.0
    sim.state.elements.angvel[:] = rng.standard_normal((n, 3)) * 2e3
    numba.set_num_threads(k)
    for _ in range(20):
        sim.advance(50)
    lk = sim.state.links
    out[str(k)] = [digest(sim.state_arrays()), np.bincount(lk.state, minlength=3).tolist(),
                   float(lk.roll_work.sum())]
print(json.dumps(out))
"""


@pytest.mark.slow
def test_free_rotations_give_the_same_bits_on_1_2_and_16_threads():
    code = PROBE.format(root=str(ROOT), here=str(HERE))
    env = dict(os.environ, NUMBA_NUM_THREADS="16")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = json.loads(done.stdout.strip().splitlines()[-1])
    assert runs["1"] == runs["2"] == runs["16"]
    states = runs["1"][1]
    assert states[1] + states[2] > 0 and runs["1"][2] > 0  # links broke, moments slipped


def shaken_books(material, steps=2000):
    """(largest relative change of the books, roll work / energy given) of a specimen given
    random velocities and spins, without damping, over ``steps`` steps: links break, moments
    reach their strengths, broken pairs open and keep turning."""
    sim = specimen(dict(FREE, tensile_strength=3e6, cohesion=6e6, **material))
    e = sim.state.elements
    rng = np.random.default_rng(2)
    e.vel[:] = rng.standard_normal(e.vel.shape) * 2.0
    e.angvel[:] = rng.standard_normal(e.angvel.shape) * 3e3

    def total():
        en = energies(sim.state, sim.law)
        return (kinetic_energy(sim.state, sim.dt) + rotational_kinetic_energy(sim.state, sim.dt)
                + sum(en[k] for k in ("elastic", "moment", "slip", "rolling", "rupture",
                                      "softening", "compaction")))

    e0 = total()
    worst = 0.0
    for _ in range(steps // 100):
        sim.advance(100)
        worst = max(worst, abs(total() - e0) / e0)
    assert np.sum(sim.state.links.state == BROKEN) > 0.5 * sim.state.links.m
    return worst, sim.state.links.roll_work.sum() / e0


def test_a_shaken_specimen_keeps_its_books_with_moments_as_without():
    """What the specimen holds and has dissipated stays the energy it was given, with the
    moment springs and the shear rupture as closely as without moment springs (what is left
    is the translational law's own O(du) terms of a violent shaking); booking the energy a
    clip took from the trial moment made it more than 20 times the energy given."""
    springs, rolled = shaken_books({"shear_fracture_energy": 5.0})
    none, _ = shaken_books({"shear_fracture_energy": 5.0, "rolling_stiffness": 0.0,
                            "twisting_stiffness": 0.0})
    assert rolled > 0.0  # moments did slip
    assert springs < 1.5 * none + 0.02, (springs, none)
