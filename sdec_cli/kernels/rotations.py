"""[kernels] Free rotations: the relative motion at the contact point and the moment transfer law.

With ``material.rotations = "free"`` (``Law.rotations``) every element has an angular velocity
and the step kernel runs the pair passes here instead of those of :mod:`sdec_cli.kernels.forces`
(:func:`spin_link_leaves`, :func:`spin_contact_leaves`); they call the translational law of
forces.py as it is, whatever its normal law (the paper's vectorised blocks,
``forces._link_range``, or the law-id switch, ``forces._law_range``), so the normal and shear
laws are not written twice; with rotations blocked (the paper's model) none of this runs (nor
is it compiled: integrate.variant).  For each block of ``forces.BLOCK`` links:

1. before the law, the spins' shear increment (:func:`spin_of`, vectorised in
   :func:`_spin_block`) is added to the stored shear force (tangent to the previous normal u),
   carried back to u: with the translational increment the law adds, the shear displacement
   is that of the contact point, ``(v_b + w_b x (c - x_b)) - (v_a + w_a x (c - x_a))``, with
   ``c - x_a = l_a n``, ``c - x_b = -l_b n`` (:func:`arms`, the middle of the overlap or gap,
   as eq. 19's);
2. the law of the block (normal force, shear force rotated with the normal, Mohr-Coulomb
   limit, rupture), the forces onto the leaf's elements;
3. after it, the moments (:func:`moment_trial`, vectorised in :func:`_moment_block` for the
   links whose moments stay within their strengths, :func:`link_moment` for the others): the
   rolling moment (tangent to n) carried with the normal as the shear force is, plus ``-K_r``
   times the tangential relative rotation over the step, the twisting moment (along n) plus
   ``-K_t`` times its normal part, each clipped at its strength (the excess energy is their
   plastic work, ``roll_work``); and the torques of the pair (:func:`pair_torques`), ``-l_b n
   x F + M`` on b (into ``tvec``: a cut pair's b adds it in the next step's element phase)
   and ``-l_a n x F - M`` on a, onto the leaf's elements (``leaf_torque``), in link order.

The blocks make the same operations on each link as one link at a time would (the same bits
as the three passes over all links they replaced: the spins' shear, the law, the moments).
Contacts go one by one (:func:`_spin_contacts`): their spins' shear, ``forces.contact_one``,
their torques (no moment).  A rigid rotation of a pair (the same angular velocity for both,
``v_b - v_a = w x (x_b - x_a)``) makes no shear increment (the contact point velocities are
equal) and no relative rotation: no force and no moment.  Imports numba (via ``_jit``), numpy
and the pair kernels.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli._jit import njit_inline, njit_loop
from sdec_cli.kernels.forces import (BLOCK, _law_range, _link_range, block_buffer, contact_one,
                                     contact_stiffness, link_value, react_one, scatter_one)
from sdec_cli.kernels.laws import BROKEN, INTACT, rotate_core

# The links go by the blocks of forces.BLOCK, and each block three times: the spins' shear of
# every link of the block into buffers on the stack with the pair's geometry (_spin_block: no
# jump, no store outside the buffers, so LLVM vectorises it, as forces.link_block), added to
# the shear forces; the translational law of the block (forces._link_range or _law_range: the
# same compiled pass as with rotations blocked); the moments and torques of the block from
# that geometry into buffers (_moment_block: the common case, every moment within its
# strength, vectorised), then each link stored from them or, out of that case, its whole
# moment law (link_moment), and its torques onto its elements in link order.  Buffers of
# forces.block_buffer (9 rows of BLOCK):
# geometry: the branch vectors W, U, their lengths, 1 / |W| (written by the spin block)
_WX, _WY, _WZ, _UX, _UY, _UZ, _D, _DU, _INV = range(9)
# spin buffer: the spins' shear increment, 1 where it applies, the relative rotation over the
# step, the radii (written by the spin block)
_S0, _S1, _S2, _SOK, _T0, _T1, _T2, _RA, _RB = range(9)
# moment buffer: the moment after the step (rolling part, twisting part), the torque on b;
# torque buffer: the torque taken from a, 1 where the moment block holds the link's moment (the
# common case) (both written by the moment block)
_M0, _M1, _M2, _MT, _B0, _B1, _B2 = range(7)
_A0, _A1, _A2, _MOK = range(4)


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
def spin_of(wx, wy, wz, ux, uy, uz, d, du, inv, ra, rb, wa0, wa1, wa2, wb0, wb1, wb2, dt, ks):
    """The shear of the spins ``w_a``, ``w_b`` of a pair over the step (branch vectors W, U,
    lengths d, du, ``inv = 1 / d``, radii), tangent to the previous normal u, to be added to
    the stored shear force so that the law, which rotates it to the current normal n and adds
    the shear of the translations, makes the shear of the contact point's whole displacement;
    returns its 3 components.

    The spins' displacement is ``s = -dt (g_a w_a + g_b w_b) x (U + W) / 2`` with ``g = l / D``
    the arms' shares (:func:`arms`): with the mid-step branch, a rigid rotation's s cancels the
    chord ``W - U`` of the translations to third order in its angle (``W - U = tan(dtheta / 2)
    w x (U + W)``).  Its part tangent to n is carried back to u
    (:func:`sdec_cli.kernels.laws.rotate_core`, exact for a tangent vector), so the law's rotation
    gives it back as it is.  No jump: it vectorises."""
    la, lb = arms(d, ra, rb)
    ga = la * inv
    gb = lb * inv
    cx = ga * wa0 + gb * wb0
    cy = ga * wa1 + gb * wb1
    cz = ga * wa2 + gb * wb2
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
    return r0, r1, r2


@njit_inline
def spin_increment(a, b, pos, vel, angvel, radius, dt, ks):
    """:func:`spin_of` of the pair (a, b) at the current positions."""
    wx, wy, wz, ux, uy, uz, d, du = branches(a, b, pos, vel, dt)
    return spin_of(wx, wy, wz, ux, uy, uz, d, du, 1.0 / d, radius[a], radius[b], angvel[a, 0],
                   angvel[a, 1], angvel[a, 2], angvel[b, 0], angvel[b, 1], angvel[b, 2], dt, ks)


@njit_inline
def apart(a, b, pos, d0):
    """True when the centres of a and b are at least d0 apart (an open contact)."""
    dx = pos[b, 0] - pos[a, 0]
    dy = pos[b, 1] - pos[a, 1]
    dz = pos[b, 2] - pos[a, 2]
    return dx * dx + dy * dy + dz * dz >= d0 * d0


@njit_inline
def clip(m2, limit, k, pre):
    """(scale, plastic work) of a trial moment of squared size m2 at its strength ``limit``:
    scale 1 and no work within it; a zero stiffness k holds no moment (scale 0, no work).
    ``pre``: the product of the moment before the step (carried to the current normal) with
    the trial one.  The work is that of the moments the pair applied, the trapezoid of the
    one before and the one after the step over the relative rotation ``(pre - trial) / k``,
    less the change of the spring's energy: ``(pre + new) . (trial - new) / (2 k)``, with new
    = scale x trial; it is what the leapfrog's kinetic energy (``1/2 I w_{n-1/2} .
    w_{n+1/2}``) changes by (docs/model.md, "Free rotations").  Sliding at the strength it is
    the strength times the plastic rotation; a moment whose strength is 0 (an open contact)
    takes no work whatever the rotation."""
    if k <= 0.0:
        return 0.0, 0.0
    lim = limit if limit > 0.0 else 0.0
    if m2 <= lim * lim:
        return 1.0, 0.0
    sc = lim / math.sqrt(m2)
    return sc, (1.0 - sc) * (pre + sc * m2) / (2.0 * k)


@njit_inline
def within(m2, limit, k):
    """True when :func:`clip` leaves a moment of squared size m2 as it is or zeroes it (scale 1
    or 0, no work), without a jump."""
    lim = limit if limit > 0.0 else 0.0
    return (k <= 0.0) | (m2 <= lim * lim)


@njit_inline
def pair_torques(wx, wy, wz, d, inv, ra, rb, f0, f1, f2, m0, m1, m2):
    """The torques of a pair (branch vector W, d = |W|, ``inv = 1 / d``, radii; force F of a on
    b at the contact point, moment m of a on b): ``(-l_b n x F + m, l_a n x F + m)``, on b and
    the one taken from a (6 scalars)."""
    la, lb = arms(d, ra, rb)
    c0 = (wy * f2 - wz * f1) * inv  # n x F
    c1 = (wz * f0 - wx * f2) * inv
    c2 = (wx * f1 - wy * f0) * inv
    return (m0 - lb * c0, m1 - lb * c1, m2 - lb * c2, m0 + la * c0, m1 + la * c1,
            m2 + la * c2)


@njit_inline
def torques(p, a, b, pos, radius, fvec, m0, m1, m2, tvec, torque, scatter):
    """The torques of pair p (:func:`pair_torques` of its ``fvec[p]``): on b into ``tvec[p]``
    (and onto b if ``scatter``), the other off a."""
    wx = pos[b, 0] - pos[a, 0]
    wy = pos[b, 1] - pos[a, 1]
    wz = pos[b, 2] - pos[a, 2]
    d = math.sqrt(wx * wx + wy * wy + wz * wz)
    tb0, tb1, tb2, ta0, ta1, ta2 = pair_torques(wx, wy, wz, d, 1.0 / d, radius[a], radius[b],
                                                fvec[p, 0], fvec[p, 1], fvec[p, 2], m0, m1, m2)
    tvec[p, 0] = tb0
    tvec[p, 1] = tb1
    tvec[p, 2] = tb2
    if scatter:
        torque[b, 0] += tb0
        torque[b, 1] += tb1
        torque[b, 2] += tb2
    torque[a, 0] -= ta0
    torque[a, 1] -= ta1
    torque[a, 2] -= ta2


@njit_inline
def moment_trial(wx, wy, wz, ux, uy, uz, d, du, t0, t1, t2, ra, rb, ks, mr0, mr1, mr2, mt_l, st,
                 f_n, t_area, c_area, law):
    """The moment of a link (of a on b) over the step before its limits, and its strengths:
    the rolling part ``mr`` carried with the normal (branch vectors U to W, lengths du, d:
    :func:`sdec_cli.kernels.laws.rotate_core`, as the shear force) minus ``K_r`` times the
    tangential part of the relative rotation ``t = (w_b - w_a) dt``, the twisting part
    ``mt_l`` minus ``K_t`` times its normal part; the rolling strength ``eta_r R_min (T A +
    F_n)`` (intact) or ``eta_r R_min F_n``, the twisting one ``eta_t R_min`` times the shear
    strength (docs/model.md, "Free rotations").  Returns ``(M_r (3), M_t, n (3), |M_r|^2, K_r,
    K_t, rolling strength, twisting strength, M_r before . M_r, M_t before x M_t)``.  No jump:
    it vectorises."""
    r0, r1, r2, inv = rotate_core(mr0, mr1, mr2, ux, uy, uz, wx, wy, wz, du, d)
    nx = wx * inv
    ny = wy * inv
    nz = wz * inv
    k0 = ks * ra * rb
    kr = law.beta_r * k0
    kt = law.beta_t * k0
    tn = t0 * nx + t1 * ny + t2 * nz
    m0 = r0 - kr * t0
    m1 = r1 - kr * t1
    m2 = r2 - kr * t2
    mn = m0 * nx + m1 * ny + m2 * nz  # on the tangent plane (the twist is apart)
    m0 -= mn * nx
    m1 -= mn * ny
    m2 -= mn * nz
    tw = mt_l - kt * tn
    rmin = ra if ra < rb else rb
    er = law.eta_r * rmin
    et = law.eta_t * rmin
    # a contact (0 when open: it lets go of its moment); a damaged link: no cohesive moment
    roll_lim = er * (t_area + f_n if st == INTACT else f_n)
    twist_lim = et * f_n * law.tan_c if st == BROKEN else et * (c_area + f_n * law.tan_i)
    return (m0, m1, m2, tw, nx, ny, nz, m0 * m0 + m1 * m1 + m2 * m2, kr, kt, roll_lim,
            twist_lim, r0 * m0 + r1 * m1 + r2 * m2, mt_l * tw)


@njit_inline
def link_moment(l, a, b, pos, vel, angvel, radius, dt, ks, state, breakable, fn, mr, mt,
                roll_work, t_area, c_area, law):
    """Advance the moment of link l (of a on b) over the step at the current positions, after
    its force (:func:`moment_trial`), each part clipped at its strength (its plastic work,
    :func:`clip`, into ``roll_work``; a glued platen link is elastic); returns the moment vector
    (m0, m1, m2)."""
    wx, wy, wz, ux, uy, uz, d, du = branches(a, b, pos, vel, dt)
    m0, m1, m2, tw, nx, ny, nz, mr2, kr, kt, roll_lim, twist_lim, pr, pt = moment_trial(
        wx, wy, wz, ux, uy, uz, d, du, (angvel[b, 0] - angvel[a, 0]) * dt,
        (angvel[b, 1] - angvel[a, 1]) * dt, (angvel[b, 2] - angvel[a, 2]) * dt, radius[a],
        radius[b], ks, mr[l, 0], mr[l, 1], mr[l, 2], mt[l], state[l], fn[l], t_area, c_area,
        law)
    if breakable[l]:
        sr, wr = clip(mr2, roll_lim, kr, pr)
        st_, wt = clip(tw * tw, twist_lim, kt, pt)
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


@njit_inline
def _spin_block(l0, n, gbuf, sbuf, pos, vel, angvel, radius, li, lj, d_eq, area, state, dt,
                law):
    """The spins' shear increment (:func:`spin_of`) of links l0 .. l0+n-1 into rows _S0-_S2
    of ``sbuf``, row _SOK 1 where it applies (not for a broken link whose elements are
    apart), and what the moment block needs of the pair: its geometry into ``gbuf``, its
    relative rotation and radii into ``sbuf``.  No jump and no store outside the buffers: the
    loop vectorises."""
    xi_kappa = law.xi * law.kappa
    for k in range(n):
        l = np.uint64(l0 + k)
        a = np.uint64(li[l])
        b = np.uint64(lj[l])
        ks = xi_kappa * area[l] / d_eq[l]
        wx, wy, wz, ux, uy, uz, d, du = branches(a, b, pos, vel, dt)
        inv = 1.0 / d
        ra = radius[a]
        rb = radius[b]
        wa0 = angvel[a, 0]
        wa1 = angvel[a, 1]
        wa2 = angvel[a, 2]
        wb0 = angvel[b, 0]
        wb1 = angvel[b, 1]
        wb2 = angvel[b, 2]
        r0, r1, r2 = spin_of(wx, wy, wz, ux, uy, uz, d, du, inv, ra, rb, wa0, wa1, wa2, wb0,
                             wb1, wb2, dt, ks)
        d0 = min(d_eq[l], ra + rb)
        keep = (state[l] != BROKEN) | (not (wx * wx + wy * wy + wz * wz >= d0 * d0))
        uk = np.uint64(k)
        sbuf[_S0 * BLOCK + uk] = r0
        sbuf[_S1 * BLOCK + uk] = r1
        sbuf[_S2 * BLOCK + uk] = r2
        sbuf[_SOK * BLOCK + uk] = 1.0 if keep else 0.0
        sbuf[_T0 * BLOCK + uk] = (wb0 - wa0) * dt
        sbuf[_T1 * BLOCK + uk] = (wb1 - wa1) * dt
        sbuf[_T2 * BLOCK + uk] = (wb2 - wa2) * dt
        sbuf[_RA * BLOCK + uk] = ra
        sbuf[_RB * BLOCK + uk] = rb
        gbuf[_WX * BLOCK + uk] = wx
        gbuf[_WY * BLOCK + uk] = wy
        gbuf[_WZ * BLOCK + uk] = wz
        gbuf[_UX * BLOCK + uk] = ux
        gbuf[_UY * BLOCK + uk] = uy
        gbuf[_UZ * BLOCK + uk] = uz
        gbuf[_D * BLOCK + uk] = d
        gbuf[_DU * BLOCK + uk] = du
        gbuf[_INV * BLOCK + uk] = inv


@njit_inline
def _moment_block(l0, n, gbuf, sbuf, mbuf, abuf, d_eq, area, state, breakable, fn, mrf, mt,
                  fvf, tensile, cohesion, law):
    """The moments of links l0 .. l0+n-1 (:func:`moment_trial`, the geometry from ``gbuf`` and
    ``sbuf``) in their common case, each part within its strength (or of zero stiffness) or a
    glued link, and their torques (:func:`pair_torques`), into ``mbuf`` and ``abuf``; row
    _MOK of ``abuf`` 1 where that case holds, else 0 (the other rows then meaningless).  No
    jump and no store outside the buffers: the loop vectorises.  ``mrf``, ``fvf``: the
    moments and forces flat (3 m,)."""
    xi_kappa = law.xi * law.kappa
    for k in range(n):
        l = np.uint64(l0 + k)
        uk = np.uint64(k)
        ar = area[l]
        ks = xi_kappa * ar / d_eq[l]
        t_area = link_value(tensile, l, law.tensile, law.per_link) * ar
        c_area = link_value(cohesion, l, law.cohesion, law.per_link) * ar
        wx = gbuf[_WX * BLOCK + uk]
        wy = gbuf[_WY * BLOCK + uk]
        wz = gbuf[_WZ * BLOCK + uk]
        d = gbuf[_D * BLOCK + uk]
        ra = sbuf[_RA * BLOCK + uk]
        rb = sbuf[_RB * BLOCK + uk]
        m0, m1, m2, tw, nx, ny, nz, mr2, kr, kt, roll_lim, twist_lim, _, _ = moment_trial(
            wx, wy, wz, gbuf[_UX * BLOCK + uk], gbuf[_UY * BLOCK + uk], gbuf[_UZ * BLOCK + uk],
            d, gbuf[_DU * BLOCK + uk], sbuf[_T0 * BLOCK + uk], sbuf[_T1 * BLOCK + uk],
            sbuf[_T2 * BLOCK + uk], ra, rb, ks, mrf[3 * l], mrf[3 * l + 1], mrf[3 * l + 2],
            mt[l], state[l], fn[l], t_area, c_area, law)
        brk = breakable[l]
        ok = (not brk) | (within(mr2, roll_lim, kr) & within(tw * tw, twist_lim, kt))
        # clip's scale in that case: 0 for a zero stiffness, else 1 (a product by 1 is exact)
        sr = 0.0 if brk & (kr <= 0.0) else 1.0
        st_ = 0.0 if brk & (kt <= 0.0) else 1.0
        m0 *= sr
        m1 *= sr
        m2 *= sr
        tw *= st_
        tb0, tb1, tb2, ta0, ta1, ta2 = pair_torques(
            wx, wy, wz, d, gbuf[_INV * BLOCK + uk], ra, rb, fvf[3 * l], fvf[3 * l + 1],
            fvf[3 * l + 2], m0 + tw * nx, m1 + tw * ny, m2 + tw * nz)
        mbuf[_M0 * BLOCK + uk] = m0
        mbuf[_M1 * BLOCK + uk] = m1
        mbuf[_M2 * BLOCK + uk] = m2
        mbuf[_MT * BLOCK + uk] = tw
        mbuf[_B0 * BLOCK + uk] = tb0
        mbuf[_B1 * BLOCK + uk] = tb1
        mbuf[_B2 * BLOCK + uk] = tb2
        abuf[_A0 * BLOCK + uk] = ta0
        abuf[_A1 * BLOCK + uk] = ta1
        abuf[_A2 * BLOCK + uk] = ta2
        abuf[_MOK * BLOCK + uk] = 1.0 if ok else 0.0


@njit_inline
def _spin_range(l_start, l_end, scatter, paper, bufs, B, L, flat, dt, law, step):
    """Links l_start .. l_end-1 block by block: the spins' shear (:func:`_spin_block`) added
    to their shear forces, the translational law of the block (``paper``: the paper's
    vectorised blocks, :func:`sdec_cli.kernels.forces._link_range`; None: each link by its
    law id, ``_law_range``), their moments (:func:`_moment_block`, or :func:`link_moment` for
    a link out of its common case) and torques into ``tvec`` and onto the leaf's elements
    (``scatter``: both, else a only), in link order; returns how many broke."""
    buf, gbuf, sbuf, mbuf, abuf = bufs
    fsf, fvf, ff, mrf, tvf, tf = flat
    pos, vel, radius, angvel = B.pos, B.vel, B.radius, B.angvel
    li, lj, d_eq, area, state, fn, mt = L.i, L.j, L.d_eq, L.area, L.state, L.fn, L.mt
    xi_kappa = law.xi * law.kappa
    nb = 0
    for l0 in range(l_start, l_end, BLOCK):
        n = min(BLOCK, l_end - l0)
        _spin_block(l0, n, gbuf, sbuf, pos, vel, angvel, radius, li, lj, d_eq, area, state, dt,
                    law)
        for k in range(n):
            uk = np.uint64(k)
            if sbuf[_SOK * BLOCK + uk] != 0.0:
                l = np.uint64(l0 + k)
                fsf[3 * l] += sbuf[_S0 * BLOCK + uk]
                fsf[3 * l + 1] += sbuf[_S1 * BLOCK + uk]
                fsf[3 * l + 2] += sbuf[_S2 * BLOCK + uk]
        if paper is not None:
            nb += _link_range(l0, l0 + n, scatter, buf, B, L, fsf, fvf, ff, dt, law, step)
        else:
            nb += _law_range(l0, l0 + n, scatter, B, L, dt, law, step)
        _moment_block(l0, n, gbuf, sbuf, mbuf, abuf, d_eq, area, state, L.breakable, fn, mrf,
                      mt, fvf, L.tensile, L.cohesion, law)
        for k in range(n):
            l = np.uint64(l0 + k)
            uk = np.uint64(k)
            if abuf[_MOK * BLOCK + uk] != 0.0:
                a = np.uint64(3 * li[l])
                mrf[3 * l] = mbuf[_M0 * BLOCK + uk]
                mrf[3 * l + 1] = mbuf[_M1 * BLOCK + uk]
                mrf[3 * l + 2] = mbuf[_M2 * BLOCK + uk]
                mt[l] = mbuf[_MT * BLOCK + uk]
                tb0 = mbuf[_B0 * BLOCK + uk]
                tb1 = mbuf[_B1 * BLOCK + uk]
                tb2 = mbuf[_B2 * BLOCK + uk]
                tvf[3 * l] = tb0
                tvf[3 * l + 1] = tb1
                tvf[3 * l + 2] = tb2
                if scatter:
                    b = np.uint64(3 * lj[l])
                    tf[b] += tb0
                    tf[b + 1] += tb1
                    tf[b + 2] += tb2
                tf[a] -= abuf[_A0 * BLOCK + uk]
                tf[a + 1] -= abuf[_A1 * BLOCK + uk]
                tf[a + 2] -= abuf[_A2 * BLOCK + uk]
            else:
                a = li[l]
                b = lj[l]
                ar = area[l]
                ks = xi_kappa * ar / d_eq[l]
                t_area = link_value(L.tensile, l, law.tensile, law.per_link) * ar
                c_area = link_value(L.cohesion, l, law.cohesion, law.per_link) * ar
                m0, m1, m2 = link_moment(l, a, b, pos, vel, angvel, radius, dt, ks, state,
                                         L.breakable, fn, L.mr, mt, L.roll_work, t_area,
                                         c_area, law)
                torques(l, a, b, pos, radius, L.fvec, m0, m1, m2, L.tvec, B.leaf_torque,
                        scatter)
    return nb


@njit_loop
def spin_link_leaves(c0, c1, ptr, B, L, dt, law, step, paper):
    """The links of leaves c0 .. c1-1 with free rotations (``ptr``: their ranges, interior then
    cut links of each leaf), by blocks (:func:`_spin_range`): the spins' shear, the
    translational law (``paper`` True: the paper's blocks, None: the law-id switch), the
    moments and torques; forces and torques onto the leaf's elements (both for an interior
    link, its a for a cut one); returns how many broke."""
    flat = (L.fs.reshape(L.fs.shape[0] * 3), L.fvec.reshape(L.fvec.shape[0] * 3),
            B.leaf_force.reshape(B.leaf_force.shape[0] * 3), L.mr.reshape(L.mr.shape[0] * 3),
            L.tvec.reshape(L.tvec.shape[0] * 3),
            B.leaf_torque.reshape(B.leaf_torque.shape[0] * 3))
    bufs = (block_buffer(), block_buffer(), block_buffer(), block_buffer(), block_buffer())
    nb = 0
    for c in range(c0, c1):
        nb += _spin_range(ptr[2 * c], ptr[2 * c + 1], True, paper, bufs, B, L, flat, dt, law,
                          step)
        nb += _spin_range(ptr[2 * c + 1], ptr[2 * c + 2], False, paper, bufs, B, L, flat, dt,
                          law, step)
    return nb


@njit_inline
def _spin_contacts(k0, k1, scatter, B, C, dt, law):
    """Contacts k0 .. k1-1 one by one: the spins' shear of a touching one, its force
    (:func:`sdec_cli.kernels.forces.contact_one`) onto its elements in the leaf, its torques (no
    moment: never-linked pairs roll freely; 0 when apart); returns how many touch."""
    pos, vel, radius, angvel = B.pos, B.vel, B.radius, B.angvel
    ci, cj, fs, fn, fvec, tvec = C.i, C.j, C.fs, C.fn, C.fvec, C.tvec
    touching = 0
    for c in range(k0, k1):
        a = ci[c]
        b = cj[c]
        ra = radius[a]
        rb = radius[b]
        if not apart(a, b, pos, ra + rb):
            ks = law.xi * contact_stiffness(ra, rb, law.kappa, law.efac)
            r0, r1, r2 = spin_increment(a, b, pos, vel, angvel, radius, dt, ks)
            fs[c, 0] += r0
            fs[c, 1] += r1
            fs[c, 2] += r2
        if contact_one(c, pos, vel, radius, dt, ci, cj, fs, fn, C.slip_work, fvec, law.kappa,
                       law.xi, law.tan_c, law.efac):
            touching += 1
            if scatter:
                scatter_one(c, ci, cj, fvec, B.leaf_force)
            else:
                react_one(c, ci, fvec, B.leaf_force)
        if fn[c] != 0.0 or fvec[c, 0] != 0.0 or fvec[c, 1] != 0.0 or fvec[c, 2] != 0.0:
            torques(c, a, b, pos, radius, fvec, 0.0, 0.0, 0.0, tvec, B.leaf_torque, scatter)
        else:
            tvec[c, 0] = 0.0
            tvec[c, 1] = 0.0
            tvec[c, 2] = 0.0
    return touching


@njit_loop
def spin_contact_leaves(c0, c1, ptr, B, C, dt, law):
    """The contacts of leaves c0 .. c1-1 with free rotations (:func:`_spin_contacts`), forces
    and torques onto their elements in the leaf; returns how many touch."""
    touching = 0
    for c in range(c0, c1):
        touching += _spin_contacts(ptr[2 * c], ptr[2 * c + 1], True, B, C, dt, law)
        touching += _spin_contacts(ptr[2 * c + 1], ptr[2 * c + 2], False, B, C, dt, law)
    return touching
