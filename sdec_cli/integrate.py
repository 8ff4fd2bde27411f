"""[kernels] Leapfrog time stepping, local damping, prescribed platens, critical time step.

One call of :func:`advance` makes many steps without returning to Python: per step it sets the
platen velocities from the programme, kicks and drifts the elements (translations only: rotations
are blocked, as in the paper), computes link and contact forces at the new positions and adds
them onto the elements (race-free, group by group: :mod:`sdec_cli.partition`), sums the platen
forces and the external work.  It returns a status instead of raising:

* ``DONE``: all steps made;
* ``REBUILD``: an element moved more than the Verlet trigger since the contact list was built;
  the caller rebuilds the list and calls again (the state is consistent: a whole step was made);
* ``NONFINITE``: a velocity became non-finite; ``info`` is the element index.

Between steps the state is ``(x_n, v_{n-1/2}, F_n)``; the damping of Cundall,
``F_k <- F_k - lambda |F_k| sign(v_k)``, uses ``v_{n-1/2}``.  Imports numba (via ``_jit``),
numpy and the force kernels only.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli._jit import njit, njit_inline, pjit, prange
from sdec_cli.forces import contact_range, link_range

DONE, REBUILD, NONFINITE = 0, 1, 2

# programme modes: how the platens move
THREE_PHASE, TABULATED, BAR_COUPLED = 0, 1, 2

# accumulator slots (acc array)
EXT_WORK, BROKEN_COUNT, F_BOTTOM, F_TOP, V_BOTTOM, V_TOP, TOUCHING, N_ACC = 0, 1, 2, 3, 4, 5, 6, 8


@njit
def interp(table, col, t):
    """Linear interpolation of table[:, col] at time t (table[:, 0] increasing); clamps."""
    n = table.shape[0]
    if t <= table[0, 0]:
        return table[0, col]
    if t >= table[n - 1, 0]:
        return table[n - 1, col]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if table[mid, 0] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - table[lo, 0]) / (table[hi, 0] - table[lo, 0])
    return table[lo, col] * (1.0 - w) + table[hi, col] * w


@njit
def platen_velocities(mode, prog, table, t, f_bottom, f_top):
    """(v_bottom_z, v_top_z) at time t.

    THREE_PHASE, ``prog = [v_top, ramp_time, t_stop]``: constant acceleration up to v_top over
    ramp_time, constant speed, then rest from t_stop on; bottom fixed.
    TABULATED: columns time, v_input (bottom), v_output (top) of ``table``.
    BAR_COUPLED, ``prog = [Z_in, Z_out]``, table columns time, F_I (incident force): elastic
    bars: ``v_in = (2 F_I - F_input) / Z``, ``v_out = F_output / Z`` with the face forces
    compression-positive (F_input = -f_bottom, F_output = f_top).
    """
    if mode == THREE_PHASE:
        if t >= prog[2]:
            return 0.0, 0.0
        if prog[1] > 0.0 and t < prog[1]:
            return 0.0, prog[0] * t / prog[1]
        return 0.0, prog[0]
    if mode == TABULATED:
        return interp(table, 1, t), interp(table, 2, t)
    f_in = -f_bottom
    f_out = f_top
    return (2.0 * interp(table, 1, t) - f_in) / prog[0], f_out / prog[1]


@njit_inline
def kick_one(e, pos, vel, force, mass, group, damp_work, dt, damping, vb, vt, ref_pos,
             trigger2):
    """Leapfrog kick + drift of element e, then its force is zeroed; returns (non-finite?,
    past the Verlet trigger?)."""
    g = group[e]
    bad = 0
    if g == 0:
        inv_m = dt / mass[e]
        w = 0.0
        for k in range(3):
            f = force[e, k]
            v = vel[e, k]
            if damping > 0.0 and v != 0.0:
                fd = -damping * abs(f) * (1.0 if v > 0.0 else -1.0)
                vn = v + (f + fd) * inv_m
                w -= fd * 0.5 * (v + vn) * dt
            else:
                vn = v + f * inv_m
            vel[e, k] = vn
            if not math.isfinite(vn):
                bad = 1
        if w != 0.0:
            damp_work[e] += w
    else:
        vel[e, 0] = 0.0
        vel[e, 1] = 0.0
        vel[e, 2] = vb if g == 1 else vt
    force[e, 0] = 0.0  # used: the pair loops of this step add the new forces
    force[e, 1] = 0.0
    force[e, 2] = 0.0
    x = pos[e, 0] + dt * vel[e, 0]
    y = pos[e, 1] + dt * vel[e, 1]
    z = pos[e, 2] + dt * vel[e, 2]
    pos[e, 0] = x
    pos[e, 1] = y
    pos[e, 2] = z
    rx = x - ref_pos[e, 0]
    ry = y - ref_pos[e, 1]
    rz = z - ref_pos[e, 2]
    return bad, 1 if rx * rx + ry * ry + rz * rz > trigger2 else 0


@njit
def platen_sums(force, vel, n_spec, n_bot):
    """(F_bottom_z, F_top_z, power of the platens on the specimen)."""
    fb = 0.0
    ft = 0.0
    p = 0.0
    n = force.shape[0]
    for e in range(n_spec, n):
        if e < n_spec + n_bot:
            fb += force[e, 2]
        else:
            ft += force[e, 2]
        p -= force[e, 0] * vel[e, 0] + force[e, 1] * vel[e, 1] + force[e, 2] * vel[e, 2]
    return fb, ft, p


@pjit
def advance(nsteps, dt, step0, pos, vel, force, radius, mass, group, damp_work,
            li, lj, d_eq, area, lstate, lfs, d_min, soft, lfn, lslip, lrupt, lfvec, breakable,
            lgroups, ci, cj, cfs, cfn, cslip, cfvec, cgroups, level_ptr, ref_pos, trigger,
            law, damping, n_spec, n_bot, mode, prog, table, acc):
    """Make up to ``nsteps`` steps from step ``step0``; returns ``(status, steps_made, info)``.

    ``lgroups``, ``cgroups``: pair ranges of the groups of links and contacts, ``level_ptr``:
    group ranges of the levels (:mod:`sdec_cli.partition`).

    The time of step k is ``k dt`` exactly (not a running sum), so the result does not depend on
    how a run is cut into calls (outputs, checkpoints, resume).

    ``acc`` accumulates the external work and broken-link count and holds the last platen
    forces and velocities (slots EXT_WORK ... TOUCHING).
    """
    trigger2 = trigger * trigger
    n = pos.shape[0]
    for s in range(nsteps):
        t = (step0 + s) * dt
        vb, vt = platen_velocities(mode, prog, table, t + 0.5 * dt, acc[F_BOTTOM], acc[F_TOP])
        bad = 0
        far = 0
        for e in prange(n):
            b_, f_ = kick_one(e, pos, vel, force, mass, group, damp_work, dt, damping, vb, vt,
                              ref_pos, trigger2)
            bad += b_
            far += f_
        if bad > 0:
            for e in range(n):
                for q in range(3):
                    if not math.isfinite(vel[e, q]):
                        return NONFINITE, s, e
        # power of the old forces on the platens' new velocities (trapezoid over the step);
        # a platen element moves along z only, so that is -(F_bottom v_b + F_top v_t)
        p_old = -(acc[F_BOTTOM] * vb + acc[F_TOP] * vt)
        # pair forces, scattered onto the elements group by group (sdec_cli.partition): the
        # groups of a level share no element, so they run in parallel; each element gets its
        # forces in a fixed order (level, group, links then contacts, pair index)
        nb = 0
        touching = 0
        for lev in range(level_ptr.shape[0] - 1):
            g0 = level_ptr[lev]
            for q in prange(level_ptr[lev + 1] - g0):
                g = g0 + q
                nb += link_range(lgroups[g], lgroups[g + 1], pos, vel, radius, dt, li, lj, d_eq,
                                 area, lstate, lfs, d_min, soft, lfn, lslip, lrupt, lfvec,
                                 breakable, law, force)
                touching += contact_range(cgroups[g], cgroups[g + 1], pos, vel, radius, dt, ci,
                                          cj, cfs, cfn, cslip, cfvec, law, force)
        fb, ft, p_new = platen_sums(force, vel, n_spec, n_bot)
        acc[EXT_WORK] += 0.5 * (p_old + p_new) * dt
        acc[BROKEN_COUNT] += nb
        acc[F_BOTTOM] = fb
        acc[F_TOP] = ft
        acc[V_BOTTOM] = vb
        acc[V_TOP] = vt
        acc[TOUCHING] = touching
        if far > 0:
            return REBUILD, s + 1, far
    return DONE, nsteps, 0


@njit
def _apply_stiffness(x, y, li, lj, kn, ks, nrm, free):
    """y = K x for the link stiffness blocks (free DOFs only; prescribed elements clamp)."""
    for e in range(y.shape[0]):
        for k in range(3):
            y[e, k] = 0.0
    for l in range(li.shape[0]):
        a = li[l]
        b = lj[l]
        nx, ny, nz = nrm[l, 0], nrm[l, 1], nrm[l, 2]
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        dn = dx * nx + dy * ny + dz * nz
        fx = ks[l] * dx + (kn[l] - ks[l]) * dn * nx
        fy = ks[l] * dy + (kn[l] - ks[l]) * dn * ny
        fz = ks[l] * dz + (kn[l] - ks[l]) * dn * nz
        if free[b]:
            y[b, 0] += fx
            y[b, 1] += fy
            y[b, 2] += fz
        if free[a]:
            y[a, 0] -= fx
            y[a, 1] -= fy
            y[a, 2] -= fz


@njit
def _power_iteration(li, lj, kn, ks, nrm, mass, free, iters, seed_vec):
    """Largest eigenvalue of M^-1/2 K M^-1/2 (Rayleigh quotient of the power method).

    Plain loops, no array expressions: numba compiles those with error paths that cost
    seconds of start-up.
    """
    n = mass.shape[0]
    inv_sqrt_m = np.zeros(n)
    q = np.zeros((n, 3))
    for e in range(n):
        if free[e]:
            inv_sqrt_m[e] = 1.0 / math.sqrt(mass[e])
            for k in range(3):
                q[e, k] = seed_vec[e, k]
    x = np.zeros((n, 3))
    y = np.zeros((n, 3))
    lam = 0.0
    for it in range(iters):
        norm2 = 0.0
        for e in range(n):
            for k in range(3):
                norm2 += q[e, k] * q[e, k]
        if norm2 == 0.0:
            return 0.0
        inv = 1.0 / math.sqrt(norm2)
        for e in range(n):
            for k in range(3):
                q[e, k] *= inv
                x[e, k] = q[e, k] * inv_sqrt_m[e]
        _apply_stiffness(x, y, li, lj, kn, ks, nrm, free)
        lam = 0.0
        for e in range(n):
            for k in range(3):
                y[e, k] *= inv_sqrt_m[e]
                lam += q[e, k] * y[e, k]
                q[e, k] = y[e, k]
    return lam


@njit
def _gershgorin(li, lj, kn, ks, mass, free):
    """Gershgorin bound on the largest eigenvalue of M^-1/2 K M^-1/2 (a rigorous upper bound)."""
    n = mass.shape[0]
    row = np.zeros(n)
    for l in range(li.shape[0]):
        a = li[l]
        b = lj[l]
        # a row of the link block ks I + (kn - ks) n n^T sums in absolute value to at most
        # ks + |kn - ks| max_row sum_c |n_r n_c| = ks + (1 + sqrt 3)/2 |kn - ks|
        w = ks[l] + 1.3660254037844386 * abs(kn[l] - ks[l])
        if free[a]:
            row[a] += w / mass[a]
            if free[b]:
                row[a] += w / math.sqrt(mass[a] * mass[b])
        if free[b]:
            row[b] += w / mass[b]
            if free[a]:
                row[b] += w / math.sqrt(mass[a] * mass[b])
    top = 0.0
    for e in range(n):
        if row[e] > top:
            top = row[e]
    return top


def critical_timestep(pos, mass, group, li, lj, kn, ks, alpha=1.0, iters=200, seed=0):
    """Critical step 2/omega_max of the linked specimen, platens clamped.

    omega_max^2 is the largest eigenvalue of M^-1 K with K assembled from the link stiffness
    blocks (normal stiffness times alpha, the stiffest branch of the law), estimated by power
    iteration; a Gershgorin bound gives a rigorous lower bound on dt_crit.  Returns
    ``(dt_crit, dt_crit_lower_bound)``.
    """
    li = np.asarray(li, np.int64)
    lj = np.asarray(lj, np.int64)
    d = pos[lj] - pos[li]
    nrm = d / np.linalg.norm(d, axis=1)[:, None]
    kn_eff = np.asarray(kn, float) * max(1.0, float(alpha))
    ks = np.asarray(ks, float)
    free = group == 0
    rng = np.random.default_rng(seed)
    start = rng.standard_normal((len(mass), 3))
    lam = _power_iteration(li, lj, kn_eff, ks, nrm, mass, free, iters, start)
    lam_bound = _gershgorin(li, lj, kn_eff, ks, mass, free)
    dt = 2.0 / math.sqrt(lam) if lam > 0 else math.inf
    dt_low = 2.0 / math.sqrt(lam_bound) if lam_bound > 0 else math.inf
    return dt, dt_low
