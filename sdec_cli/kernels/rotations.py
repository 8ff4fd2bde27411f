"""[kernels] Free rotations: the relative motion at the contact point and the moment transfer law.

With ``material.rotations = "free"`` (``Law.rotations``) every element has an angular velocity
the step kernel runs the passes here around the pair passes of the translational law, whatever
its normal law (:func:`sdec_cli.kernels.forces.link_leaves`, the paper's vectorised blocks, or
:func:`sdec_cli.kernels.forces.law_leaves`, the law-id switch; the same compiled passes as with
rotations blocked), so the normal and shear laws are not written twice; with rotations blocked
(the paper's model) none of this runs (nor is it compiled: integrate.variant):

1. before it, :func:`spin_shear` (:func:`spin_link_shear`, :func:`spin_contact_shear`) adds to the stored shear force (tangent to the previous normal
   u) the shear increment of the spins, carried back to u: with the translational increment
   the law adds, the shear displacement is that of the contact point,
   ``(v_b + w_b x (c - x_b)) - (v_a + w_a x (c - x_a))``, with ``c - x_a = l_a n``,
   ``c - x_b = -l_b n`` (:func:`arms`, the middle of the overlap or gap, as eq. 19's);
2. the law (normal force, shear force rotated with the normal, Mohr-Coulomb limit, rupture);
3. after it (:func:`spin_link_torques`, :func:`spin_contact_torques`),
   :func:`link_moment`: the rolling moment (tangent to n) carried with the normal as
   the shear force is, plus ``-K_r`` times the tangential relative rotation over the step, the
   twisting moment (along n) plus ``-K_t`` times its normal part, each clipped at its strength
   (the excess energy is their plastic work, ``roll_work``); and the torques of the pair,
   ``-l_b n x F + M`` on b (into ``tvec``: a cut pair's b adds it in the next step's element
   phase) and ``-l_a n x F - M`` on a, onto the leaf's elements (``leaf_torque``).

A rigid rotation of a pair (the same angular velocity for both, ``v_b - v_a = w x (x_b - x_a)``)
makes no shear increment (the contact point velocities are equal) and no relative rotation:
no force and no moment.  Imports numba (via ``_jit``), numpy and the pair kernels.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli._jit import njit_inline, njit_loop
from sdec_cli.kernels.forces import contact_stiffness, link_value
from sdec_cli.kernels.laws import BROKEN, INTACT, rotate_core


@njit_inline
def arms(d, ra, rb):
    """(l_a, l_b): the distances from the centres of a and b to the contact point along n (the
    middle of the overlap, or of the gap)."""
    la = 0.5 * (d + ra - rb)
    return la, d - la


@njit_inline
def branches(a, b, pos, vel, dt):
    """The current branch vector W = x_b - x_a, the previous one U = W - dt (v_b - v_a) and
    their lengths: ``(W, U, |W|, |U|)`` as 8 scalars."""
    wx = pos[b, 0] - pos[a, 0]
    wy = pos[b, 1] - pos[a, 1]
    wz = pos[b, 2] - pos[a, 2]
    ux = wx - dt * (vel[b, 0] - vel[a, 0])
    uy = wy - dt * (vel[b, 1] - vel[a, 1])
    uz = wz - dt * (vel[b, 2] - vel[a, 2])
    return (wx, wy, wz, ux, uy, uz, math.sqrt(wx * wx + wy * wy + wz * wz),
            math.sqrt(ux * ux + uy * uy + uz * uz))


@njit_inline
def spin_shear(a, b, pos, vel, angvel, radius, dt, ks, fs, p):
    """Add to ``fs[p]`` (tangent to the previous normal u) the shear of the spins of a and b
    over the step, so that the law, which rotates it to the current normal n and adds the
    shear of the translations, makes the shear of the contact point's whole displacement.

    The spins' displacement is ``s = -dt (g_a w_a + g_b w_b) x (U + W) / 2`` with U, W the
    previous and current branch vectors and ``g = l / D`` the arms' shares (:func:`arms`):
    with the mid-step branch, a rigid rotation's s cancels the chord ``W - U`` of the
    translations to third order in its angle (``W - U = tan(dtheta / 2) w x (U + W)``).  Its
    part tangent to n is carried back to u (:func:`sdec_cli.kernels.laws.rotate_core`, exact for a
    tangent vector), so the law's rotation gives it back as it is."""
    wx, wy, wz, ux, uy, uz, d, du = branches(a, b, pos, vel, dt)
    la, lb = arms(d, radius[a], radius[b])
    inv = 1.0 / d
    ga = la * inv
    gb = lb * inv
    cx = ga * angvel[a, 0] + gb * angvel[b, 0]
    cy = ga * angvel[a, 1] + gb * angvel[b, 1]
    cz = ga * angvel[a, 2] + gb * angvel[b, 2]
    mx = 0.5 * (ux + wx)
    my = 0.5 * (uy + wy)
    mz = 0.5 * (uz + wz)
    k = ks * dt  # -K_s s = K_s dt c x m
    s0 = k * (cy * mz - cz * my)
    s1 = k * (cz * mx - cx * mz)
    s2 = k * (cx * my - cy * mx)
    sn = (s0 * wx + s1 * wy + s2 * wz) * inv * inv
    r0, r1, r2, _ = rotate_core(s0 - sn * wx, s1 - sn * wy, s2 - sn * wz, wx, wy, wz, ux, uy,
                                uz, d, du)
    fs[p, 0] += r0
    fs[p, 1] += r1
    fs[p, 2] += r2


@njit_inline
def apart(a, b, pos, d0):
    """True when the centres of a and b are at least d0 apart (an open contact)."""
    dx = pos[b, 0] - pos[a, 0]
    dy = pos[b, 1] - pos[a, 1]
    dz = pos[b, 2] - pos[a, 2]
    return dx * dx + dy * dy + dz * dz >= d0 * d0


@njit_inline
def clip(m2, limit, k):
    """(scale, plastic work) of a moment of squared size m2 at its strength ``limit``: scale 1
    and no work within it; a zero stiffness k holds no moment (scale 0, no work)."""
    if k <= 0.0:
        return 0.0, 0.0
    lim = limit if limit > 0.0 else 0.0
    if m2 <= lim * lim:
        return 1.0, 0.0
    return lim / math.sqrt(m2), 0.5 * (m2 - lim * lim) / k


@njit_inline
def torques(p, a, b, pos, radius, fvec, m0, m1, m2, tvec, torque, scatter):
    """The torques of pair p (force ``fvec[p]`` of a on b at the contact point, moment m of a
    on b): ``-l_b n x F + m`` on b into ``tvec[p]`` (and onto b if ``scatter``), ``-l_a n x F -
    m`` onto a."""
    wx = pos[b, 0] - pos[a, 0]
    wy = pos[b, 1] - pos[a, 1]
    wz = pos[b, 2] - pos[a, 2]
    d = math.sqrt(wx * wx + wy * wy + wz * wz)
    la, lb = arms(d, radius[a], radius[b])
    inv = 1.0 / d
    f0 = fvec[p, 0]
    f1 = fvec[p, 1]
    f2 = fvec[p, 2]
    c0 = (wy * f2 - wz * f1) * inv  # n x F
    c1 = (wz * f0 - wx * f2) * inv
    c2 = (wx * f1 - wy * f0) * inv
    tb0 = m0 - lb * c0
    tb1 = m1 - lb * c1
    tb2 = m2 - lb * c2
    tvec[p, 0] = tb0
    tvec[p, 1] = tb1
    tvec[p, 2] = tb2
    if scatter:
        torque[b, 0] += tb0
        torque[b, 1] += tb1
        torque[b, 2] += tb2
    torque[a, 0] -= m0 + la * c0
    torque[a, 1] -= m1 + la * c1
    torque[a, 2] -= m2 + la * c2


@njit_inline
def link_moment(l, a, b, pos, vel, angvel, radius, dt, ks, state, breakable, fn, mr, mt,
                roll_work, t_area, c_area, law):
    """Advance the moment of link l (of a on b) over the step at the current positions, after
    its force: the rolling part carried with the normal (:func:`sdec_cli.kernels.laws.rotate_core`,
    as the shear force) minus ``K_r`` times the tangential relative rotation ``(w_b - w_a)
    dt``, the twisting part minus ``K_t`` times its normal part, each clipped at its strength
    (docs/model.md, "Free rotations"); returns the moment vector (m0, m1, m2)."""
    wx, wy, wz, ux, uy, uz, d, du = branches(a, b, pos, vel, dt)
    r0, r1, r2, inv = rotate_core(mr[l, 0], mr[l, 1], mr[l, 2], ux, uy, uz, wx, wy, wz, du, d)
    nx = wx * inv
    ny = wy * inv
    nz = wz * inv
    ra = radius[a]
    rb = radius[b]
    k0 = ks * ra * rb
    kr = law.beta_r * k0
    kt = law.beta_t * k0
    t0 = (angvel[b, 0] - angvel[a, 0]) * dt
    t1 = (angvel[b, 1] - angvel[a, 1]) * dt
    t2 = (angvel[b, 2] - angvel[a, 2]) * dt
    tn = t0 * nx + t1 * ny + t2 * nz
    m0 = r0 - kr * t0
    m1 = r1 - kr * t1
    m2 = r2 - kr * t2
    mn = m0 * nx + m1 * ny + m2 * nz  # on the tangent plane (the twist is apart)
    m0 -= mn * nx
    m1 -= mn * ny
    m2 -= mn * nz
    tw = mt[l] - kt * tn
    mr2 = m0 * m0 + m1 * m1 + m2 * m2
    if breakable[l]:  # a glued platen link is elastic
        rmin = ra if ra < rb else rb
        f_n = fn[l]
        st = state[l]
        if st == BROKEN:  # a contact (0 when open: it lets go of its moment)
            roll_lim = law.eta_r * rmin * f_n
            twist_lim = law.eta_t * rmin * f_n * law.tan_c
        else:
            roll_lim = law.eta_r * rmin * (t_area + f_n if st == INTACT else f_n)
            twist_lim = law.eta_t * rmin * (c_area + f_n * law.tan_i)
        sr, wr = clip(mr2, roll_lim, kr)
        st_, wt = clip(tw * tw, twist_lim, kt)
        m0 *= sr
        m1 *= sr
        m2 *= sr
        tw *= st_
        if wr + wt != 0.0:
            roll_work[l] += wr + wt
    mr[l, 0] = m0
    mr[l, 1] = m1
    mr[l, 2] = m2
    mt[l] = tw
    return m0 + tw * nx, m1 + tw * ny, m2 + tw * nz


@njit_loop
def spin_link_shear(c0, c1, ptr, B, L, dt, law):
    """Before the link pass: the spins' shear increment (:func:`spin_shear`) of the links of
    leaves c0 .. c1-1 (``ptr``: their ranges, interior then cut links of each leaf, one run of
    links), but of a broken one whose elements are apart."""
    pos, vel, radius, angvel = B.pos, B.vel, B.radius, B.angvel
    li, lj = L.i, L.j
    xi_kappa = law.xi * law.kappa
    for l in range(ptr[2 * c0], ptr[2 * c1]):
        a = li[l]
        b = lj[l]
        ks = xi_kappa * L.area[l] / L.d_eq[l]
        if L.state[l] == BROKEN:
            d0 = min(L.d_eq[l], radius[a] + radius[b])
            if apart(a, b, pos, d0):
                continue
        spin_shear(a, b, pos, vel, angvel, radius, dt, ks, L.fs, l)


@njit_inline
def _link_torques(l_start, l_end, scatter, B, L, dt, law):
    pos, vel, radius, angvel = B.pos, B.vel, B.radius, B.angvel
    li, lj = L.i, L.j
    xi_kappa = law.xi * law.kappa
    for l in range(l_start, l_end):
        a = li[l]
        b = lj[l]
        ks = xi_kappa * L.area[l] / L.d_eq[l]
        ar = L.area[l]
        t_area = link_value(L.tensile, l, law.tensile, law.per_link) * ar
        c_area = link_value(L.cohesion, l, law.cohesion, law.per_link) * ar
        m0, m1, m2 = link_moment(l, a, b, pos, vel, angvel, radius, dt, ks, L.state,
                                 L.breakable, L.fn, L.mr, L.mt, L.roll_work, t_area, c_area,
                                 law)
        torques(l, a, b, pos, radius, L.fvec, m0, m1, m2, L.tvec, B.leaf_torque, scatter)


@njit_loop
def spin_link_torques(c0, c1, ptr, B, L, dt, law):
    """After the link pass: the moments of the links of leaves c0 .. c1-1 (:func:`link_moment`)
    and their torques into ``tvec`` and onto the leaf's elements (``leaf_torque``: both for an
    interior link, its a for a cut one), in link order."""
    for c in range(c0, c1):
        _link_torques(ptr[2 * c], ptr[2 * c + 1], True, B, L, dt, law)
        _link_torques(ptr[2 * c + 1], ptr[2 * c + 2], False, B, L, dt, law)


@njit_loop
def spin_contact_shear(c0, c1, ptr, B, C, dt, law):
    """Before the contact pass: the spins' shear increment of the touching contacts of leaves
    c0 .. c1-1."""
    pos, vel, radius, angvel = B.pos, B.vel, B.radius, B.angvel
    for c in range(ptr[2 * c0], ptr[2 * c1]):
        a = C.i[c]
        b = C.j[c]
        ra = radius[a]
        rb = radius[b]
        if apart(a, b, pos, ra + rb):
            continue
        ks = law.xi * contact_stiffness(ra, rb, law.kappa, law.efac)
        spin_shear(a, b, pos, vel, angvel, radius, dt, ks, C.fs, c)


@njit_inline
def _contact_torques(k0, k1, scatter, B, C):
    pos, radius = B.pos, B.radius
    for c in range(k0, k1):
        if C.fn[c] != 0.0 or C.fvec[c, 0] != 0.0 or C.fvec[c, 1] != 0.0 or C.fvec[c, 2] != 0.0:
            torques(c, C.i[c], C.j[c], pos, radius, C.fvec, 0.0, 0.0, 0.0, C.tvec,
                    B.leaf_torque, scatter)
        else:
            C.tvec[c, 0] = 0.0
            C.tvec[c, 1] = 0.0
            C.tvec[c, 2] = 0.0


@njit_loop
def spin_contact_torques(c0, c1, ptr, B, C):
    """After the contact pass: the torques of the contacts of leaves c0 .. c1-1 (no moment:
    never-linked pairs roll freely), 0 for those apart."""
    for c in range(c0, c1):
        _contact_torques(ptr[2 * c], ptr[2 * c + 1], True, B, C)
        _contact_torques(ptr[2 * c + 1], ptr[2 * c + 2], False, B, C)
