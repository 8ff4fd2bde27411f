"""[kernels] Pair loops: link and contact forces, and their scatter inside a leaf.

Each pair writes its own slots (its force vector ``fvec`` and its history) and adds its force
onto its elements in its leaf (their ``leaf_force``), which only its leaf's thread writes (:mod:`sdec_cli.kernels.partition`):
both for a pair interior to the leaf (:func:`scatter_one`), its i for a cut pair
(:func:`react_one`; its j adds it later, :func:`sdec_cli.kernels.integrate.add_cut`).  :func:`link_leaves` and :func:`contact_leaves` run the
pairs of a range of leaves; the step kernel (:mod:`sdec_cli.kernels.integrate`) calls them once per
thread.  The links go by blocks of ``BLOCK`` (:func:`link_block`, :func:`_link_range`: their
common case vectorised, the whole law :func:`link_one` for the others, the same bits) when
every link is of the paper's law; else :func:`law_leaves` takes each link through the law of
its law id (:func:`link_law`, a closed switch).  The ``link_forces`` wrapper
(:func:`link_law` on every link, no scatter) is the scalar reference of tests and
benchmarks.  The arrays come grouped in the
named tuples of :mod:`sdec_cli.kernels.integrate` (``B`` bodies, ``L`` links, ``C`` contacts, ``law``)
and are unpacked here, so the compiled loops see plain arrays.  Imports numba (flags via ``_jit``;
its extension API for the stack buffer of a block),
numpy, :mod:`sdec_cli.kernels.laws` and the law codes of :mod:`sdec_cli.state`.
"""

from __future__ import annotations

import math

import numpy as np

import numba
from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from sdec_cli._jit import njit, njit_inline, njit_loop
from sdec_cli.kernels.law_tail import tail_one
from sdec_cli.kernels.laws import (BROKEN, INTACT, SOFTENING, break_in_shear, cohesive_energy,
                           elastic_normal, limit_shear, link_update, pair_geometry, rate_raised,
                           settle_link, shear_trial, store_link)
from sdec_cli.state import PAPER_LAW, TAIL_LAW

# The links go through the loop in blocks of BLOCK: first the common case of every link of the
# block (cohesive, breakable, on an elastic or compression branch, below its shear limit) in
# one pass that writes only into a buffer on the stack (link_block), which LLVM vectorises
# (several links per instruction, the same operations on each: the same bits), then each link
# in order (_link_loop): its results stored from the buffer, or, when its case is not the
# common one, the whole law again (link_one), and its force added onto its elements.
BLOCK = 64
# rows of the block buffer: shear force, normal force, force vector, D_min, common case?
_F0, _F1, _F2, _FN, _V0, _V1, _V2, _DM, _OK, _ROWS = range(10)


@intrinsic
def _stack_block(typingctx):
    """block_buffer() compiled: an array of BLOCK * _ROWS float64 on the stack of the calling
    function (no allocation: the pair loops run without NRT, which np.empty needs)."""
    arr = types.Array(types.float64, 1, "C")

    def codegen(context, builder, signature, args):
        size = BLOCK * _ROWS
        ptr = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=size)
        ary = make_array(arr)(context, builder)
        itemsize = context.get_constant(types.intp, 8)
        populate_array(ary, data=ptr,
                       shape=cgutils.pack_array(builder, [context.get_constant(types.intp, size)]),
                       strides=cgutils.pack_array(builder, [itemsize]), itemsize=itemsize,
                       meminfo=None)
        return ary._getvalue()

    return arr(), codegen


def block_buffer():
    """The buffer of a block of links (plain Python: NUMBA_DISABLE_JIT)."""
    return np.zeros(BLOCK * _ROWS)


if not numba.config.DISABLE_JIT:
    block_buffer = _stack_block  # noqa: F811


@njit_inline
def link_value(values, l, uniform, per_link):
    """Per-link law parameter of link l (state.SHORTCUT_PARAMETERS): its entry in ``values``,
    or, ``per_link`` False (every link has the same), ``uniform``, its value in the Law (no
    load per link)."""
    return values[l] if per_link else uniform


@njit_inline
def link_law(l, pos, vel, radius, dt, li, lj, d_eq, area, state, fs, d_min, soft, fn,
             slip_work, rupture_work, fvec, law_id, breakable, tensile, cohesion, beta,
             broken_step, rupture_mode, rate, dif, law, step):
    """The whole law of link l, by its law id (a closed switch over state.LAWS: a new law
    is its own function, called here); returns 1 if the link broke now, else 0."""
    if law_id[l] == PAPER_LAW:
        return link_one(l, pos, vel, radius, dt, li, lj, d_eq, area, state, fs, d_min, soft,
                        fn, slip_work, rupture_work, fvec, breakable, tensile, cohesion, beta,
                        broken_step, rupture_mode, rate, dif, law, step)
    if law_id[l] == TAIL_LAW:
        return tail_one(l, pos, vel, radius, dt, li, lj, d_eq, area, state, fs, d_min, soft,
                        fn, slip_work, rupture_work, fvec, breakable, tensile, cohesion, beta,
                        broken_step, rupture_mode, rate, dif, law, step)
    return 0


@njit_inline
def link_one(l, pos, vel, radius, dt, li, lj, d_eq, area, state, fs, d_min, soft, fn,
             slip_work, rupture_work, fvec, breakable, tensile, cohesion, beta, broken_step,
             rupture_mode, rate, dif, law, step):
    """Update link l (the paper's law, state.PAPER_LAW) at the current positions; returns 1
    if it broke now, else 0.

    ``law`` (integrate.Law): T, c and beta through :func:`link_value`; ``g_shear > 0``: the
    link also breaks once its sliding has dissipated ``g_shear`` per unit surface.  (Calls with
    more than 30 arguments compile to a ``*args`` call that numba cannot inline: the scalars
    travel in ``law``.)"""
    kappa = law.kappa
    xi = law.xi
    tan_i = law.tan_i
    # unsigned: no test for a negative index (wraparound) at each access of an element
    a = np.uint64(li[l])
    b = np.uint64(lj[l])
    de = d_eq[l]
    ar = area[l]
    kn = kappa * ar / de
    was = state[l]
    d0 = de  # the contact's zero-force distance matters only once broken: load radii then
    if was == BROKEN:
        rsum = radius[a] + radius[b]
        if rsum < de:
            d0 = rsum
    t_l = link_value(tensile, l, law.tensile, law.per_link)
    c_l = link_value(cohesion, l, law.cohesion, law.per_link)
    b_l = link_value(beta, l, law.beta, law.per_link)
    if law.rate_law:
        t_l, c_l, b_l = rate_raised(l, pos, vel, a, b, de, was, soft[l], rate, dif, dt, law,
                                    t_l, c_l, b_l, 0.0)
    fs0 = fs[l, 0]
    fs1 = fs[l, 1]
    fs2 = fs[l, 2]
    f_n, nx, ny, nz, f0, f1, f2, st, dmin, s, slip, rel = link_update(
        pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2],
        vel[a, 0], vel[a, 1], vel[a, 2], vel[b, 0], vel[b, 1], vel[b, 2], dt, de, kn, xi,
        t_l * ar, c_l * ar, tan_i, law.tan_c, d0, b_l, law.alpha, breakable[l], was,
        fs0, fs1, fs2, d_min[l], soft[l])
    if st == BROKEN and was != BROKEN:
        # shear mode when the link was sliding on its Mohr-Coulomb limit (eq. 13) at the
        # step before it broke, tension otherwise
        lim = c_l * ar + fn[l] * tan_i
        rupture_mode[l] = 2 if lim > 0.0 and (fs0 * fs0 + fs1 * fs1 + fs2 * fs2
                                               >= 0.98 * lim * lim) else 1
    store_link(l, f_n, nx, ny, nz, f0, f1, f2, fs, fn, fvec)
    d_min[l] = dmin  # a test first would mispredict: d_min changes at most compressed links
    if s != soft[l]:
        soft[l] = s
    if slip != 0.0:
        slip_work[l] += slip
        if law.g_shear > 0.0 and st != BROKEN and slip_work[l] >= law.g_shear * ar:
            shear_rupture(l, pos, radius, li, lj, d_eq, kn, xi, t_l * ar, b_l, law.alpha, state,
                          fs, fn, fvec, d_min, soft, rupture_work, broken_step, rupture_mode,
                          step)
            return 1
    return settle_link(l, st, was, rel, state, rupture_work, broken_step, step)


@njit_inline
def shear_rupture(l, pos, radius, li, lj, d_eq, kn, xi, fmax, beta, alpha, state, fs, fn, fvec,
                  d_min, soft, rupture_work, broken_step, rupture_mode, step):
    """Break a cohesive link that slid its shear fracture energy, at the current positions
    (:func:`sdec_cli.kernels.laws.break_in_shear`, with what the paper's law held in its normal
    direction)."""
    a = li[l]
    b = lj[l]
    d, nx, ny, nz = pair_geometry(pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1],
                                  pos[b, 2])
    stored, diss = cohesive_energy(d, d_eq[l], kn, fmax, beta, alpha, d_min[l], soft[l])
    break_in_shear(l, d, nx, ny, nz, stored + diss, radius, li, lj, d_eq, kn, xi, state, fs, fn,
                   fvec, rupture_work, broken_step, rupture_mode, step)


@njit_loop
def link_forces(B, L, dt, law, step):
    """The whole law (:func:`link_law`) on every link, one after the other, no scatter;
    returns the number that broke: the reference of the step's link pass
    (:func:`link_leaves`) in tests, and a benchmark.  Serial: as a parallel loop (prange)
    numba 0.68 lost some of the writes to ``state`` (links that began softening or broke
    kept their old state)."""
    pos, vel, radius = B.pos, B.vel, B.radius
    nbroke = 0
    for l in range(L.i.shape[0]):
        nbroke += link_law(l, pos, vel, radius, dt, L.i, L.j, L.d_eq, L.area, L.state, L.fs,
                           L.d_min, L.soft, L.fn, L.slip_work, L.rupture_work, L.fvec,
                           L.law_id, L.breakable, L.tensile, L.cohesion, L.beta,
                           L.broken_step, L.rupture_mode, L.rate, L.dif, law, step)
    return nbroke


@njit
def contact_stiffness(ra, rb, kappa, efac):
    """K_n of a contact between never-linked elements: D_eq := R_a + R_b (docs/model.md)."""
    rmin = ra if ra < rb else rb
    return kappa * efac * math.pi * rmin * rmin / (ra + rb)


@njit_inline
def contact_one(c, pos, vel, radius, dt, ci, cj, fs, fn, slip_work, fvec, kappa, xi, tan_c,
                efac):
    """Frictional contact c of a never-linked pair; returns 1 if the pair touches."""
    a = ci[c]
    b = cj[c]
    d0 = radius[a] + radius[b]
    dx = pos[b, 0] - pos[a, 0]
    dy = pos[b, 1] - pos[a, 1]
    dz = pos[b, 2] - pos[a, 2]
    if dx * dx + dy * dy + dz * dz >= d0 * d0:
        if fn[c] != 0.0 or fs[c, 0] != 0.0 or fs[c, 1] != 0.0 or fs[c, 2] != 0.0:
            # the shear energy the contact held is released when it opens
            slip_work[c] += 0.5 * (fs[c, 0] ** 2 + fs[c, 1] ** 2 + fs[c, 2] ** 2) / (
                xi * contact_stiffness(radius[a], radius[b], kappa, efac))
            fs[c, 0] = 0.0
            fs[c, 1] = 0.0
            fs[c, 2] = 0.0
            fn[c] = 0.0
            fvec[c, 0] = 0.0
            fvec[c, 1] = 0.0
            fvec[c, 2] = 0.0
        return 0
    kn = contact_stiffness(radius[a], radius[b], kappa, efac)
    ks = xi * kn
    d, nx, ny, nz, _, f0, f1, f2 = shear_trial(
        pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2], vel[a, 0], vel[a, 1],
        vel[a, 2], vel[b, 0], vel[b, 1], vel[b, 2], dt, ks, fs[c, 0], fs[c, 1], fs[c, 2])
    f_n = kn * (d0 - d)
    f0, f1, f2, slip = limit_shear(f0, f1, f2, f_n * tan_c, ks)
    fs[c, 0] = f0
    fs[c, 1] = f1
    fs[c, 2] = f2
    fn[c] = f_n
    slip_work[c] += slip
    fvec[c, 0] = f_n * nx + f0
    fvec[c, 1] = f_n * ny + f1
    fvec[c, 2] = f_n * nz + f2
    return 1


@njit_inline
def scatter_one(p, pi, pj, pfvec, force):
    """Add pair p's force (of a on b) to b and subtract it from a."""
    a = pi[p]
    b = pj[p]
    force[b, 0] += pfvec[p, 0]
    force[b, 1] += pfvec[p, 1]
    force[b, 2] += pfvec[p, 2]
    force[a, 0] -= pfvec[p, 0]
    force[a, 1] -= pfvec[p, 1]
    force[a, 2] -= pfvec[p, 2]


@njit_inline
def react_one(p, pi, pfvec, force):
    """Subtract pair p's force from its a only (a cut pair: b adds it, integrate.add_cut)."""
    a = pi[p]
    force[a, 0] -= pfvec[p, 0]
    force[a, 1] -= pfvec[p, 1]
    force[a, 2] -= pfvec[p, 2]


@njit_inline
def link_block(l0, n, buf, pos, vel, dt, li, lj, d_eq, area, state, fsf, d_min, soft, breakable,
               tensile, cohesion, beta, law):
    """Links l0 .. l0+n-1 (n <= BLOCK) in their common case, into ``buf``.

    The arithmetic of :func:`link_one` (the paper's law: it runs only when every link is of
    that law, ``law.paper_only``) (through :func:`sdec_cli.kernels.laws.shear_trial` and
    :func:`sdec_cli.kernels.laws.elastic_normal`) for a cohesive breakable link whose normal force is
    on the compression or elastic tension line, whose trial shear force is within its
    Mohr-Coulomb limit (eq. 13, which then leaves it unchanged) and whose state does not
    change, or a glued platen link; row ``_OK`` is 1 where that holds, else 0 (and the other
    rows are meaningless).  No jump and no store outside ``buf``: the loop vectorises.  ``fsf``: the shear forces
    flat (3 m,), a row stride LLVM knows (with ``fs[l, k]`` it vectorises only for a stride
    of 1, which it tests at run time)."""
    kappa = law.kappa
    xi = law.xi
    tan_i = law.tan_i
    alpha = law.alpha
    per_link = law.per_link
    for k in range(n):
        l = np.uint64(l0 + k)
        a = np.uint64(li[l])
        b = np.uint64(lj[l])
        de = d_eq[l]
        ar = area[l]
        kn = kappa * ar / de
        t_l = link_value(tensile, l, law.tensile, per_link)
        c_l = link_value(cohesion, l, law.cohesion, per_link)
        b_l = link_value(beta, l, law.beta, per_link)
        was = state[l]
        s = soft[l]
        d, nx, ny, nz, _, f0, f1, f2 = shear_trial(
            pos[a, 0], pos[a, 1], pos[a, 2], pos[b, 0], pos[b, 1], pos[b, 2],
            vel[a, 0], vel[a, 1], vel[a, 2], vel[b, 0], vel[b, 1], vel[b, 2], dt, xi * kn,
            fsf[3 * l], fsf[3 * l + 1], fsf[3 * l + 2])
        dm0 = d_min[l]
        f_n, dm, ok = elastic_normal(d, de, kn, t_l * ar, b_l, alpha, dm0, s)
        fs_max = c_l * ar + f_n * tan_i
        mag2 = f0 * f0 + f1 * f1 + f2 * f2
        ok = ok & (fs_max > 0.0) & (mag2 <= fs_max * fs_max) & (
            (was == SOFTENING) | ((was == INTACT) & (s <= 0.0)))
        # a glued platen link: elastic whatever the distance, the trial shear force kept
        glued = not breakable[l]
        f_n = kn * (de - d) if glued else f_n
        dm = dm0 if glued else dm
        ok = ok | glued
        uk = np.uint64(k)
        buf[_F0 * BLOCK + uk] = f0
        buf[_F1 * BLOCK + uk] = f1
        buf[_F2 * BLOCK + uk] = f2
        buf[_FN * BLOCK + uk] = f_n
        buf[_V0 * BLOCK + uk] = f_n * nx + f0
        buf[_V1 * BLOCK + uk] = f_n * ny + f1
        buf[_V2 * BLOCK + uk] = f_n * nz + f2
        buf[_DM * BLOCK + uk] = dm
        buf[_OK * BLOCK + uk] = 1.0 if ok else 0.0


@njit_inline
def _link_range(l_start, l_end, scatter, buf, B, L, fsf, fvf, ff, dt, law, step):
    """Links l_start .. l_end-1 block by block: the common case of the block
    (:func:`link_block`), each link's results stored from the buffer, or the whole law
    (:func:`link_one`) for a link not in its common case, then the forces onto the elements
    in link order (``ff``: the leaf's forces, flat; ``scatter``: both elements, else a only).
    Unsigned indices: no wraparound test at each access."""
    pos, vel, radius = B.pos, B.vel, B.radius
    li, lj, d_eq, area, state, fs, d_min, soft = (L.i, L.j, L.d_eq, L.area, L.state, L.fs,
                                                  L.d_min, L.soft)
    fn, slip_work, rupture_work, fvec = L.fn, L.slip_work, L.rupture_work, L.fvec
    breakable, tensile, cohesion, beta = L.breakable, L.tensile, L.cohesion, L.beta
    broken_step, rupture_mode = L.broken_step, L.rupture_mode
    nb = 0
    for l0 in range(l_start, l_end, BLOCK):
        n = min(BLOCK, l_end - l0)
        link_block(l0, n, buf, pos, vel, dt, li, lj, d_eq, area, state, fsf, d_min, soft,
                   breakable, tensile, cohesion, beta, law)
        for k in range(n):
            l = np.uint64(l0 + k)
            uk = np.uint64(k)
            if buf[_OK * BLOCK + uk] != 0.0:
                fsf[3 * l] = buf[_F0 * BLOCK + uk]
                fsf[3 * l + 1] = buf[_F1 * BLOCK + uk]
                fsf[3 * l + 2] = buf[_F2 * BLOCK + uk]
                fn[l] = buf[_FN * BLOCK + uk]
                fvf[3 * l] = buf[_V0 * BLOCK + uk]
                fvf[3 * l + 1] = buf[_V1 * BLOCK + uk]
                fvf[3 * l + 2] = buf[_V2 * BLOCK + uk]
                d_min[l] = buf[_DM * BLOCK + uk]
            else:
                nb += link_one(l, pos, vel, radius, dt, li, lj, d_eq, area, state, fs, d_min,
                               soft, fn, slip_work, rupture_work, fvec, breakable, tensile,
                               cohesion, beta, broken_step, rupture_mode, L.rate, L.dif, law,
                               step)
        for k in range(n):
            l = np.uint64(l0 + k)
            a = np.uint64(3 * li[l])
            f0 = fvf[3 * l]
            f1 = fvf[3 * l + 1]
            f2 = fvf[3 * l + 2]
            if scatter:
                b = np.uint64(3 * lj[l])
                ff[b] += f0
                ff[b + 1] += f1
                ff[b + 2] += f2
            ff[a] -= f0
            ff[a + 1] -= f1
            ff[a + 2] -= f2
    return nb


@njit_inline
def _law_range(l_start, l_end, scatter, B, L, dt, law, step):
    """Links l_start .. l_end-1 one by one, each through the law of its law id
    (:func:`link_law`) and its force onto its elements in link order (the additions of
    :func:`_link_range`, in the same order: the same bits): the link pass of a state with links
    of another law than the paper's (``law.paper_only`` False), scalar."""
    nb = 0
    for l in range(l_start, l_end):
        nb += link_law(l, B.pos, B.vel, B.radius, dt, L.i, L.j, L.d_eq, L.area, L.state, L.fs,
                       L.d_min, L.soft, L.fn, L.slip_work, L.rupture_work, L.fvec, L.law_id,
                       L.breakable, L.tensile, L.cohesion, L.beta, L.broken_step,
                       L.rupture_mode, L.rate, L.dif, law, step)
        if scatter:
            scatter_one(l, L.i, L.j, L.fvec, B.leaf_force)
        else:
            react_one(l, L.i, L.fvec, B.leaf_force)
    return nb


@njit_loop
def law_leaves(c0, c1, ptr, B, L, dt, law, step):
    """:func:`link_leaves` for a state with links of another law than the paper's: each link
    through the law of its law id (:func:`_law_range`).  A function of its own: inside
    link_leaves this loop cost the paper's pass 1-1.5 % of the step."""
    nb = 0
    for c in range(c0, c1):
        nb += _law_range(ptr[2 * c], ptr[2 * c + 1], True, B, L, dt, law, step)
        nb += _law_range(ptr[2 * c + 1], ptr[2 * c + 2], False, B, L, dt, law, step)
    return nb


@njit_loop
def link_leaves(c0, c1, ptr, B, L, dt, law, step):
    """The links of leaves c0 .. c1-1 in order (``ptr``: their ranges, partition.pair_order),
    each force into its ``fvec`` and onto its elements in the leaf (both for an interior link,
    its i for a cut one); returns how many broke.

    A function of its own, called once per thread from the step kernel's parallel loop; the
    links of each part of a leaf go by blocks of BLOCK (:func:`_link_range`) when every link is
    of the paper's law (``law.paper_only``; else the step kernel calls :func:`law_leaves`,
    one by one through the law-id switch): the vectorised common case is the paper's.
    """
    fsf = L.fs.reshape(L.fs.shape[0] * 3)
    fvf = L.fvec.reshape(L.fvec.shape[0] * 3)
    ff = B.leaf_force.reshape(B.leaf_force.shape[0] * 3)
    buf = block_buffer()
    nb = 0
    for c in range(c0, c1):
        nb += _link_range(ptr[2 * c], ptr[2 * c + 1], True, buf, B, L, fsf, fvf, ff, dt, law,
                          step)
        nb += _link_range(ptr[2 * c + 1], ptr[2 * c + 2], False, buf, B, L, fsf, fvf, ff, dt,
                          law, step)
    return nb


@njit_inline
def _contact_loop(pos, vel, radius, dt, ci, cj, fs, fn, slip_work, fvec, kappa, xi, tan_c,
                  efac, force, scatter):
    touching = 0
    for c in range(ci.shape[0]):
        if contact_one(c, pos, vel, radius, dt, ci, cj, fs, fn, slip_work, fvec, kappa, xi,
                       tan_c, efac):
            touching += 1
            if scatter:
                scatter_one(c, ci, cj, fvec, force)
            else:
                react_one(c, ci, fvec, force)
    return touching


@njit_inline
def _contact_part(k0, k1, B, C, dt, law, scatter):
    return _contact_loop(B.pos, B.vel, B.radius, dt, C.i[k0:k1], C.j[k0:k1], C.fs[k0:k1],
                         C.fn[k0:k1], C.slip_work[k0:k1], C.fvec[k0:k1], law.kappa, law.xi,
                         law.tan_c, law.efac, B.leaf_force, scatter)


@njit_loop
def contact_leaves(c0, c1, ptr, B, C, dt, law):
    """The contacts of leaves c0 .. c1-1 in order, forces into ``fvec`` (0 when apart) and onto
    their elements in the leaf; returns how many touch."""
    touching = 0
    for c in range(c0, c1):
        touching += _contact_part(ptr[2 * c], ptr[2 * c + 1], B, C, dt, law, True)
        touching += _contact_part(ptr[2 * c + 1], ptr[2 * c + 2], B, C, dt, law, False)
    return touching
