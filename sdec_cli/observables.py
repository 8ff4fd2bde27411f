"""What is measured on a state: energies, link counts, element stress and strain.

``energies`` is a kernel over links and contacts (stored elastic energy, dissipation by
softening and irreversible compression); element stress (eq. 19) and the best-fit element strain
(Liao et al. 1997), computed only for snapshots, sum over the pairs in kernels too.  Tensors are
tension-positive.  Imports numba (via ``_jit``), numpy and the law kernels only.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli import portable
from sdec_cli.kernels import portable_kernels
from sdec_cli._jit import njit
from sdec_cli.kernels.forces import contact_stiffness
from sdec_cli.kernels.law_tail import tail_energy, tail_energy_factor
from sdec_cli.kernels.laws import (BROKEN, SOFTENING, cohesive_energy, pair_geometry,
                                   rate_beta)
from sdec_cli.state import PAPER_LAW, TAIL_LAW, State

ENERGY_KEYS = ("elastic", "softening", "rupture", "slip", "compaction")


@njit
def _pair_energies(pos, radius, li, lj, d_eq, area, state, fs, d_min, soft, rupture_work,
                   slip_work, law_id, breakable, tensile, beta, ci, cj, cfs, cslip, kappa, xi,
                   alpha, efac, knee_stress, knee_opening, dif, energy_exponent):
    """(stored, softening, rupture, slip, compaction) energy of the links and contacts; a
    link's stored and dissipated energy by its law id (a closed switch over state.LAWS), with
    its strength times its rate factor ``dif`` (no rows: 1) and its softening factor that of
    the rate law (laws.rate_beta with ``energy_exponent``)."""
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
        if law_id[l] != PAPER_LAW and law_id[l] != TAIL_LAW:
            continue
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
        fmax = tensile[l] * area[l]
        b_l = beta[l]
        tail = tail_energy_factor(knee_stress, knee_opening) if law_id[l] == TAIL_LAW else 0.0
        if dif.shape[0] > 0:
            fmax *= dif[l]
            b_l = rate_beta(b_l, dif[l], energy_exponent, tail)
        if law_id[l] == TAIL_LAW:
            st, di = tail_energy(d, d_eq[l], kn, fmax, b_l, alpha, d_min[l], soft[l],
                                 knee_stress, knee_opening)
        else:
            st, di = cohesive_energy(d, d_eq[l], kn, fmax, b_l, alpha, d_min[l], soft[l])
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
            kn = contact_stiffness(radius[a], radius[b], kappa, efac)
            stored += 0.5 * kn * (d0 - d) ** 2
            stored += 0.5 * (cfs[c, 0] ** 2 + cfs[c, 1] ** 2 + cfs[c, 2] ** 2) / (xi * kn)
    return stored, soft_diss, rupt, slip, comp_diss


def energies(state: State, law) -> dict:
    """Stored elastic energy and the dissipation by mechanism, J (``law``: integrate.Law).
    With free rotations also ``moment`` (the elastic energy of the rolling and twisting
    springs) and ``rolling`` (their plastic work)."""
    e, lk, c = state.elements, state.links, state.contacts
    stored, soft, rupt, slip, comp = _pair_energies(
        e.pos, e.radius, lk.i, lk.j, lk.d_eq, lk.area, lk.state, lk.fs, lk.d_min, lk.soft,
        lk.rupture_work, lk.slip_work, lk.law_id, lk.breakable, lk.tensile, lk.beta, c.i, c.j,
        c.fs, c.slip_work, law.kappa, law.xi, law.alpha, law.efac, law.knee_stress,
        law.knee_opening, lk.dif, law.rate_energy_exponent)
    out = dict(elastic=stored, softening=soft, rupture=rupt, slip=slip + c.retired_slip,
               compaction=comp)
    if law.rotations:
        out["moment"] = _moment_energy(e.radius, lk.i, lk.j, lk.d_eq, lk.area, lk.mr, lk.mt,
                                       law.kappa * law.xi, law.beta_r, law.beta_t)
        out["rolling"] = float(lk.roll_work.sum())
    return out


@njit
def _moment_energy(radius, li, lj, d_eq, area, mr, mt, kappa_xi, beta_r, beta_t):
    """Elastic energy of the links' rolling and twisting springs, |M_r|^2 / 2 K_r + M_t^2 /
    2 K_t (K = beta K_s R_a R_b; a zero stiffness holds no moment)."""
    total = 0.0
    for l in range(li.shape[0]):
        k0 = kappa_xi * area[l] / d_eq[l] * radius[li[l]] * radius[lj[l]]
        if beta_r > 0.0:
            total += 0.5 * (mr[l, 0] ** 2 + mr[l, 1] ** 2 + mr[l, 2] ** 2) / (beta_r * k0)
        if beta_t > 0.0:
            total += 0.5 * mt[l] * mt[l] / (beta_t * k0)
    return total


def rotational_kinetic_energy(state: State, dt: float) -> float:
    """Kinetic energy of the rotations, ``1/2 I w_{n-1/2} . w_{n+1/2}`` (as
    :func:`kinetic_energy`); 0 with rotations blocked."""
    e = state.elements
    if not len(e.inertia):
        return 0.0
    return _kinetic(e.angvel, e.torque, np.zeros_like(e.torque), e.inertia, e.bc_id, dt)


def kinetic_energy(state: State, dt: float) -> float:
    """Kinetic energy of the specimen at the current time.

    Velocities are stored at the half step before; with the next half-step velocity
    ``v_{n+1/2} = v_{n-1/2} + dt F_n / m`` (undamped) the kinetic energy is
    ``1/2 m v_{n-1/2} . v_{n+1/2}``, the form that leapfrog conserves exactly (with the elastic
    energy at x_n) for a linear system, so the energy balance shows no spurious oscillation.
    """
    e = state.elements
    return _kinetic(e.vel, e.force, e.ext_force, e.mass, e.bc_id, dt)


@njit
def _kinetic(vel, force, ext_force, mass, bc_id, dt):
    """Over the free elements (prescribed ones are the platens' business: their work is
    counted as external work), with the applied forces."""
    total = 0.0
    for e in range(mass.shape[0]):
        if bc_id[e] == 0:
            w = 0.0
            for k in range(3):
                w += vel[e, k] * (vel[e, k] + dt * (force[e, k] + ext_force[e, k]) / mass[e])
            total += mass[e] * w
    return 0.5 * total


def balance_row(sim) -> dict:
    """The energy and link-count columns every programme's history shares (J, counts), and
    the kinetic over the elastic energy."""
    from sdec_cli.kernels.integrate import TOUCHING

    st = sim.state
    en = energies(st, sim.law)
    kin = kinetic_energy(st, sim.dt)
    damp = float(st.elements.damp_work.sum())
    if sim.law.rotations:  # in the same columns: kinetic, elastic, damping, slip
        kin += rotational_kinetic_energy(st, sim.dt)
        en["elastic"] += en["moment"]
        en["slip"] += en["rolling"]
        damp += float(st.elements.spin_damp_work.sum())
    work = sim.external_work()
    accounted = (en["elastic"] + kin + damp + en["slip"] + en["softening"] + en["rupture"]
                 + en["compaction"])
    counts = link_counts(st)
    return dict(kinetic_J=kin, elastic_J=en["elastic"], external_work_J=work, damping_J=damp,
                slip_J=en["slip"], softening_J=en["softening"], rupture_J=en["rupture"],
                compaction_J=en["compaction"],
                energy_error=(work - accounted) / max(abs(work), 1e-300),
                links_intact=counts["intact"], links_softening=counts["softening"],
                links_broken=counts["broken"], contacts_touching=int(sim.acc[TOUCHING]),
                kinetic_to_elastic=kin / max(en["elastic"], 1e-300))


def force_imbalance(f_bottom: float, f_top: float) -> float:
    """|F_bottom + F_top| / max |F|: 0 when the two platens carry the same load."""
    return abs(f_bottom + f_top) / max(abs(f_bottom), abs(f_top), 1e-300)


def link_counts(state: State) -> dict:
    st = state.links.state
    return dict(intact=int(np.sum(st == 0)), softening=int(np.sum(st == SOFTENING)),
                broken=int(np.sum(st == BROKEN)))


@njit
def _stress_sums(pos, radius, pi, pj, fvec, sig):
    """sig[a] += (force of b on a) (x) (x_ab - x_a) over the pairs, both ends (eq. 19)."""
    for p in range(pi.shape[0]):
        a = pi[p]
        b = pj[p]
        d0 = pos[b, 0] - pos[a, 0]
        d1 = pos[b, 1] - pos[a, 1]
        d2 = pos[b, 2] - pos[a, 2]
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        h = radius[a] + radius[b] - dist
        wa = (radius[a] - 0.5 * h) / dist   # x_ab - x_a = wa d
        wb = -(radius[b] - 0.5 * h) / dist  # x_ab - x_b = wb d
        for r in range(3):
            f = fvec[p, r]  # force of a on b; b on a is -f
            sig[a, r, 0] -= f * wa * d0
            sig[a, r, 1] -= f * wa * d1
            sig[a, r, 2] -= f * wa * d2
            sig[b, r, 0] += f * wb * d0
            sig[b, r, 1] += f * wb * d1
            sig[b, r, 2] += f * wb * d2


def element_stress(state: State, phi_g: float) -> np.ndarray:
    """Eq. 19: sigma_a = 1/V_a sum_b F(b on a) (x) (x_ab - x_a), symmetrised, V_a = 4/3 pi R^3 / phi_g.

    Returns (n, 3, 3), tension-positive.  The sums are a kernel: no (pairs, 3, 3) temporaries,
    so a snapshot of a million elements needs no more than its (n, 3, 3) result.
    """
    e, lk, c = state.elements, state.links, state.contacts
    sig = np.zeros((e.n, 3, 3))
    _stress_sums(e.pos, e.radius, lk.i, lk.j, lk.fvec, sig)
    _stress_sums(e.pos, e.radius, c.i, c.j, c.fvec, sig)
    vol = 4.0 / 3.0 * math.pi * portable.cube(e.radius) / phi_g
    sig /= vol[:, None, None]
    return 0.5 * (sig + np.transpose(sig, (0, 2, 1)))


@njit
def _strain_sums(pos, pos0, li, lj, a, b):
    """a[e] += du (x) l, b[e] += l (x) l over the initial links of e (both ends)."""
    for p in range(li.shape[0]):
        i = li[p]
        j = lj[p]
        for r in range(3):
            l_r = pos0[j, r] - pos0[i, r]
            du_r = (pos[j, r] - pos0[j, r]) - (pos[i, r] - pos0[i, r])
            for s in range(3):
                l_s = pos0[j, s] - pos0[i, s]
                a[i, r, s] += du_r * l_s
                a[j, r, s] += du_r * l_s  # (-du) (x) (-l) = du (x) l
                b[i, r, s] += l_r * l_s
                b[j, r, s] += l_r * l_s


def element_strain(state: State) -> np.ndarray:
    """Best-fit strain of each element over its initial links (Liao et al. 1997).

    ``eps_a = sym[(sum du (x) l)(sum l (x) l)^-1]`` with ``l`` the initial branch vector and
    ``du`` the relative displacement; (n, 3, 3), tension-positive.  ``sum l (x) l`` is inverted
    directly where it is well conditioned, by the pseudo-inverse where an element's links do
    not span three dimensions.
    """
    e, lk = state.elements, state.links
    a = np.zeros((e.n, 3, 3))
    b = np.zeros((e.n, 3, 3))
    _strain_sums(e.pos, e.pos0, lk.i, lk.j, a, b)
    inv = np.zeros_like(b)
    portable_kernels.sym3_pinv(b, inv, 1e-9)
    eps = np.empty_like(a)
    portable_kernels.matmul3(a, inv, eps)
    return 0.5 * (eps + np.transpose(eps, (0, 2, 1)))


def damage(state: State) -> np.ndarray:
    """Fraction of each element's initial links that are broken."""
    e, lk = state.elements, state.links
    total = np.bincount(lk.i, minlength=e.n) + np.bincount(lk.j, minlength=e.n)
    br = lk.state == BROKEN
    broken = np.bincount(lk.i[br], minlength=e.n) + np.bincount(lk.j[br], minlength=e.n)
    return np.where(total > 0, broken / np.maximum(total, 1), 0.0)
