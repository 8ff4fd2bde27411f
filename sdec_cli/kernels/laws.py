"""[kernels] The Hentz-Daudeville-Donze interaction law, one pair at a time.

Scalar ``@njit`` functions: the normal force of a cohesive link with softening, rupture and
irreversible compression (eqs. 4, 9-12, Fig. 3), the contact normal force after rupture, the
incremental shear force carried with the rotating normal (eq. 5) and the Mohr-Coulomb limits
(eqs. 13-18).  :func:`single_link` evaluates one link alone (like LAMMPS' ``single()``) so that
every branch is testable on two elements.  Imports numba (via ``_jit``) and numpy only.

Sign conventions (docs/model.md): for a pair (a, b), ``n`` points from a to b, ``F`` is the
force of a on b, ``F = F_n n + F_s`` and ``F_n > 0`` is compression.

Symbols
=======
=========  ==========================================================  =====
symbol     meaning                                                     unit
=========  ==========================================================  =====
D          current distance between the centres                        m
D_eq       equilibrium distance, the distance when the link was made   m
K_n, K_s   normal and shear stiffness (K_s = xi K_n)                   N/m
F_max      |F_n_max| = T A_int, tensile force limit (eq. 9)            N
beta       softening factor (eq. 10); 0 is brittle                     -
alpha      unloading factor in compression (Fig. 3); 1 is elastic      -
D_min      most compressed distance reached (history)                  m
s          largest extension past the zero-force distance reached on
           the softening branch; 0 while the link is undamaged          m
=========  ==========================================================  =====

Normal law of a cohesive link
-----------------------------
Compression side (D below the zero-force distance): loading along ``K_n (D_eq - D)``; unloading
from ``D_min`` with slope ``alpha K_n``; the zero-force distance becomes
``D_z = D_eq - (1 - 1/alpha)(D_eq - D_min)`` (``D_z = D_eq`` for alpha = 1).

Tension side, extension ``x = D - D_z > 0``: elastic ``-K_n x`` up to ``x_p = F_max / K_n``
(eq. 9); then the softening envelope ``F_n = K_n / beta (D - D_max)`` of eq. 11, i.e.
``-K_n/beta (x_max - x)`` with ``x_max = (beta + 1) x_p`` (eq. 10, measured from ``D_z``, which is
``D_eq`` unless the link was irreversibly compressed); ``x >= x_max`` breaks the link for good
(eq. 12).  Unloading from the softening branch follows the secant to ``D_z`` and reloading the
same secant (damage, no permanent opening); below ``D_z`` a damaged link is as stiff as a sound
one (crack closure).  beta = 0 breaks the link when ``F_n`` reaches ``-F_max``.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli._jit import njit, njit_inline
from sdec_cli.kernels.portable_kernels import pow1

INTACT = 0      # cohesive, never past the tensile peak
SOFTENING = 1   # cohesive, damaged: on or below the softening envelope
BROKEN = 2      # rupture happened: a frictional contact of the same pair now


@njit
def zero_force_distance(d_eq, d_min, alpha):
    """D_z after irreversible compression down to d_min (Fig. 3)."""
    return d_eq - (1.0 - 1.0 / alpha) * (d_eq - d_min)


@njit
def cohesive_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s):
    """Normal force of a cohesive link and its updated history.

    Returns ``(f_n, d_min, s, broken)``; ``f_n > 0`` is compression.  ``s`` is the largest
    extension reached past the tensile peak (0 if never); ``broken`` is True when the link
    reached D_max during this evaluation (then ``f_n`` is 0).
    """
    if d < d_min:
        d_min = d
    d_z = zero_force_distance(d_eq, d_min, alpha)
    x = d - d_z
    if x <= 0.0:
        if d <= d_min:  # virgin compression
            return kn * (d_eq - d), d_min, s, False
        # unloading/reloading line of slope alpha K_n from (d_min, K_n (d_eq - d_min))
        f = kn * (d_eq - d_min) - alpha * kn * (d - d_min)
        return f, d_min, s, False
    x_p = fmax / kn
    x_max = (beta + 1.0) * x_p
    if x >= x_max:
        return 0.0, d_min, s, True
    reached = s if s > x_p else x_p
    if x <= reached:
        if s > 0.0:  # secant of a damaged link: force at s scaled linearly to D_z
            f_s = kn / beta * (x_max - s)
            return -f_s * x / s, d_min, s, False
        return -kn * x, d_min, s, False
    # past everything reached so far: on the softening envelope (beta > 0 here, since
    # beta = 0 gives x_max = x_p and was handled by the rupture test above)
    return -kn / beta * (x_max - x), d_min, x, False


@njit_inline
def elastic_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s):
    """:func:`cohesive_normal` in its common branches, without a jump between them and
    without a division.

    Compression (virgin or on the unloading line) and tension on the elastic line of a link
    that never softened are all computed, and the one that applies is selected, so that the
    link loop does not mispredict on the sign of the load (the links alternate between
    tension and compression along their order).  Returns ``(f_n, d_min, ok)``: the same
    numbers as :func:`cohesive_normal` when ``ok``; otherwise (softening, rupture, the secant
    of a damaged link in tension, an extension within 1e-12 of the peak, NaN) the caller
    evaluates :func:`cohesive_normal`.

    The elastic tension line applies when ``x < x_p = F_max / K_n`` (then also ``x < x_max``
    for beta >= 0); ``K_n x < F_max (1 - 1e-12)`` in floating point implies it for the
    rounded ``x_p`` (each of the three roundings is within 1.1e-16 relative), so the
    division is left to :func:`cohesive_normal` near the peak.  Bitwise ``&`` and ``|`` on
    purpose: ``and`` / ``or`` would branch."""
    dm = d if d < d_min else d_min
    d_z = zero_force_distance(d_eq, dm, alpha)
    x = d - d_z
    f_virgin = kn * (d_eq - d)
    f_unload = kn * (d_eq - dm) - alpha * kn * (d - dm)
    f_tension = -kn * x
    comp = x <= 0.0
    f_comp = f_virgin if d <= dm else f_unload
    f = f_comp if comp else f_tension
    elastic = (kn * x < fmax * (1.0 - 1e-12)) & (beta >= 0.0) & (s <= 0.0)
    return f, dm, comp | elastic


@njit
def contact_normal(d, d0, kn):
    """Normal force of a frictional contact: pushes only below d0, never pulls (eq. 16 setting)."""
    if d < d0:
        return kn * (d0 - d)
    return 0.0


@njit_inline
def rotate_core(fs0, fs1, fs2, ux, uy, uz, wx, wy, wz, du, dw):
    """Rotate ``fs`` (tangent to u) by the rotation taking the direction of u to that of w.

    ``u, w`` are the previous and current branch vectors, of lengths ``du, dw``.  For unit
    vectors the rotation is ``R = I - (u + w)(u + w)^T / (1 + c) + 2 w u^T`` with ``c = u.w``
    (Rodrigues' formula without the angle), so for ``fs`` tangent to u
    ``R fs = fs - (w.fs)(u + w) / (1 + c)``; in the branch vectors that is
    ``fs - (W.fs)(U dw + W du) / (dw (du dw + U.W))``, one division, which also gives
    ``1/dw``.  Exact for any angle when fs is tangent to u.  Returns ``(r0, r1, r2, 1/dw)``; a
    pair that flipped (``c`` near -1) keeps fs.
    """
    p = du * dw
    den = p + (ux * wx + uy * wy + uz * wz)  # du dw (1 + c)
    # both cases computed and one selected (no jump: the link loop vectorises); one division
    turn = den > 1e-6 * p
    inv = 1.0 / (dw * den if turn else dw)
    q = (wx * fs0 + wy * fs1 + wz * fs2) * inv
    r0 = fs0 - q * (ux * dw + wx * du)
    r1 = fs1 - q * (uy * dw + wy * du)
    r2 = fs2 - q * (uz * dw + wz * du)
    if turn:
        return r0, r1, r2, den * inv
    return fs0, fs1, fs2, inv


@njit_inline
def rotate_shear(fs0, fs1, fs2, n0x, n0y, n0z, n1x, n1y, n1z):
    """Rotate the shear vector by the rotation taking unit n0 to unit n1, project on n1.

    ``fs`` must be tangent to n0 (the stored shear force always is: every update ends with a
    projection); a normal component would leak into the tangent plane.
    """
    r0, r1, r2, _ = rotate_core(fs0, fs1, fs2, n0x, n0y, n0z, n1x, n1y, n1z, 1.0, 1.0)
    dn = r0 * n1x + r1 * n1y + r2 * n1z
    return r0 - dn * n1x, r1 - dn * n1y, r2 - dn * n1z


@njit
def limit_shear(fs0, fs1, fs2, fs_max, ks):
    """Scale the shear force back to fs_max (eqs. 14-15 / 17-18).

    Returns the reduced vector and the energy dissipated by the slip, the elastic shear energy
    the reduction removes, ``(|F_s|^2 - F_s_max^2) / (2 K_s)``: the energy bookkeeping stays
    exact also when F_s_max drops at once (a contact that opens).
    """
    mag2 = fs0 * fs0 + fs1 * fs1 + fs2 * fs2
    if fs_max <= 0.0:
        return 0.0, 0.0, 0.0, 0.5 * mag2 / ks
    if mag2 <= fs_max * fs_max:
        return fs0, fs1, fs2, 0.0
    k = fs_max / math.sqrt(mag2)
    return fs0 * k, fs1 * k, fs2 * k, 0.5 * (mag2 - fs_max * fs_max) / ks


@njit
def pair_geometry(xa, ya, za, xb, yb, zb):
    """Distance and unit normal from a to b."""
    dx = xb - xa
    dy = yb - ya
    dz = zb - za
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / d
    return d, dx * inv, dy * inv, dz * inv


@njit_inline
def shear_trial(pax, pay, paz, pbx, pby, pbz, vax, vay, vaz, vbx, vby, vbz, dt, ks, fs0, fs1,
                fs2):
    """Geometry of the pair and the elastic trial shear force of eq. 5.

    The stored shear force is carried by the rotation from the previous branch vector
    (``w - dt (v_b - v_a)``) to the current one ``w = p_b - p_a``, then ``F_s -= K_s dU_s``
    with ``dU_s`` the tangential part of the relative displacement of b over the step; the
    sum is projected on the tangent plane.  Returns
    ``(D, nx, ny, nz, D_previous, F_s0, F_s1, F_s2)``.
    """
    dx = (vbx - vax) * dt
    dy = (vby - vay) * dt
    dz = (vbz - vaz) * dt
    wx = pbx - pax
    wy = pby - pay
    wz = pbz - paz
    ux = wx - dx
    uy = wy - dy
    uz = wz - dz
    d = math.sqrt(wx * wx + wy * wy + wz * wz)
    d_old = math.sqrt(ux * ux + uy * uy + uz * uz)
    r0, r1, r2, inv = rotate_core(fs0, fs1, fs2, ux, uy, uz, wx, wy, wz, d_old, d)
    nx = wx * inv
    ny = wy * inv
    nz = wz * inv
    f0 = r0 - ks * dx
    f1 = r1 - ks * dy
    f2 = r2 - ks * dz
    fn_ = f0 * nx + f1 * ny + f2 * nz
    return d, nx, ny, nz, d_old, f0 - fn_ * nx, f1 - fn_ * ny, f2 - fn_ * nz


@njit_inline
def link_update(pax, pay, paz, pbx, pby, pbz, vax, vay, vaz, vbx, vby, vbz, dt, d_eq, kn, xi,
                fmax, coh, tan_i, tan_c, d0, beta, alpha, breakable, state, fs0, fs1, fs2,
                d_min, s):
    """Advance one link (cohesive or broken) by one step at the current positions.

    ``pa, pb``: positions at the new time; ``va, vb``: velocities over the step just made (so the
    previous positions are ``p - dt v``); ``fs``: shear force of the previous step.  Returns
    ``(f_n, nx, ny, nz, fs0, fs1, fs2, state, d_min, s, slip_energy, released_energy)``; the
    force of a on b is ``f_n n + fs``.  ``released_energy`` is, when the link broke during this
    call, the energy it held at the previous step: stored elastic energy (normal and shear)
    plus what its softening and compaction had dissipated so far (0 otherwise).  Scalars only, so that the loop over links
    compiles to straight code.
    """
    d, nx, ny, nz, d_old, f0, f1, f2 = shear_trial(pax, pay, paz, pbx, pby, pbz, vax, vay,
                                                   vaz, vbx, vby, vbz, dt, xi * kn, fs0, fs1,
                                                   fs2)
    ks = xi * kn
    if not breakable:  # glued platen link: elastic whatever the distance, no slip
        return kn * (d_eq - d), nx, ny, nz, f0, f1, f2, state, d_min, s, 0.0, 0.0
    if state != BROKEN:
        fn, d_min1, ok = elastic_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s)
        if ok:
            d_min = d_min1
        else:
            d_min0 = d_min
            s0 = s
            fn, d_min, s, broke = cohesive_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s)
            if broke:
                # what the link held at the previous step (stored and already dissipated)
                # leaves the books as rupture energy, so the balance closes whatever the step
                # size
                stored, diss = cohesive_energy(d_old, d_eq, kn, fmax, beta, alpha, d_min0, s0)
                released = stored + diss + 0.5 * (fs0 * fs0 + fs1 * fs1 + fs2 * fs2) / ks
                return 0.0, nx, ny, nz, 0.0, 0.0, 0.0, BROKEN, d_min, s, 0.0, released
        if s > 0.0:
            state = SOFTENING
        fs_max = coh + fn * tan_i  # eq. 13
    else:
        if d >= d0:  # open contact: no force; the shear it held is released, nothing builds up
            held = 0.5 * (fs0 * fs0 + fs1 * fs1 + fs2 * fs2) / ks
            return 0.0, nx, ny, nz, 0.0, 0.0, 0.0, state, d_min, s, held, 0.0
        fn = contact_normal(d, d0, kn)
        fs_max = fn * tan_c  # eq. 16
    f0, f1, f2, slip = limit_shear(f0, f1, f2, fs_max, ks)
    return fn, nx, ny, nz, f0, f1, f2, state, d_min, s, slip, 0.0


@njit_inline
def store_link(l, f_n, nx, ny, nz, f0, f1, f2, fs, fn, fvec):
    """Link l's new shear force, normal force and force of a on b into its slots."""
    fs[l, 0] = f0
    fs[l, 1] = f1
    fs[l, 2] = f2
    fn[l] = f_n
    fvec[l, 0] = f_n * nx + f0
    fvec[l, 1] = f_n * ny + f1
    fvec[l, 2] = f_n * nz + f2


@njit_inline
def settle_link(l, st, was, released, state, rupture_work, broken_step, step):
    """Link l's new state into its slot; a link that broke now books what it held
    (``released``) as rupture energy and its step; returns 1 if it broke now, else 0."""
    if st != was:
        state[l] = st
        if st == BROKEN:
            rupture_work[l] += released
            broken_step[l] = step
            return 1
    return 0


@njit_inline
def break_in_shear(l, d, nx, ny, nz, held, radius, li, lj, d_eq, kn, xi, state, fs, fn, fvec,
                   rupture_work, broken_step, rupture_mode, step):
    """Link l becomes at once the contact of a broken link (shear rupture, mode 2) at
    distance d along n: a compressed pair keeps pushing with the contact force
    ``K_n (D_0 - D)``, ``D_0 = min(D_eq, R_a + R_b)`` (no force jump), and loses its shear
    force.  What the link held beyond that contact's elastic energy (``held``, its normal
    energy stored and dissipated by its law, plus its shear energy) leaves the books as
    rupture energy."""
    shear = 0.5 * (fs[l, 0] ** 2 + fs[l, 1] ** 2 + fs[l, 2] ** 2) / (xi * kn)
    d0 = d_eq[l]
    rsum = radius[li[l]] + radius[lj[l]]
    if rsum < d0:
        d0 = rsum
    fc = kn * (d0 - d) if d < d0 else 0.0
    rupture_work[l] += held + shear - 0.5 * fc * fc / kn
    for k in range(3):
        fs[l, k] = 0.0
    fvec[l, 0] = fc * nx
    fvec[l, 1] = fc * ny
    fvec[l, 2] = fc * nz
    fn[l] = fc
    state[l] = BROKEN
    broken_step[l] = step
    rupture_mode[l] = 2


@njit
def cohesive_energy(d, d_eq, kn, fmax, beta, alpha, d_min, s):
    """(stored, dissipated) normal energy of an unbroken link at distance d.

    Stored: recoverable elastic energy (on the current unloading line or secant). Dissipated:
    irreversible compression ``0.5 K_n (D_eq - D_min)^2 (1 - 1/alpha)`` plus softening
    (area under the path up to ``s`` minus what the secant would give back).
    """
    d_z = zero_force_distance(d_eq, d_min, alpha)
    comp = d_eq - d_min
    diss = 0.5 * kn * comp * comp * (1.0 - 1.0 / alpha)
    x = d - d_z
    if x <= 0.0:
        f = kn * (d_eq - d_min) - alpha * kn * (d - d_min) if d > d_min else kn * (d_eq - d)
        stored = 0.5 * f * f / (alpha * kn)
    elif s > 0.0:
        x_max = (beta + 1.0) * fmax / kn
        f_s = kn / beta * (x_max - s)
        stored = 0.5 * f_s * x * x / s
    else:
        stored = 0.5 * kn * x * x
    if s > 0.0:
        x_p = fmax / kn
        x_max = (beta + 1.0) * x_p
        f_s = kn / beta * (x_max - s)
        area = 0.5 * fmax * x_p + 0.5 * (fmax + f_s) * (s - x_p)
        diss += area - 0.5 * f_s * s
    return stored, diss


@njit_inline
def rate_beta(beta, g, k, tail):
    """The softening factor of a link whose strength is raised by ``g`` (the rate law) such that
    its energy to rupture is its own times ``g^k``: the paper's law (``tail`` 0) dissipates
    ``F_max^2 (beta + 1) / (2 K_n)``, so ``beta + 1`` scales as ``g^(k - 2)``; the tail law's
    energy is ``F_max x_p (1/2 + a beta)`` with ``a = tail`` (law_tail.tail_energy_factor), so
    ``1/2 + a beta`` scales as ``g^(k - 2)``.  Never below 0 (a brittle link: its energy then
    only ``F_max x_p / 2``)."""
    if g == 1.0 or k == 2.0:
        return beta
    f = pow1(g, k - 2.0)
    if tail > 0.0:
        b = ((0.5 + tail * beta) * f - 0.5) / tail
    else:
        b = (beta + 1.0) * f - 1.0
    return b if b > 0.0 else 0.0


@njit_inline
def rate_raised(l, pos, vel, a, b, de, was, s, rate, dif, dt, law, strength, cohesion, beta,
                tail):
    """The strength, cohesion and softening factor of link l under the rate law: both times
    its factor (:func:`rate_factor`), the softening factor by :func:`rate_beta` (``tail`` as
    there)."""
    g = rate_factor(l, pos, vel, a, b, de, was, s, rate, dif, dt, law)
    return strength * g, cohesion * g, rate_beta(beta, g, law.rate_energy_exponent, tail)


@njit_inline
def rate_factor(l, pos, vel, a, b, de, was, s, rate, dif, dt, law):
    """The strain-rate law (``law.rate_law``): the factor of link l's strength T and cohesion c.

    The link's extension rate ``r = (v_b - v_a) . n / D_eq`` (at the current positions, the
    step's velocities) goes through a first-order filter of time constant
    ``law.rate_filter_time`` into ``rate[l]``; while the link is intact and has never softened,
    its factor ``dif[l]`` becomes ``max(dif, (r / rate_reference)^rate_exponent)``, and is
    kept from then on.  The factor only grows, and only on the elastic branch, whose force does
    not depend on T: the peak of the link moves up, the law after it is the law of a link of
    strength ``dif T`` throughout, and its energies are that law's (docs/model.md, "Strain-rate
    law").  Returns ``dif[l]``."""
    dx = pos[b, 0] - pos[a, 0]
    dy = pos[b, 1] - pos[a, 1]
    dz = pos[b, 2] - pos[a, 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    r = ((vel[b, 0] - vel[a, 0]) * dx + (vel[b, 1] - vel[a, 1]) * dy
         + (vel[b, 2] - vel[a, 2]) * dz) / (d * de)
    tau = law.rate_filter_time
    if tau > dt:
        r = rate[l] + (dt / tau) * (r - rate[l])
    rate[l] = r
    g = dif[l]
    if was == INTACT and s <= 0.0 and r > law.rate_reference:
        up = pow1(r / law.rate_reference, law.rate_exponent)
        if up > g:
            g = up
            dif[l] = g
    return g



def single_link(pa, pb, va, vb, dt, *, d_eq, kn, xi, fmax, coh, tan_i, tan_c, d0=None,
                beta=1.0, alpha=1.0, breakable=True, state=INTACT, fs=(0.0, 0.0, 0.0),
                d_min=None, s=0.0, update=None, extra=()):
    """Evaluate one link alone (plain Python, for tests and users); returns a dict.

    Same arguments as :func:`link_update` with defaults; ``force_on_b`` is ``f_n n + f_s``.
    ``update``: another law's function of the same arguments followed by ``extra``
    (:func:`sdec_cli.kernels.law_tail.single_tail_link`).
    """
    d_min = d_eq if d_min is None else d_min
    d0 = d_eq if d0 is None else d0
    update = link_update if update is None else update
    pa, pb, va, vb = (np.asarray(x, dtype=np.float64) for x in (pa, pb, va, vb))
    out = update(pa[0], pa[1], pa[2], pb[0], pb[1], pb[2], va[0], va[1], va[2],
                 vb[0], vb[1], vb[2], dt, d_eq, kn, xi, fmax, coh, tan_i, tan_c, d0,
                 beta, alpha, breakable, state, float(fs[0]), float(fs[1]), float(fs[2]),
                 d_min, s, *extra)
    fn, nx, ny, nz, f0, f1, f2, state, d_min, s, slip, released = out
    n = np.array([nx, ny, nz])
    fs_arr = np.array([f0, f1, f2])
    return dict(fn=fn, normal=n, fs=fs_arr, force_on_b=fn * n + fs_arr, state=state,
                d_min=d_min, s=s, slip_energy=slip, released_energy=released)
