"""What is measured on a state: energies, link counts, element stress and strain.

``energies`` is a kernel over links and contacts (stored elastic energy, dissipation by
softening and irreversible compression); element stress (eq. 19) and the best-fit element strain
(Liao et al. 1997) are vectorised numpy, computed only for snapshots.  Tensors are
tension-positive.  Imports numba (via ``_jit``), numpy and the law kernels only.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli._jit import njit
from sdec_cli.forces import ALPHA, BETA, KAPPA, TENSILE, XI, contact_stiffness
from sdec_cli.laws import BROKEN, SOFTENING, cohesive_energy, pair_geometry
from sdec_cli.state import SPECIMEN, State

ENERGY_KEYS = ("elastic", "softening", "rupture", "slip", "compaction")


@njit
def _pair_energies(pos, radius, li, lj, d_eq, area, state, fs, d_min, soft, rupture_work,
                   slip_work, breakable, ci, cj, cfs, cslip, law):
    kappa = law[KAPPA]
    xi = law[XI]
    t_str = law[TENSILE]
    beta = law[BETA]
    alpha = law[ALPHA]
    stored = 0.0
    soft_diss = 0.0
    comp_diss = 0.0
    rupt = 0.0
    slip = 0.0
    for l in range(li.shape[0]):
        a = li[l]
        b = lj[l]
        kn = kappa * area[l] / d_eq[l]
        ks = xi * kn
        d, _, _, _ = pair_geometry(pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1],
                                   pos[b, 2])
        shear = 0.5 * (fs[l, 0] ** 2 + fs[l, 1] ** 2 + fs[l, 2] ** 2) / ks
        slip += slip_work[l]
        rupt += rupture_work[l]
        if not breakable[l]:  # glued platen link: linear elastic
            stored += 0.5 * kn * (d - d_eq[l]) ** 2 + shear
            continue
        if state[l] == BROKEN:
            rs = radius[a] + radius[b]
            d0 = d_eq[l] if d_eq[l] < rs else rs
            if d < d0:
                stored += 0.5 * kn * (d0 - d) ** 2
            stored += shear
            continue
        st, di = cohesive_energy(d, d_eq[l], kn, t_str * area[l], beta, alpha, d_min[l],
                                 soft[l])
        stored += st + shear
        if soft[l] > 0.0:
            comp = d_eq[l] - d_min[l]
            c_part = 0.5 * kn * comp * comp * (1.0 - 1.0 / alpha)
            comp_diss += c_part
            soft_diss += di - c_part
        else:
            comp_diss += di
    for c in range(ci.shape[0]):
        a = ci[c]
        b = cj[c]
        slip += cslip[c]
        d, _, _, _ = pair_geometry(pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1],
                                   pos[b, 2])
        d0 = radius[a] + radius[b]
        if d < d0:
            kn = contact_stiffness(radius[a], radius[b], law)
            stored += 0.5 * kn * (d0 - d) ** 2
            stored += 0.5 * (cfs[c, 0] ** 2 + cfs[c, 1] ** 2 + cfs[c, 2] ** 2) / (xi * kn)
    return stored, soft_diss, rupt, slip, comp_diss


def energies(state: State, law_vec: np.ndarray) -> dict:
    """Stored elastic energy and the dissipation by mechanism, J."""
    e, lk, c = state.elements, state.links, state.contacts
    stored, soft, rupt, slip, comp = _pair_energies(
        e.pos, e.radius, lk.i, lk.j, lk.d_eq, lk.area, lk.state, lk.fs, lk.d_min, lk.soft,
        lk.rupture_work, lk.slip_work, lk.breakable, c.i, c.j, c.fs, c.slip_work, law_vec)
    return dict(elastic=stored, softening=soft, rupture=rupt, slip=slip + c.retired_slip,
                compaction=comp)


def kinetic_energy(state: State, dt: float) -> float:
    """Kinetic energy of the specimen at the current time.

    Velocities are stored at the half step before; with the next half-step velocity
    ``v_{n+1/2} = v_{n-1/2} + dt F_n / m`` (undamped) the kinetic energy is
    ``1/2 m v_{n-1/2} . v_{n+1/2}``, the form that leapfrog conserves exactly (with the elastic
    energy at x_n) for a linear system, so the energy balance shows no spurious oscillation.
    """
    e = state.elements
    return _kinetic(e.vel, e.force, e.mass, e.group, dt)


@njit
def _kinetic(vel, force, mass, group, dt):
    total = 0.0
    for e in range(mass.shape[0]):
        if group[e] == SPECIMEN:
            w = 0.0
            for k in range(3):
                w += vel[e, k] * (vel[e, k] + dt * force[e, k] / mass[e])
            total += mass[e] * w
    return 0.5 * total


def balance_row(sim) -> dict:
    """The energy and link-count columns every programme's history shares (J, counts)."""
    from sdec_cli.integrate import EXT_WORK, TOUCHING

    st = sim.state
    en = energies(st, sim.law_vec)
    kin = kinetic_energy(st, sim.dt)
    damp = float(st.elements.damp_work.sum())
    work = float(sim.acc[EXT_WORK])
    accounted = (en["elastic"] + kin + damp + en["slip"] + en["softening"] + en["rupture"]
                 + en["compaction"])
    counts = link_counts(st)
    return dict(kinetic_J=kin, elastic_J=en["elastic"], external_work_J=work, damping_J=damp,
                slip_J=en["slip"], softening_J=en["softening"], rupture_J=en["rupture"],
                compaction_J=en["compaction"],
                energy_error=(work - accounted) / max(abs(work), 1e-300),
                links_intact=counts["intact"], links_softening=counts["softening"],
                links_broken=counts["broken"], contacts_touching=int(sim.acc[TOUCHING]))


def link_counts(state: State) -> dict:
    st = state.links.state
    return dict(intact=int(np.sum(st == 0)), softening=int(np.sum(st == SOFTENING)),
                broken=int(np.sum(st == BROKEN)))


def element_stress(state: State, phi_g: float) -> np.ndarray:
    """Eq. 19: sigma_a = 1/V_a sum_b F(b on a) (x) (x_ab - x_a), symmetrised, V_a = 4/3 pi R^3 / phi_g.

    Returns (n, 3, 3), tension-positive.
    """
    e, lk, c = state.elements, state.links, state.contacts
    n = e.n
    sig = np.zeros((n, 3, 3))
    for i, j, f in ((lk.i, lk.j, lk.fvec), (c.i, c.j, c.fvec)):
        if len(i) == 0:
            continue
        d = e.pos[j] - e.pos[i]
        dist = np.linalg.norm(d, axis=1)
        nrm = d / dist[:, None]
        h = e.radius[i] + e.radius[j] - dist
        arm_a = (e.radius[i] - 0.5 * h)[:, None] * nrm   # x_ab - x_a
        arm_b = -(e.radius[j] - 0.5 * h)[:, None] * nrm  # x_ab - x_b
        # force of b on a is -f, force of a on b is +f
        np.add.at(sig, i, np.einsum("mi,mj->mij", -f, arm_a))
        np.add.at(sig, j, np.einsum("mi,mj->mij", f, arm_b))
    vol = 4.0 / 3.0 * math.pi * e.radius ** 3 / phi_g
    sig /= vol[:, None, None]
    return 0.5 * (sig + np.transpose(sig, (0, 2, 1)))


def element_strain(state: State) -> np.ndarray:
    """Best-fit strain of each element over its initial links (Liao et al. 1997).

    ``eps_a = sym[(sum du (x) l)(sum l (x) l)^-1]`` with ``l`` the initial branch vector and
    ``du`` the relative displacement; (n, 3, 3), tension-positive.
    """
    e, lk = state.elements, state.links
    u = e.pos - e.pos0
    l = e.pos0[lk.j] - e.pos0[lk.i]
    du = u[lk.j] - u[lk.i]
    a = np.zeros((e.n, 3, 3))
    b = np.zeros((e.n, 3, 3))
    ul = np.einsum("mi,mj->mij", du, l)
    ll = np.einsum("mi,mj->mij", l, l)
    for idx in (lk.i, lk.j):  # (-du) (x) (-l) = du (x) l: both ends see the same products
        np.add.at(a, idx, ul)
        np.add.at(b, idx, ll)
    eps = a @ np.linalg.pinv(b)
    return 0.5 * (eps + np.transpose(eps, (0, 2, 1)))


def damage(state: State) -> np.ndarray:
    """Fraction of each element's initial links that are broken."""
    e, lk = state.elements, state.links
    total = np.bincount(lk.i, minlength=e.n) + np.bincount(lk.j, minlength=e.n)
    br = lk.state == BROKEN
    broken = np.bincount(lk.i[br], minlength=e.n) + np.bincount(lk.j[br], minlength=e.n)
    return np.where(total > 0, broken / np.maximum(total, 1), 0.0)
