"""[kernels] The tail law (state.TAIL_LAW): bilinear tensile softening with a long low tail and
a shear capacity that falls with the tensile damage, one link at a time (docs/model.md,
"Softening with a tail").

Symbols as in :mod:`sdec_cli.kernels.laws`; besides, ``ks`` (``Law.knee_stress``) and ``kw``
(``Law.knee_opening``).  A link of strength ``F_max = T A`` is elastic up to ``x_p = F_max /
K_n`` (as the paper's); past the peak it softens over the opening ``w = beta x_p`` (``beta``
per link, set at the build by the ductility rule, :func:`sdec_cli.specimen.links.tail_beta`) along the
envelope ``F_max g(u)``, ``u = (x - x_p) / w``:

* first branch ``g = 1 - (1 - ks) u / kw`` for ``u <= kw`` (steep: to ``ks`` at the knee),
* tail ``g = ks (1 - u) / (1 - kw)`` for ``kw < u < 1``; ``u >= 1`` breaks the link for good.

Petersson's bilinear law for concrete (the defaults) has its knee at ``w_1 = 0.8 G / f_t``,
``f_t / 3`` and ends at ``w_c = 3.6 G / f_t``: ``ks = 1/3``, ``kw = 0.8 / 3.6``.  The energy to
rupture per unit surface is ``T (x_p / 2 + w (ks + kw) / 2)`` (:func:`tail_energy_factor`);
``ks = 1 - kw`` is the paper's linear softening.  Unloading and reloading follow the secant to
``D_z`` (damage), compression the paper's law (full ``K_n`` after damage, alpha).  The cohesion
falls with the tensile damage ``d = 1 - g(u_s)`` (``u_s`` the largest opening reached):
``F_s_max = (1 - d) c A + F_n tan(phi_i)``, so a link reaches its rupture without shear force
and no shear-spring energy is released there.  Imports numba (via ``_jit``) and
:mod:`sdec_cli.kernels.laws`.
"""

from __future__ import annotations

import numpy as np

from sdec_cli._jit import njit, njit_inline
from sdec_cli.kernels.laws import (BROKEN, SOFTENING, break_in_shear, cohesive_energy, cohesive_normal,
                           limit_shear, link_update, pair_geometry, rate_raised,
                           settle_link,
                           shear_trial, single_link, store_link, zero_force_distance)


@njit
def tail_energy_factor(ks: float, kw: float) -> float:
    """Area under the envelope g over u in [0, 1]: the softening energy is ``T w`` times it."""
    return 0.5 * (ks + kw)


@njit_inline
def tail_envelope(x, x_p, w, fmax, ks, kw):
    """|F_n| on the envelope at extension x, x_p <= x <= x_p + w."""
    u = (x - x_p) / w
    if u <= kw:
        return fmax * (1.0 - (1.0 - ks) * u / kw)
    return fmax * ks * (1.0 - u) / (1.0 - kw)


@njit_inline
def remaining(s, x_p, w, fmax, ks, kw):
    """1 - d: the share of the strength left after the largest opening s (1 if none)."""
    if s <= 0.0:
        return 1.0
    return tail_envelope(s, x_p, w, fmax, ks, kw) / fmax


@njit
def tail_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s, ks, kw):
    """Normal force of a cohesive tail-law link and its updated history, as
    :func:`sdec_cli.kernels.laws.cohesive_normal`: ``(f_n, d_min, s, broken)``."""
    d_min1 = d if d < d_min else d_min
    x = d - zero_force_distance(d_eq, d_min1, alpha)
    if x <= 0.0:  # compression: the paper's law
        return cohesive_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s)
    x_p = fmax / kn
    w = beta * x_p
    if x >= x_p + w:
        return 0.0, d_min1, s, True
    reached = s if s > x_p else x_p
    if x <= reached:
        if s > 0.0:  # the secant of a damaged link
            return -tail_envelope(s, x_p, w, fmax, ks, kw) * x / s, d_min1, s, False
        return -kn * x, d_min1, s, False
    return -tail_envelope(x, x_p, w, fmax, ks, kw), d_min1, x, False


@njit
def tail_energy(d, d_eq, kn, fmax, beta, alpha, d_min, s, ks, kw):
    """(stored, dissipated) normal energy of an unbroken tail-law link at distance d, as
    :func:`sdec_cli.kernels.laws.cohesive_energy`: dissipated by compaction, and by softening the
    area under the path up to s less what the secant gives back."""
    stored, diss = cohesive_energy(d, d_eq, kn, fmax, beta, alpha, d_min, 0.0)
    if s <= 0.0:
        return stored, diss
    x_p = fmax / kn
    w = beta * x_p
    f_s = tail_envelope(s, x_p, w, fmax, ks, kw)
    x = d - zero_force_distance(d_eq, d_min, alpha)
    if x > 0.0:
        stored = 0.5 * f_s * x * x / s
    u = (s - x_p) / w
    if u <= kw:
        soft = u - 0.5 * (1.0 - ks) * u * u / kw
    else:
        r = 1.0 - u
        soft = 0.5 * kw * (1.0 + ks) + 0.5 * ks * ((1.0 - kw) - r * r / (1.0 - kw))
    diss += 0.5 * fmax * x_p + fmax * w * soft - 0.5 * f_s * s
    return stored, diss


@njit  # not inlined: 34 arguments, and numba inlines only calls of at most 30
def tail_update(pax, pay, paz, pbx, pby, pbz, vax, vay, vaz, vbx, vby, vbz, dt, d_eq, kn, xi,
                fmax, coh, tan_i, tan_c, d0, beta, alpha, breakable, state, fs0, fs1, fs2,
                d_min, s, ks, kw):
    """:func:`sdec_cli.kernels.laws.link_update` for a tail-law link (same arguments and results,
    ``ks, kw`` the knee): the paper's for a glued or a broken link, else the tail's normal
    force and the damaged shear limit."""
    if (not breakable) or state == BROKEN:
        return link_update(pax, pay, paz, pbx, pby, pbz, vax, vay, vaz, vbx, vby, vbz, dt, d_eq,
                           kn, xi, fmax, coh, tan_i, tan_c, d0, beta, alpha, breakable, state,
                           fs0, fs1, fs2, d_min, s)
    ks_ = xi * kn
    d, nx, ny, nz, d_old, f0, f1, f2 = shear_trial(pax, pay, paz, pbx, pby, pbz, vax, vay,
                                                   vaz, vbx, vby, vbz, dt, ks_, fs0, fs1, fs2)
    fn, d_min1, s1, broke = tail_normal(d, d_eq, kn, fmax, beta, alpha, d_min, s, ks, kw)
    if broke:  # what the link held at the previous step leaves the books as rupture energy
        stored, diss = tail_energy(d_old, d_eq, kn, fmax, beta, alpha, d_min, s, ks, kw)
        released = stored + diss + 0.5 * (fs0 * fs0 + fs1 * fs1 + fs2 * fs2) / ks_
        return 0.0, nx, ny, nz, 0.0, 0.0, 0.0, BROKEN, d_min1, s1, 0.0, released
    if s1 > 0.0:
        state = SOFTENING
    x_p = fmax / kn
    fs_max = remaining(s1, x_p, beta * x_p, fmax, ks, kw) * coh + fn * tan_i
    f0, f1, f2, slip = limit_shear(f0, f1, f2, fs_max, ks_)
    return fn, nx, ny, nz, f0, f1, f2, state, d_min1, s1, slip, 0.0


@njit_inline
def tail_one(l, pos, vel, radius, dt, li, lj, d_eq, area, state, fs, d_min, soft, fn,
             slip_work, rupture_work, fvec, breakable, tensile, cohesion, beta, broken_step,
             rupture_mode, rate, dif, law, step):
    """Update link l of the tail law (:func:`sdec_cli.kernels.forces.link_one`'s arguments and
    bookkeeping); returns 1 if it broke now, else 0.  Its rupture mode is shear (2) when its
    sliding dissipated more than the normal energy it held at rupture, else tension (1); a
    shear rupture (``g_shear``) is mode 2."""
    a = np.uint64(li[l])
    b = np.uint64(lj[l])
    de = d_eq[l]
    ar = area[l]
    kn = law.kappa * ar / de
    was = state[l]
    d0 = de
    if was == BROKEN:
        rsum = radius[a] + radius[b]
        if rsum < de:
            d0 = rsum
    fmax = tensile[l] * ar
    coh = cohesion[l] * ar
    b_l = beta[l]
    if law.rate_law:
        fmax, coh, b_l = rate_raised(l, pos, vel, a, b, de, was, soft[l], rate, dif, dt, law,
                                     fmax, coh, b_l, tail_energy_factor(law.knee_stress,
                                                                        law.knee_opening))
    ks = law.knee_stress
    kw = law.knee_opening
    fs0 = fs[l, 0]
    fs1 = fs[l, 1]
    fs2 = fs[l, 2]
    s_was = soft[l]
    f_n, nx, ny, nz, f0, f1, f2, st, dmin, s, slip, rel = tail_update(
        pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2],
        vel[a, 0], vel[a, 1], vel[a, 2], vel[b, 0], vel[b, 1], vel[b, 2], dt, de, kn, law.xi,
        fmax, coh, law.tan_i, law.tan_c, d0, b_l, law.alpha, breakable[l], was,
        fs0, fs1, fs2, d_min[l], s_was, ks, kw)
    if st == BROKEN and was != BROKEN:
        # the damaged limit vanishes at rupture, so every sheared link ends on it: shear mode
        # when the link dissipated more by sliding than its normal law held
        rupture_mode[l] = 2 if slip_work[l] + slip > rel else 1
    store_link(l, f_n, nx, ny, nz, f0, f1, f2, fs, fn, fvec)
    d_min[l] = dmin
    soft[l] = s
    if slip != 0.0:
        slip_work[l] += slip
        if law.g_shear > 0.0 and st != BROKEN and slip_work[l] >= law.g_shear * ar:
            d, ux, uy, uz = pair_geometry(pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0],
                                          pos[b, 1], pos[b, 2])
            stored, diss = tail_energy(d, de, kn, fmax, b_l, law.alpha, dmin, s, ks, kw)
            break_in_shear(l, d, ux, uy, uz, stored + diss, radius, li, lj, d_eq, kn, law.xi,
                           state, fs, fn, fvec, rupture_work, broken_step, rupture_mode, step)
            return 1
    return settle_link(l, st, was, rel, state, rupture_work, broken_step, step)


def single_tail_link(pa, pb, va, vb, dt, *, ks=1.0 / 3.0, kw=2.0 / 9.0, **kw_args):
    """Evaluate one tail-law link alone (plain Python, for tests and users): the arguments
    and the dict of :func:`sdec_cli.kernels.laws.single_link`, and the knee ``ks, kw``."""
    return single_link(pa, pb, va, vb, dt, update=tail_update, extra=(ks, kw), **kw_args)
