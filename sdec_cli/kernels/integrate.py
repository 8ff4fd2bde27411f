"""[kernels] Leapfrog time stepping, local damping, prescribed platens, critical time step.

One call of :func:`advance` makes many steps without returning to Python: per step it sets the
platen velocities from the programme, completes each element's pair force and kicks and drifts
it (translations only: rotations are blocked, as in the paper), then computes the link and
contact forces at the new positions leaf by leaf (:mod:`sdec_cli.kernels.partition`), and sums the
platen forces and the external work.  One parallel loop per call, its threads meeting between
the phases of each step (:mod:`sdec_cli.kernels.team`), and bit-identical results whatever the number
of threads (see :func:`advance`).  It returns ``(status, steps made, info)`` instead of raising:

* ``DONE``: all steps made; ``info`` the number of them that thread 0 made alone, because a
  thread kept missing the meetings (its core given to another process: the caller may use
  fewer threads, :mod:`sdec_cli.governor`);
* ``REBUILD``: the two largest displacements since the contact list was built add up to more
  than the Verlet trigger (two elements may have closed the skin: no other pair can have
  approached by more); the caller rebuilds the list and calls again (the state is consistent:
  a whole step was made); ``info`` as for DONE;
* ``NONFINITE``: a velocity became non-finite; ``info`` is the element index.

Between steps the state is ``(x_n, v_{n-1/2}, F_n)``; the damping of Cundall,
``F_k <- F_k - lambda |F_k| sign(v_k)``, uses ``v_{n-1/2}``.  Imports numba (via ``_jit``),
numpy, the force kernels and the state's declarations (its named tuples come from
them) only.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import fields
from typing import NamedTuple

import numpy as np

from sdec_cli._jit import njit, njit_inline, pjit, prange
from sdec_cli.kernels.forces import contact_leaves, law_leaves, link_leaves
from sdec_cli.kernels.rotations import spin_contact_leaves, spin_link_leaves
from sdec_cli.state import SHORTCUT_PARAMETERS, UNIFORM_PARAMETERS, Links
from sdec_cli.kernels.team import barrier, cycles

DONE, REBUILD, NONFINITE = 0, 1, 2

# thread 0 makes the rest of a call alone once the team has spent more than this share of its
# time waiting at the meetings (the team is then slower than one thread would be; on a quiet
# machine the share is a few per cent), counted over windows of this many time-stamp cycles on
# each thread (5-20 ms)
SOLO_WAIT_SHARE = 0.5
SOLO_AFTER_CYCLES = 20_000_000

# how the speed of a prescribed group follows time (Boundary.kind); the velocity of each of its
# elements is speed * direction
RAMP, TABLE, BAR_INPUT, BAR_OUTPUT = 0, 1, 2, 3

# accumulator slots (acc array)
EXT_WORK, BROKEN_COUNT, TOUCHING, N_ACC = 0, 1, 2, 4


class Bodies(NamedTuple):
    """Element arrays the step reads and writes (n elements)."""

    pos: np.ndarray        # (n, 3) m
    vel: np.ndarray        # (n, 3) m/s, over the last half step
    force: np.ndarray      # (n, 3) N, pair forces at the current positions
    radius: np.ndarray     # (n,) m
    mass: np.ndarray       # (n,) kg
    damp_work: np.ndarray  # (n,) J, dissipated by local damping
    bc_id: np.ndarray      # (n,) int8: 0 free, g > 0 prescribed by group g of the Boundary
    ext_force: np.ndarray  # (n, 3) N, applied forces (pressures) on free elements
    ext_work: np.ndarray   # (n,) J, work of ext_force
    ref_pos: np.ndarray    # (n, 3) m, positions when the contact list was built
    leaf_force: np.ndarray  # (n, 3) N, what the element's leaf added of the pair forces
    # free rotations (state.Elements; rows 0 when blocked): rad/s, N m, kg m^2, N m, J
    angvel: np.ndarray
    torque: np.ndarray
    inertia: np.ndarray
    leaf_torque: np.ndarray
    spin_damp_work: np.ndarray


# Cohesive links (m): every array of state.Links (pair, history, per-link law parameters),
# by the same names, in the order of their declaration
LinkArrays = namedtuple("LinkArrays", [f.name for f in fields(Links)])


class ContactArrays(NamedTuple):
    """Frictional contacts of never-linked pairs (k), rebuilt with the Verlet list."""

    i: np.ndarray
    j: np.ndarray
    fs: np.ndarray
    fn: np.ndarray
    slip_work: np.ndarray
    fvec: np.ndarray
    tvec: np.ndarray  # (k, 3) N m, torque on b (free rotations; (0, 3) when blocked)


class Leaves(NamedTuple):
    """The leaves of the parallel step (sdec_cli.kernels.partition): the pair ranges of each leaf, and
    the cut pairs by their element j, element by element in the fixed order of its force sum
    (:func:`sdec_cli.kernels.partition.incidence`: element ``elem[q]`` adds the fvec of pair
    ``pair[q]``, for q in ``ptr[e]:ptr[e+1]``)."""

    links: np.ndarray         # (2 LEAVES + 1,) int64: interior, then cut links of each leaf
    contacts: np.ndarray      # (2 LEAVES + 1,) int64: the same for contacts
    link_ptr: np.ndarray      # (n + 1,) int64
    link_elem: np.ndarray     # (cut links,) int32
    link_pair: np.ndarray     # (cut links,) int32
    contact_ptr: np.ndarray   # (n + 1,) int64
    contact_elem: np.ndarray  # (cut contacts,) int32
    contact_pair: np.ndarray  # (cut contacts,) int32


# Scalars of the law and of the step: the uniform law parameters (state.UNIFORM_PARAMETERS);
# the step's damping (lambda), Verlet trigger (m: rebuild when the two largest displacements
# add up to more) and has_ext (any non-zero ext_force); per_link (False: every per-link float
# parameter, state.SHORTCUT_PARAMETERS, is uniform and its value is here, read instead of the
# array); paper_only (every link is of the paper's law, state.PAPER_LAW); then the solo rule:
# thread 0 goes on alone once the team has waited more than solo_share of its time in a
# window of solo_after time-stamp cycles per thread (see advance)
Law = namedtuple(
    "Law", [p.name for p in UNIFORM_PARAMETERS] + ["damping", "trigger", "has_ext", "per_link"]
    + [p.name for p in SHORTCUT_PARAMETERS] + ["paper_only", "solo_share", "solo_after"],
    defaults=(SOLO_WAIT_SHARE, SOLO_AFTER_CYCLES))


class Boundary(NamedTuple):
    """Boundary conditions as data: per group g >= 1 a prescribed velocity ``speed(t) dir``.

    ``elems``: indices of every prescribed element, increasing; ``kind[g]`` one of RAMP,
    TABLE, BAR_INPUT, BAR_OUTPUT with ``params[g]``:

    * RAMP ``[v, t_ramp, t_stop, -]``: speed rises linearly to v over t_ramp, stays, and is 0
      from t_stop on (a constant speed is t_ramp = 0; a servo sets v between kernel calls);
    * TABLE ``[column, -, -, -]``: speed interpolated in ``table[:, column]`` at t;
    * BAR_INPUT ``[Z, column, -, -]``: elastic input bar of impedance Z with the incident force
      in ``table[:, column]``: ``v = (2 F_I - F_face) / Z``, F_face the compressive force of
      the specimen on the group along dir;
    * BAR_OUTPUT ``[Z, -, -, -]``: elastic output bar, ``v = F_face / Z`` (F_face pushing the
      group along dir).

    Written by the kernel: ``force[g]`` the sum of the pair forces on the group's elements and
    ``speed[g]`` its speed, of the last step.  Row 0 (free elements) is unused.
    """

    elems: np.ndarray   # (p,) int64
    kind: np.ndarray    # (G,) int64
    dirn: np.ndarray    # (G, 3)
    params: np.ndarray  # (G, 4)
    table: np.ndarray   # (T, c), column 0 time
    force: np.ndarray   # (G, 3) N
    speed: np.ndarray   # (G,) m/s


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
def group_speed(kind, prm, table, t, fx, fy, fz, dx, dy, dz):
    """Speed of one prescribed group at time t (see :class:`Boundary`); (fx, fy, fz) is the
    pair force on the group at the last step, (dx, dy, dz) its direction."""
    if kind == RAMP:
        if t >= prm[2]:
            return 0.0
        if prm[1] > 0.0 and t < prm[1]:
            return prm[0] * t / prm[1]
        return prm[0]
    if kind == TABLE:
        return interp(table, int(prm[0]), t)
    along = fx * dx + fy * dy + fz * dz
    if kind == BAR_INPUT:
        return (2.0 * interp(table, int(prm[1]), t) + along) / prm[0]
    return along / prm[0]


@njit_inline
def add_cut(e0, e1, force, ptr, elem, pair, fvec):
    """Add onto elements e0 .. e1-1 the forces of the cut pairs of which they are the j
    (``force``: their ``leaf_force``, which holds the rest), in the order of the incidence
    lists.  One flat loop over them: a loop per element costs more than its few pairs.  Unsigned indices: numba then skips the
    negative-index wraparound test of every access."""
    for q in range(ptr[e0], ptr[e1]):
        uq = np.uint64(q)
        e = np.uint64(elem[uq])
        p = np.uint64(pair[uq])
        force[e, 0] += fvec[p, 0]
        force[e, 1] += fvec[p, 1]
        force[e, 2] += fvec[p, 2]


@njit_inline
def pair_sum(e, force, ptr, pair, fvec, cptr, cpair, cfvec):
    """The whole pair force on element e as :func:`add_cut` makes it (the same additions in the
    same order), without writing it."""
    fx = force[e, 0]
    fy = force[e, 1]
    fz = force[e, 2]
    for q in range(ptr[e], ptr[e + 1]):
        p = pair[q]
        fx += fvec[p, 0]
        fy += fvec[p, 1]
        fz += fvec[p, 2]
    for q in range(cptr[e], cptr[e + 1]):
        p = cpair[q]
        fx += cfvec[p, 0]
        fy += cfvec[p, 1]
        fz += cfvec[p, 2]
    return fx, fy, fz


@njit_inline
def kick_one(e, pos, vel, force, mass, damp_work, bc_id, ext_force, ext_work, ref_pos, vel_g,
             dt, damping, has_ext):
    """Leapfrog kick (under its whole pair force ``force[e]``) + drift of element e; returns
    (non-finite?, squared displacement since the contact list was built)."""
    g = bc_id[e]
    bad = 0
    if g == 0:
        inv_m = dt / mass[e]
        w = 0.0
        ext = 0.0
        for k in range(3):
            f = force[e, k]
            if has_ext:
                f += ext_force[e, k]
            v = vel[e, k]
            if damping > 0.0 and v != 0.0:
                fd = -damping * abs(f) * (1.0 if v > 0.0 else -1.0)
                vn = v + (f + fd) * inv_m
                w -= fd * 0.5 * (v + vn) * dt
            else:
                vn = v + f * inv_m
            vel[e, k] = vn
            if has_ext:
                ext += ext_force[e, k] * vn * dt  # the drift of this step is vn dt
            if not math.isfinite(vn):
                bad = 1
        if w != 0.0:
            damp_work[e] += w
        if ext != 0.0:
            ext_work[e] += ext
    else:
        vel[e, 0] = vel_g[g, 0]
        vel[e, 1] = vel_g[g, 1]
        vel[e, 2] = vel_g[g, 2]
    x = pos[e, 0] + dt * vel[e, 0]
    y = pos[e, 1] + dt * vel[e, 1]
    z = pos[e, 2] + dt * vel[e, 2]
    pos[e, 0] = x
    pos[e, 1] = y
    pos[e, 2] = z
    rx = x - ref_pos[e, 0]
    ry = y - ref_pos[e, 1]
    rz = z - ref_pos[e, 2]
    return bad, rx * rx + ry * ry + rz * rz


@njit_inline
def top_two(d1, d2, r):
    """The two largest of (d1 >= d2) and r."""
    if r > d2:
        if r > d1:
            return r, d1
        return d1, r
    return d1, d2


@njit_inline
def part_range(total, parts, c):
    """Range c of ``total`` items cut into ``parts`` ranges of (nearly) equal counts."""
    return total * c // parts, total * (c + 1) // parts


def thread_shares(A: Leaves, threads: int) -> dict[str, float]:
    """The largest share of one thread in each parallel region of a step, for ``threads``
    threads, as :func:`advance` splits the work: ``elements`` (:func:`part_range` of the
    elements; work 3 per element, the kick, plus 1 per cut pair end it adds: about their costs
    at 1 thread, 8 and 2.5 ns) and ``pairs`` (:func:`part_range` of the leaves; work one per
    pair).  1 / threads is a perfect split."""
    n = A.link_ptr.shape[0] - 1
    work = 3.0 + np.diff(A.link_ptr) + np.diff(A.contact_ptr)
    cum = np.concatenate([[0.0], np.cumsum(work)])
    cuts = [part_range(n, threads, c)[0] for c in range(threads)] + [n]
    elem = float(np.max(np.diff(cum[cuts])) / cum[-1]) if n else 0.0
    leaves = (A.links.shape[0] - 1) // 2
    per = []
    for c in range(threads):
        c0, c1 = part_range(leaves, threads, c)
        per.append(A.links[2 * c1] - A.links[2 * c0] + A.contacts[2 * c1] - A.contacts[2 * c0])
    total = A.links[-1] + A.contacts[-1]
    pairs = float(max(per) / total) if total else 0.0
    return {"elements": elem, "pairs": pairs}


@njit
def group_forces(B, bc, power, moved):
    """The pair forces on each prescribed group (into bc.force), from the whole ``force`` of
    its elements, and their power on the specimen at the elements' velocities (``moved``:
    their new velocities are set already, ``power[e]`` holds ``F . v`` at the old ones)."""
    ng = bc.force.shape[0]
    for g in range(ng):
        bc.force[g, 0] = 0.0
        bc.force[g, 1] = 0.0
        bc.force[g, 2] = 0.0
    p = 0.0
    force = B.force
    vel = B.vel
    for q in range(bc.elems.shape[0]):
        e = bc.elems[q]
        g = B.bc_id[e]
        bc.force[g, 0] += force[e, 0]
        bc.force[g, 1] += force[e, 1]
        bc.force[g, 2] += force[e, 2]
        if moved:
            p -= power[e]
        else:
            p -= force[e, 0] * vel[e, 0] + force[e, 1] * vel[e, 1] + force[e, 2] * vel[e, 2]
    return p


@njit
def set_speeds(bc, t, vel_g):
    """The speed of every prescribed group at time t (into bc.speed) and its velocity."""
    set_speeds_into(bc, t, vel_g, bc.speed, True)


@njit_inline
def set_speeds_into(bc, t, vel_g, speed, write):
    """The velocity of every prescribed group at time t into ``vel_g``, and (``write``) its
    speed into ``speed`` (bc.speed: a plain array, as parallel loops need it)."""
    for g in range(1, bc.kind.shape[0]):
        d = bc.dirn[g]
        v = group_speed(bc.kind[g], bc.params[g], bc.table, t, bc.force[g, 0], bc.force[g, 1],
                        bc.force[g, 2], d[0], d[1], d[2])
        if write:
            speed[g] = v
        vel_g[g, 0] = v * d[0]
        vel_g[g, 1] = v * d[1]
        vel_g[g, 2] = v * d[2]


@njit_inline
def step_elements(q, parts, early, n, pos, vel, force, mass, acc_f, damp_work, bc_id,
                  ext_force, ext_work, ref_pos, lptr, lelem, lpair, lfvec, cptr, celem, cpair,
                  cfvec, power, vel_g, dt, damping, has_ext, top, bad):
    """Phase 1 of a step for element range q of ``parts``: the pair force of each element
    completed (:func:`add_cut`), each free element (and, without elastic bars, each prescribed
    one) kicked and drifted; the range's two largest squared displacements into ``top[q]``,
    its count of non-finite velocities into ``bad[q]``."""
    e0, e1 = part_range(n, parts, q)
    add_cut(e0, e1, acc_f, lptr, lelem, lpair, lfvec)
    add_cut(e0, e1, acc_f, cptr, celem, cpair, cfvec)
    b_ = 0
    d1 = 0.0
    d2 = 0.0
    for e in range(e0, e1):
        ue = np.uint64(e)
        # the whole pair force; the leaf's part starts again from 0 for this step
        fx = acc_f[ue, 0]
        fy = acc_f[ue, 1]
        fz = acc_f[ue, 2]
        force[ue, 0] = fx
        force[ue, 1] = fy
        force[ue, 2] = fz
        acc_f[ue, 0] = 0.0
        acc_f[ue, 1] = 0.0
        acc_f[ue, 2] = 0.0
        if bc_id[ue] == 0 or early:
            if bc_id[ue] != 0:
                power[ue] = fx * vel[ue, 0] + fy * vel[ue, 1] + fz * vel[ue, 2]
            x_, r2 = kick_one(ue, pos, vel, force, mass, damp_work, bc_id, ext_force,
                              ext_work, ref_pos, vel_g, dt, damping, has_ext)
            b_ += x_
            d1, d2 = top_two(d1, d2, r2)
    bad[q] = b_
    top[q, 0] = d1
    top[q, 1] = d2


@njit_inline
def spin_elements(q, parts, n, bc_id, angvel, torque, inertia, leaf_torque, spin_damp_work,
                  lptr, lelem, lpair, ltvec, cptr, celem, cpair, ctvec, dt, damping):
    """Phase 1 of a step for the rotations of element range q (free rotations only): the
    torque of each element completed as its force is (:func:`add_cut`), each free element's
    angular velocity kicked under it with the local damping of the translations (Cundall's,
    on each component of the torque, work into ``spin_damp_work``); prescribed elements do
    not rotate.  (Nothing to drift: the laws are incremental, no orientation is needed.)
    Returns the count of non-finite angular velocities."""
    e0, e1 = part_range(n, parts, q)
    add_cut(e0, e1, leaf_torque, lptr, lelem, lpair, ltvec)
    add_cut(e0, e1, leaf_torque, cptr, celem, cpair, ctvec)
    bad = 0
    for e in range(e0, e1):
        w = 0.0
        for k in range(3):
            t = leaf_torque[e, k]
            torque[e, k] = t
            leaf_torque[e, k] = 0.0
            if bc_id[e] != 0:
                continue
            om = angvel[e, k]
            if damping > 0.0 and om != 0.0:
                td = -damping * abs(t) * (1.0 if om > 0.0 else -1.0)
                on = om + (t + td) * dt / inertia[e]
                w -= td * 0.5 * (om + on) * dt
            else:
                on = om + t * dt / inertia[e]
            angvel[e, k] = on
            if not math.isfinite(on):
                bad = 1
        if w != 0.0:
            spin_damp_work[e] += w
    return bad


@njit
def step_groups(s, t, dt, early, parts, B, bc, law, acc, power, vel_g, top, shared, elems):
    """The serial part of a step, after phase 1 (one thread): the forces on the prescribed
    groups (of this step's positions) and the power on their last velocities close the
    previous step's work (trapezoid over the step); their speeds at mid-step (elastic bars:
    from these forces), the power of these forces on them and (elastic bars) their move; the
    Verlet trigger: returns 1 if the list must be rebuilt, else 0.  ``shared``: [power of the
    previous step]."""
    p_new = group_forces(B, bc, power, early)
    if s > 0:
        acc[EXT_WORK] += 0.5 * (shared[0] + p_new) * dt
    ng = bc.kind.shape[0]
    if not early:
        set_speeds(bc, t + 0.5 * dt, vel_g)
    p_old = 0.0
    for g in range(1, ng):
        p_old -= (bc.force[g, 0] * vel_g[g, 0] + bc.force[g, 1] * vel_g[g, 1]
                  + bc.force[g, 2] * vel_g[g, 2])
    shared[0] = p_old
    d1 = 0.0
    d2 = 0.0
    for q in range(parts):
        d1, d2 = top_two(d1, d2, top[q, 0])
        d1, d2 = top_two(d1, d2, top[q, 1])
    if not early:
        for q in range(elems.shape[0]):
            _, r2 = kick_one(elems[q], B.pos, B.vel, B.force, B.mass, B.damp_work, B.bc_id,
                             B.ext_force, B.ext_work, B.ref_pos, vel_g, dt, law.damping,
                             law.has_ext)
            d1, d2 = top_two(d1, d2, r2)
    # the two largest displacements (a max: the same whatever the split among threads)
    return 1 if math.sqrt(d1) + math.sqrt(d2) > law.trigger else 0


# The variants of the step kernel.  numba compiles every branch of a function, taken or not,
# unless the branch tests whether an argument is None and that argument's type is None: then the
# branch is pruned before typing (numba's dead-branch pruning, also through inlined callees).
# So the step kernel takes markers (None or True): ``spin`` (free rotations), and for the links'
# law a pair of which exactly one is None, ``mixed`` and ``paper``; numba compiles (and caches) one specialisation per combination on first use, each
# with only its own passes: a run of the paper's law with blocked rotations compiles neither the
# free-rotation passes nor the law-id switch.  The marker that is not None is True.
Variant = namedtuple("Variant", ["spin", "mixed", "paper"])


def variant(law) -> Variant:
    """The markers of ``law``'s kernel variant: free or blocked rotations (``law.rotations``),
    links of several laws (the law-id switch) or of the paper's only (``law.paper_only``)."""
    return Variant(True if law.rotations else None, None if law.paper_only else True,
                   True if law.paper_only else None)


def advance(nsteps, dt, step0, B, L, C, A, law, bc, acc, parts):
    """Make up to ``nsteps`` steps from step ``step0`` (:func:`advance_variant`, the variant of
    ``law``); returns ``(status, steps_made, info)``."""
    return advance_variant(nsteps, dt, step0, B, L, C, A, law, bc, acc, parts, *variant(law))


@pjit
def advance_variant(nsteps, dt, step0, B, L, C, A, law, bc, acc, parts, spin, mixed, paper):
    """Make up to ``nsteps`` steps from step ``step0``; returns ``(status, steps_made, info)``.
    ``spin`` .. ``paper``: the markers of the variant (:data:`Variant`, :func:`variant`).

    One parallel loop for the whole call: one iteration per thread, the threads meeting at a
    barrier (:func:`sdec_cli.kernels.team.barrier`) between the phases of each step.  Per step: (1) each thread takes an even range of elements
    (:func:`step_elements`): their pair force completed (``leaf_force`` holds what their leaf
    added; the cut pairs of other leaves ending on them are added, :func:`add_cut`), then each
    free element kicked under it, the applied and the damping forces, and drifted, and each
    prescribed one moved at its group's speed at mid-step (:func:`set_speeds`, each thread
    into its own copy); meeting; thread 0 alone the forces on the prescribed groups and their
    work (:func:`step_groups`; with elastic bars, whose speed depends on these forces, the
    groups' speeds and moves come only then, and a meeting follows); (2) each thread an even
    range of leaves, the pair forces at the new positions, each into its own slot and onto its
    elements in the leaf (into ``leaf_force``: :mod:`sdec_cli.kernels.partition`, ``A``:
    :class:`Leaves`); meeting.  No element is written by two threads and every sum has one
    order, so the bits do not depend on the number of threads.  When the team has spent more
    than ``law.solo_share`` of its time waiting at the meetings over a window of
    ``law.solo_after`` cycles (a thread not running: a busy machine; x86-64 only,
    :func:`sdec_cli.kernels.team.cycles`), the others leave and thread 0 makes the rest of the call
    alone, through the same ranges in the same order (the same bits); ``info`` counts those
    steps.  Before returning, one more parallel loop completes ``force`` (:func:`pair_sum`), the
    group forces and the work of the last step.

    ``parts`` must be ``numba.get_num_threads()`` (or less): every iteration of the team must
    run at the same time, or the first meeting waits forever.  (The kernel cannot ask numba
    itself: a compiled call of ``get_num_threads`` cannot be cached.)

    The time of step k is ``k dt`` exactly (not a running sum), so the result does not depend on
    how a run is cut into calls (outputs, checkpoints, resume).  ``acc`` accumulates the
    external work of the prescribed groups and the broken-link count and holds the number of
    touching contacts (slots EXT_WORK, BROKEN_COUNT, TOUCHING).
    """
    damping = law.damping
    has_ext = law.has_ext
    angvel, torque, inertia, leaf_torque = B.angvel, B.torque, B.inertia, B.leaf_torque
    spin_damp_work, ltvec, ctvec = B.spin_damp_work, L.tvec, C.tvec
    # plain arrays in the parallel loops (numba's parfor does not write through the fields of
    # a named tuple there: the writes to B.pos were lost)
    pos, vel, force, mass, acc_f = B.pos, B.vel, B.force, B.mass, B.leaf_force
    damp_work, bc_id, ext_force, ext_work, ref_pos = (B.damp_work, B.bc_id, B.ext_force,
                                                      B.ext_work, B.ref_pos)
    lptr, lelem, lpair = A.link_ptr, A.link_elem, A.link_pair
    cptr, celem, cpair = A.contact_ptr, A.contact_elem, A.contact_pair
    lranges = A.links
    cranges = A.contacts
    lfvec = L.fvec
    cfvec = C.fvec
    n = pos.shape[0]
    leaves = (lranges.shape[0] - 1) // 2
    ng = bc.kind.shape[0]
    elems = bc.elems
    speed = bc.speed
    team = max(parts, 1)
    vel_g = np.zeros((team, ng, 3))  # each thread's copy of the groups' velocities
    # without elastic bars no speed depends on the forces: the groups move in phase 1
    early = True
    for g in range(1, ng):
        if bc.kind[g] == BAR_INPUT or bc.kind[g] == BAR_OUTPUT:
            early = False
    power = np.zeros(n) if early else np.zeros(0)
    top = np.zeros((team, 2))  # the two largest squared displacements of each range
    bad = np.zeros(team, np.int64)
    broken = np.zeros(team, np.int64)
    touching = np.zeros(team, np.int64)
    shared = np.zeros(1)  # written by thread 0 only: see step_groups
    # [steps made, 1 if a velocity became non-finite, 1 + the step from which thread 0 went on
    # alone (0: never), 1 if the contact list must be rebuilt (step_groups)].  Every flag the
    # parallel loop reads is in an array that its body writes itself: numba's parfor hoists out
    # of the loop a read of an array written only inside a called function (shared[1] > 0 was
    # read once, before the first step, and the call went past the rebuild trigger)
    made = np.zeros(4, np.int64)
    counter = np.zeros(1, np.int64)
    # each thread's time waited at the meetings and time in the call, written before meeting 1
    waited = np.zeros(team, np.int64)
    elapsed = np.zeros(team, np.int64)
    for q in prange(team):
        vg = vel_g[q]
        meeting = 0
        mine = 0  # this thread's waiting so far in the call
        start = cycles()
        solo = False  # thread 0 alone makes every range (the others have left)
        for s in range(nsteps):
            t = (step0 + s) * dt
            r0, r1 = (0, team) if solo else (q, q + 1)
            if early:
                set_speeds_into(bc, t + 0.5 * dt, vg, speed, q == 0)
            for r in range(r0, r1):
                step_elements(r, team, early, n, pos, vel, force, mass, acc_f, damp_work,
                              bc_id, ext_force, ext_work, ref_pos, lptr, lelem, lpair, lfvec,
                              cptr, celem, cpair, cfvec, power, vg, dt, damping, has_ext, top,
                              bad)
                if spin is not None:
                    bad[r] += spin_elements(r, team, n, bc_id, angvel, torque, inertia,
                                            leaf_torque, spin_damp_work, lptr, lelem, lpair,
                                            ltvec, cptr, celem, cpair, ctvec, dt, damping)
            if not solo:
                waited[q] = mine
                elapsed[q] = cycles() - start
                meeting += 1
                mine += barrier(counter, meeting, team)
            nonfinite = 0
            w_all = 0
            e_all = 0
            for r in range(team):
                nonfinite += bad[r]
                w_all += waited[r]
                e_all += elapsed[r]
            if nonfinite > 0:
                if q == 0:
                    made[0] = s
                    made[1] = 1
                break
            if not solo:
                # the team waits more than it works (a thread's core given to another
                # process): thread 0 goes on alone, through the same ranges in their order
                if e_all > law.solo_after * team:
                    if w_all > law.solo_share * e_all:
                        if q != 0:
                            break
                        solo = True
                        made[2] = s + 1
                        r0, r1 = 0, team
                    else:  # a new window: a machine that turns busy is seen as soon
                        mine = 0
                        start = cycles()
            if q == 0:
                made[3] = step_groups(s, t, dt, early, team, B, bc, law, acc, power, vg, top,
                                      shared, elems)
            if not early and not solo:
                meeting += 1
                mine += barrier(counter, meeting, team)
            # pair forces at the new positions, leaf by leaf: a pair adds onto its elements in
            # its leaf only, which no other thread writes
            for r in range(r0, r1):
                c0, c1 = part_range(leaves, team, r)
                if spin is not None:  # free rotations: the spins' shear, the law, the
                    # moments and torques, block by block (rotations.py)
                    broken[r] += spin_link_leaves(c0, c1, lranges, B, L, dt, law,
                                                  step0 + s + 1, paper)
                    touching[r] = spin_contact_leaves(c0, c1, cranges, B, C, dt, law)
                else:
                    if paper is not None:  # vectorised blocks of the paper's law
                        broken[r] += link_leaves(c0, c1, lranges, B, L, dt, law,
                                                 step0 + s + 1)
                    if mixed is not None:  # each link through the law of its law id
                        broken[r] += law_leaves(c0, c1, lranges, B, L, dt, law, step0 + s + 1)
                    touching[r] = contact_leaves(c0, c1, cranges, B, C, dt, law)
            if not solo:
                meeting += 1
                mine += barrier(counter, meeting, team)
            if q == 0:
                made[0] = s + 1
            if made[3] > 0:
                break
    steps = made[0]
    alone = steps - (made[2] - 1) if made[2] > 0 else 0
    nb = 0
    nt = 0
    for r in range(team):
        nb += broken[r]
        nt += touching[r]
    if steps > 0:
        acc[BROKEN_COUNT] += nb
        acc[TOUCHING] = nt
    if made[1] > 0:
        for e in range(n):
            for k in range(3):
                if not math.isfinite(vel[e, k]):
                    return NONFINITE, steps, e
        for e in range(angvel.shape[0]):
            for k in range(3):
                if not math.isfinite(angvel[e, k]):
                    return NONFINITE, steps, e
    if steps > 0:
        # the last step's pair forces, group forces and work, as the next step will find them
        for q in prange(team):
            e0, e1 = part_range(n, team, q)
            for e in range(e0, e1):
                fx, fy, fz = pair_sum(e, acc_f, lptr, lpair, lfvec, cptr, cpair, cfvec)
                force[e, 0] = fx
                force[e, 1] = fy
                force[e, 2] = fz
                if spin is not None:
                    tx, ty, tz = pair_sum(e, leaf_torque, lptr, lpair, ltvec, cptr, cpair,
                                          ctvec)
                    torque[e, 0] = tx
                    torque[e, 1] = ty
                    torque[e, 2] = tz
        p_new = group_forces(B, bc, power, False)
        acc[EXT_WORK] += 0.5 * (shared[0] + p_new) * dt
        if made[3] > 0:
            return REBUILD, steps, alone
    return DONE, nsteps, alone


@njit_inline
def split_spring(k_along, k_across, vx, vy, vz, nx, ny, nz):
    """A link's spring on a vector v split along its normal n: ``k_across v + (k_along -
    k_across) (v . n) n`` (its force, K_n and K_s, or its moment, K_t and K_r)."""
    vn = vx * nx + vy * ny + vz * nz
    return (k_across * vx + (k_along - k_across) * vn * nx,
            k_across * vy + (k_along - k_across) * vn * ny,
            k_across * vz + (k_along - k_across) * vn * nz)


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
        fx, fy, fz = split_spring(kn[l], ks[l], dx, dy, dz, nx, ny, nz)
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
    """Largest eigenvalue of M^-1/2 K M^-1/2 (Rayleigh quotient of the power method), over
    the translations."""
    return _power_method(li, lj, nrm, nrm[:0, 0], nrm[:0, 0], kn, ks, ks[:0], ks[:0], mass,
                         mass[:0], free, iters, seed_vec, 3)


@njit
def _power_method(li, lj, nrm, arm_a, arm_b, kn, ks, kr, kt, mass, inertia, free, iters,
                  seed_vec, dof):
    """Largest eigenvalue of M^-1/2 K M^-1/2 (Rayleigh quotient of the power method) over
    ``dof`` degrees of freedom per element: 3, the translations (:func:`_apply_stiffness`), or
    6 with the rotations (:func:`_apply_stiffness6`; M: the mass for translations, the moment
    of inertia for rotations).

    Plain loops, no array expressions: numba compiles those with error paths that cost
    seconds of start-up.
    """
    n = mass.shape[0]
    inv_sqrt = np.zeros((n, dof))
    q = np.zeros((n, dof))
    for e in range(n):
        if free[e]:
            for k in range(dof):
                inv_sqrt[e, k] = 1.0 / math.sqrt(mass[e] if k < 3 else inertia[e])
                q[e, k] = seed_vec[e, k]
    x = np.zeros((n, dof))
    y = np.zeros((n, dof))
    lam = 0.0
    for it in range(iters):
        norm2 = 0.0
        for e in range(n):
            for k in range(dof):
                norm2 += q[e, k] * q[e, k]
        if norm2 == 0.0:
            return 0.0
        inv = 1.0 / math.sqrt(norm2)
        for e in range(n):
            for k in range(dof):
                q[e, k] *= inv
                x[e, k] = q[e, k] * inv_sqrt[e, k]
        if dof == 3:
            _apply_stiffness(x, y, li, lj, kn, ks, nrm, free)
        else:
            _apply_stiffness6(x, y, li, lj, nrm, arm_a, arm_b, kn, ks, kr, kt, free)
        lam = 0.0
        for e in range(n):
            for k in range(dof):
                y[e, k] *= inv_sqrt[e, k]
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


def critical_timestep(pos, mass, group, li, lj, kn, ks, alpha=1.0, iters=200, seed=0,
                      radius=None, inertia=None, beta_r=0.0, beta_t=0.0):
    """Critical step 2/omega_max of the linked specimen, platens clamped.

    omega_max^2 is the largest eigenvalue of M^-1 K with K assembled from the link stiffness
    blocks (normal stiffness times alpha, the stiffest branch of the law), estimated by power
    iteration; a Gershgorin bound gives a rigorous lower bound on dt_crit.  Returns
    ``(dt_crit, dt_crit_lower_bound)``.  With ``radius`` and ``inertia`` (free rotations) the
    6 degrees of freedom of each element: the shear stiffness at the contact point couples
    translations and rotations, and the rolling and twisting stiffnesses
    ``beta K_s R_a R_b`` join the rotations (:func:`_apply_stiffness6`).
    """
    if radius is not None:
        return _critical_timestep6(pos, mass, group, li, lj, kn, ks, alpha, iters, seed,
                                   radius, inertia, beta_r, beta_t)
    li = np.asarray(li, np.int64)
    lj = np.asarray(lj, np.int64)
    d = pos[lj] - pos[li]
    nrm = d / np.linalg.norm(d, axis=1)[:, None]
    kn_eff = np.asarray(kn, float) * max(1.0, float(alpha))
    ks = np.asarray(ks, float)
    free = group == 0
    rng = np.random.default_rng(seed)
    start = rng.random((len(mass), 3)) - 0.5  # uniform: no libm call in the draw
    lam = _power_iteration(li, lj, kn_eff, ks, nrm, mass, free, iters, start)
    lam_bound = _gershgorin(li, lj, kn_eff, ks, mass, free)
    dt = 2.0 / math.sqrt(lam) if lam > 0 else math.inf
    dt_low = 2.0 / math.sqrt(lam_bound) if lam_bound > 0 else math.inf
    return dt, dt_low


@njit
def _link_block6(x, l, a, b, nrm, arm_a, arm_b, kn, ks, kr, kt, y, free):
    """y += K_l x for link l over the 6 degrees of freedom of its elements (x[:, :3]
    translations, x[:, 3:] rotations): the relative displacement of the contact point
    ``delta = (x_b - x_a) - (l_b th_b + l_a th_a) x n``, its force ``K_n delta_n n + K_s
    delta_t`` (minus the force of a on b), the moments ``K_r dth_t + K_t dth_n n`` of the
    relative rotation; free elements only."""
    nx, ny, nz = nrm[l, 0], nrm[l, 1], nrm[l, 2]
    cx = arm_b[l] * x[b, 3] + arm_a[l] * x[a, 3]
    cy = arm_b[l] * x[b, 4] + arm_a[l] * x[a, 4]
    cz = arm_b[l] * x[b, 5] + arm_a[l] * x[a, 5]
    dx = x[b, 0] - x[a, 0] - (cy * nz - cz * ny)
    dy = x[b, 1] - x[a, 1] - (cz * nx - cx * nz)
    dz = x[b, 2] - x[a, 2] - (cx * ny - cy * nx)
    fx, fy, fz = split_spring(kn[l], ks[l], dx, dy, dz, nx, ny, nz)
    # d delta / d th_b = l_b [n]x: its transpose on f is l_b f x n (l_a for a)
    gx = fy * nz - fz * ny
    gy = fz * nx - fx * nz
    gz = fx * ny - fy * nx
    tx = x[b, 3] - x[a, 3]
    ty = x[b, 4] - x[a, 4]
    tz = x[b, 5] - x[a, 5]
    mx, my, mz = split_spring(kt[l], kr[l], tx, ty, tz, nx, ny, nz)
    if free[b]:
        y[b, 0] += fx
        y[b, 1] += fy
        y[b, 2] += fz
        y[b, 3] += arm_b[l] * gx + mx
        y[b, 4] += arm_b[l] * gy + my
        y[b, 5] += arm_b[l] * gz + mz
    if free[a]:
        y[a, 0] -= fx
        y[a, 1] -= fy
        y[a, 2] -= fz
        y[a, 3] += arm_a[l] * gx - mx
        y[a, 4] += arm_a[l] * gy - my
        y[a, 5] += arm_a[l] * gz - mz


@njit
def _apply_stiffness6(x, y, li, lj, nrm, arm_a, arm_b, kn, ks, kr, kt, free):
    """y = K x over the 6 degrees of freedom of every element (prescribed elements clamp)."""
    for e in range(y.shape[0]):
        for k in range(6):
            y[e, k] = 0.0
    for l in range(li.shape[0]):
        _link_block6(x, l, li[l], lj[l], nrm, arm_a, arm_b, kn, ks, kr, kt, y, free)


@njit
def _gershgorin6(li, lj, nrm, arm_a, arm_b, kn, ks, kr, kt, mass, inertia, free):
    """Gershgorin bound over 6 degrees of freedom: each link's 12 x 12 block assembled column
    by column (:func:`_link_block6` on unit vectors), its absolute values summed by row,
    scaled by M^-1/2 on both sides."""
    n = mass.shape[0]
    row = np.zeros((n, 6))
    x = np.zeros((n, 6))
    y = np.zeros((n, 6))
    every = np.ones(n, np.bool_)
    for l in range(li.shape[0]):
        a = li[l]
        b = lj[l]
        for ec in (a, b):
            for kc in range(6):
                x[ec, kc] = 1.0
                for k in range(6):
                    y[a, k] = 0.0
                    y[b, k] = 0.0
                _link_block6(x, l, a, b, nrm, arm_a, arm_b, kn, ks, kr, kt, y, every)
                x[ec, kc] = 0.0
                if not free[ec]:
                    continue
                mc = mass[ec] if kc < 3 else inertia[ec]
                for er in (a, b):
                    if not free[er]:
                        continue
                    for k in range(6):
                        mr = mass[er] if k < 3 else inertia[er]
                        row[er, k] += abs(y[er, k]) / math.sqrt(mr * mc)
    top = 0.0
    for e in range(n):
        for k in range(6):
            if row[e, k] > top:
                top = row[e, k]
    return top


def _critical_timestep6(pos, mass, group, li, lj, kn, ks, alpha, iters, seed, radius, inertia,
                        beta_r, beta_t):
    """:func:`critical_timestep` with free rotations (6 degrees of freedom per element)."""
    li = np.asarray(li, np.int64)
    lj = np.asarray(lj, np.int64)
    d = pos[lj] - pos[li]
    dist = np.sqrt(np.sum(d * d, axis=1))
    nrm = d / dist[:, None]
    arm_a = 0.5 * (dist + radius[li] - radius[lj])
    arm_b = dist - arm_a
    kn_eff = np.asarray(kn, float) * max(1.0, float(alpha))
    ks = np.asarray(ks, float)
    k0 = ks * radius[li] * radius[lj]
    kr = beta_r * k0
    kt = beta_t * k0
    free = group == 0
    rng = np.random.default_rng(seed)
    start = rng.random((len(mass), 6)) - 0.5
    lam = _power_method(li, lj, nrm, arm_a, arm_b, kn_eff, ks, kr, kt, mass, inertia, free,
                        iters, start, 6)
    lam_bound = _gershgorin6(li, lj, nrm, arm_a, arm_b, kn_eff, ks, kr, kt, mass, inertia,
                             free)
    dt = 2.0 / math.sqrt(lam) if lam > 0 else math.inf
    dt_low = 2.0 / math.sqrt(lam_bound) if lam_bound > 0 else math.inf
    return dt, dt_low
