"""Composition root: a deck and a packing become a :class:`Simulation`; ``advance`` steps it.

``build`` makes the element arrays (mass from the macroscopic density, docs/model.md), the
cohesive links and their law, the critical time step and the first contact list.
``Simulation.advance`` calls the step kernel for many steps at a time, rebuilding the Verlet list
when the kernel asks and raising :class:`~sdec_cli.errors.UnstableError` on non-finite values.
The loading programmes (``sdec_cli.programmes``) drive it.  No I/O here.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from numba import get_num_threads

from sdec_cli.kernels import integrate, partition
from sdec_cli import kernel_shares, portable
from sdec_cli._jit import use_threads
from sdec_cli.errors import DeckError, Problem, UnstableError
from sdec_cli.specimen.links import LinkReport, build_links
from sdec_cli.kernels.neighbours import cell_size, find_pairs
from sdec_cli.programmes import programme_class
from sdec_cli.state import (BOTTOM, LINK_PARAMETERS, SPECIMEN, STATE_FORMAT, TOP, Clock,
                            Contacts, Elements, State, checkpoint_problem, shortcuts)


# Verlet skin of the contact list, in mean specimen radii: rebuilt when the two largest
# displacements since the last rebuild add up to 0.9 of it (no pair can have approached by
# more; until the leaf kernel, when one element had moved 0.45 of it).  Quasistatic runs never
# rebuild; in the Hopkinson deck elements flying off after rupture set the pace: with the
# one-element trigger 0.25 gave 123 rebuilds in 2020 steps, 0.5 gave 60 (1.0: 30, with longer
# contact lists); the two largest: see benchmarks/results.md.  Dynamic programmes (fragments
# in flight) use DYNAMIC_VERLET_SKIN: on decks/hopkinson.toml 29 rebuilds instead of 60 and a
# 4 % faster run, the longer contact list costing less than the rebuilds it saves; quasistatic
# runs keep the shorter list (they seldom rebuild, and every step pays for its length).
VERLET_SKIN = 0.5
DYNAMIC_VERLET_SKIN = 1.0


N_GROUPS = 3  # prescribed-velocity groups at build: 0 free, 1 bottom platen, 2 top platen


def free_boundary(n_groups: int = N_GROUPS, table=None) -> integrate.Boundary:
    """Every group at rest (RAMP to 0 speed) along z, no table."""
    dirn = np.zeros((n_groups, 3))
    dirn[:, 2] = 1.0
    params = np.zeros((n_groups, 4))
    params[:, 2] = math.inf
    return integrate.Boundary(
        elems=np.zeros(0, np.int64), kind=np.full(n_groups, integrate.RAMP, np.int64),
        dirn=dirn, params=params,
        table=np.zeros((2, 3)) if table is None else np.ascontiguousarray(table, np.float64),
        force=np.zeros((n_groups, 3)), speed=np.zeros(n_groups))


@dataclass
class Simulation:
    """A built specimen and its boundary conditions, stepped by :meth:`advance`.

    Boundary conditions are data (:class:`sdec_cli.kernels.integrate.Boundary`): every element has a
    group id (``state.elements.bc_id``, 0 free), each group g >= 1 a prescribed velocity set with
    :meth:`prescribe`; free elements may carry applied forces (``state.elements.ext_force``,
    then :meth:`applied_forces_changed`).  Programmes set these between kernel calls; the
    kernel never knows a programme's name.
    """

    state: State
    law: integrate.Law
    dt: float
    dt_crit: float
    dt_crit_bound: float
    leaf: np.ndarray        # (n,) int32: partition leaf of each element (sdec_cli.kernels.partition)
    link_split: tuple        # (ranges, ptr, elem, code) of the links (partition.leaf_split)
    n_spec: int
    n_bottom: int
    phi_g: float
    skin: float
    report: LinkReport
    bc: integrate.Boundary = field(default_factory=free_boundary)
    acc: np.ndarray = field(default_factory=lambda: np.zeros(integrate.N_ACC))
    contact_split: tuple = ()  # the same for the contacts, set with each contact list
    rebuilds: int = 0
    rebuild_wall: float = 0.0  # s spent in contact rebuilds inside advance (this session)
    # steps thread 0 made alone because a thread kept missing the meetings (integrate.DONE)
    alone_steps: int = 0
    threads: int = 1
    _link_keys: np.ndarray | None = None
    _cell: float = 0.0  # cell size of the contact search, chosen at the first rebuild

    @property
    def time(self) -> float:
        return self.state.clock.time

    @property
    def step(self) -> int:
        return self.state.clock.step

    # ---- boundary conditions ----------------------------------------------------------------
    def set_groups(self, bc_id: np.ndarray) -> None:
        """Assign every element to a group (0 free); groups keep their prescriptions, and new
        group numbers start at rest."""
        e = self.state.elements
        e.bc_id[...] = np.asarray(bc_id, np.int8)
        ng = max(int(e.bc_id.max()) + 1, self.bc.kind.shape[0])
        if ng != self.bc.kind.shape[0]:
            old = self.bc
            bc = free_boundary(ng, old.table)
            k = old.kind.shape[0]
            for name in ("kind", "dirn", "params", "force", "speed"):
                getattr(bc, name)[:k] = getattr(old, name)
            self.bc = bc
        self.bc = self.bc._replace(elems=np.flatnonzero(e.bc_id != 0).astype(np.int64))

    def prescribe(self, group: int, kind: int, params, direction=(0.0, 0.0, 1.0)) -> None:
        """Group ``group`` moves at ``speed(t) * direction`` (see integrate.Boundary)."""
        prm = np.zeros(4)
        prm[:len(params)] = params
        self.bc.kind[group] = kind
        self.bc.params[group] = prm
        d = np.asarray(direction, float)
        self.bc.dirn[group] = d / portable.norm3(d)

    # named motions of a group (what the programmes use; the kinds are integrate's)
    def fix(self, group: int) -> None:
        """The group at rest for good."""
        self.prescribe(group, integrate.RAMP, [0.0, 0.0, math.inf])

    def ramp_to(self, group: int, speed: float, ramp_time: float) -> None:
        """The group accelerates uniformly to ``speed`` (m/s along z) over ``ramp_time``,
        then keeps it (until :meth:`hold`)."""
        self.prescribe(group, integrate.RAMP, [speed, ramp_time, math.inf])

    def set_speed(self, group: int, speed: float) -> None:
        """A servo's setting: the (ramped) group moves at ``speed`` from now on, no ramp; a
        stop time set by :meth:`hold` stays."""
        self.bc.params[group, 0] = speed
        self.bc.params[group, 1] = 0.0

    def hold(self, group: int, time: float) -> None:
        """The (ramped) group stops at ``time`` and stays at rest (a hold phase)."""
        self.bc.params[group, 2] = time

    def follow_table(self, group: int, column: int) -> None:
        """The group's speed interpolated in column ``column`` of the table (:meth:`set_table`)."""
        self.prescribe(group, integrate.TABLE, [column])

    def bar_input(self, group: int, impedance: float, column: int) -> None:
        """The group is the face of an elastic input bar of ``impedance`` (kg/s) whose incident
        force is column ``column`` of the table."""
        self.prescribe(group, integrate.BAR_INPUT, [impedance, column])

    def bar_output(self, group: int, impedance: float) -> None:
        """The group is the face of an elastic output bar of ``impedance`` (kg/s)."""
        self.prescribe(group, integrate.BAR_OUTPUT, [impedance])

    def dashpot(self, group: int, impedance: float, direction) -> None:
        """The group slides along ``direction`` at the speed its pair force along it over
        ``impedance`` (kg/s), held in the other directions (a roller support: a dashpot)."""
        self.prescribe(group, integrate.BAR_OUTPUT, [impedance], direction=direction)

    def set_table(self, table) -> None:
        """The table read by TABLE and BAR_INPUT groups (column 0: time, increasing)."""
        self.bc = self.bc._replace(table=np.ascontiguousarray(table, dtype=np.float64))

    def group_force(self, group: int) -> np.ndarray:
        """Sum of the pair forces on the elements of a prescribed group at the last step, N."""
        return self.bc.force[group]

    def group_speed(self, group: int) -> float:
        return float(self.bc.speed[group])

    def applied_forces_changed(self) -> None:
        """Call after writing ``state.elements.ext_force``."""
        self.law = self.law._replace(has_ext=bool(np.any(self.state.elements.ext_force != 0)))

    def set_damping(self, damping: float) -> None:
        """The local damping coefficient of the next kernel calls (between calls only; a
        programme that changes it re-applies it on resume, from its own checkpoint state)."""
        self.law = self.law._replace(damping=float(damping))

    def external_work(self) -> float:
        """Work of the prescribed groups and of the applied forces, J."""
        return float(self.acc[integrate.EXT_WORK]) + float(self.state.elements.ext_work.sum())

    # ---- stepping ---------------------------------------------------------------------------
    def kernel_args(self):
        """The grouped arguments of :func:`sdec_cli.kernels.integrate.advance`."""
        st = self.state
        e, lk, c = st.elements, st.links, st.contacts  # contacts change at rebuilds
        # the leaf ranges must cover these pairs exactly, or leaves could overlap (a race)
        if self.link_split[0][-1] != lk.m or self.contact_split[0][-1] != c.k:
            raise RuntimeError("leaf ranges out of date with the links or contacts")
        bodies = integrate.Bodies(e.pos, e.vel, e.force, e.radius, e.mass, e.damp_work,
                                  e.bc_id, e.ext_force, e.ext_work, c.ref_pos, e.leaf_force,
                                  e.angvel, e.torque, e.inertia, e.leaf_torque,
                                  e.spin_damp_work)
        links = integrate.LinkArrays(*(getattr(lk, f) for f in integrate.LinkArrays._fields))
        contacts = integrate.ContactArrays(c.i, c.j, c.fs, c.fn, c.slip_work, c.fvec, c.tvec)
        (lr, lp, le, lc), (cr, cp, ce, cc) = self.link_split, self.contact_split
        leaves = integrate.Leaves(lr, cr, lp, le, lc, cp, ce, cc)
        return bodies, links, contacts, leaves

    def _kernel(self, nsteps: int):
        b, lk, c, g = self.kernel_args()
        return integrate.advance(nsteps, self.dt, self.state.clock.step, b, lk, c, g, self.law,
                                 self.bc, self.acc, get_num_threads())

    def sample_kernel_shares(self, stepping_seconds: float) -> dict:
        """Shares of links, contacts and integration in the kernel's time, sampled on copies
        of the state (:mod:`sdec_cli.kernel_shares`)."""
        return kernel_shares.sample(self, stepping_seconds)

    def set_threads(self, k: int) -> None:
        """The thread count of the next kernel calls (the bits do not depend on it);
        ``self.threads`` keeps the count the run was given."""
        use_threads(k)

    def compile(self) -> None:
        """Compile (or load from the cache) the step kernel without making a step."""
        self._kernel(0)

    def advance(self, nsteps: int) -> None:
        """Make exactly ``nsteps`` steps (rebuilding contacts as needed)."""
        st = self.state
        left = int(nsteps)
        while left > 0:
            e = st.elements
            status, made, info = self._kernel(left)
            st.clock.step += made
            st.clock.time = st.clock.step * self.dt
            left -= made
            if status != integrate.NONFINITE:
                self.alone_steps += int(info)
            if status == integrate.NONFINITE:
                el = int(info)
                raise UnstableError(
                    f"non-finite velocity at step {st.clock.step}, time {st.clock.time:.6g} s, "
                    f"element {el} (radius {e.radius[el]:.3g} m); {self.likely_cause()}")
            if status == integrate.REBUILD:
                t0 = time.perf_counter()
                self.rebuild_contacts()
                self.rebuild_wall += time.perf_counter() - t0

    def likely_cause(self) -> str:
        """What most probably made a run blow up: the time step, or the load."""
        if self.dt > self.dt_crit:
            return (f"likely cause: the time step {self.dt:.3g} s is above the critical step "
                    f"{self.dt_crit:.3g} s")
        e = self.state.elements
        spec = e.group == SPECIMEN
        volume = float(np.sum(4.0 / 3.0 * np.pi * portable.cube(e.radius[spec]))) / self.phi_g
        rho = float(e.mass[spec].sum()) / volume if volume > 0 else math.nan
        wave = math.sqrt(self.report.voigt_young_modulus / rho) if rho > 0 else math.nan
        speed = float(np.max(np.abs(self.bc.speed))) if len(self.bc.speed) else 0.0
        if math.isfinite(wave) and speed > 0.01 * wave:
            return (f"likely cause: the load: a platen moves at {speed:.3g} m/s, "
                    f"{speed / wave:.1%} of the wave speed {wave:.4g} m/s (quasistatic loading "
                    "needs well under 1 %)")
        if self.law.has_ext:
            return ("likely cause: the applied forces (a pressure too large for the specimen, "
                    f"or the time step {self.dt:.3g} s, critical {self.dt_crit:.3g} s)")
        return (f"likely cause: the time step {self.dt:.3g} s (critical {self.dt_crit:.3g} s) "
                "or a stiffness too high for it")

    def rebuild_contacts(self) -> None:
        """New Verlet list of never-linked pairs within R_a + R_b + skin; shear history kept."""
        st = self.state
        e = st.elements
        old = st.contacts
        n = e.n
        if self._cell == 0.0:  # choosing the cell size costs more than the search
            self._cell = cell_size(e.pos, e.radius, 1.0, self.skin)
        i, j = find_pairs(e.pos, e.radius, 1.0, self.skin, self._cell)
        keep = (e.group[i] == SPECIMEN) | (e.group[j] == SPECIMEN)
        i, j = i[keep], j[keep]
        keys = i.astype(np.int64) * n + j
        if self._link_keys is None:
            lk = st.links
            self._link_keys = np.sort(lk.i.astype(np.int64) * n + lk.j)
        lk_keys = self._link_keys
        if len(lk_keys):
            pos_ = np.searchsorted(lk_keys, keys)
            linked = (pos_ < len(lk_keys)) & (lk_keys[np.minimum(pos_, len(lk_keys) - 1)] == keys)
            i, j, keys = i[~linked], j[~linked], keys[~linked]
        order, self.contact_split = partition.leaf_split(i, j, self.leaf, n)
        i, j, keys = i[order], j[order], keys[order]
        k = len(i)
        fs = np.zeros((k, 3))
        fvec = np.zeros((k, 3))
        tvec = np.zeros((k if self.law.rotations else 0, 3))
        fn = np.zeros(k)
        slip = np.zeros(k)
        retired = old.retired_slip + float(old.slip_work.sum())
        if old.k:
            old_keys = old.i.astype(np.int64) * n + old.j
            srt = np.argsort(old_keys, kind="stable")
            p = np.searchsorted(old_keys[srt], keys)
            pc = np.minimum(p, len(old_keys) - 1)
            hit = (p < len(old_keys)) & (old_keys[srt[pc]] == keys)
            src = srt[pc[hit]]
            fs[hit] = old.fs[src]
            fvec[hit] = old.fvec[src]
            if self.law.rotations:
                tvec[hit] = old.tvec[src]
            fn[hit] = old.fn[src]
            slip[hit] = old.slip_work[src]
            retired -= float(slip.sum())
        st.contacts = Contacts(i.astype(np.int32), j.astype(np.int32), fs, fn, slip, fvec,
                               e.pos.copy(), retired, tvec)
        self.rebuilds += 1


    # ---- checkpoints ------------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """Every array needed to continue the run exactly (for state.h5)."""
        st = self.state
        arrays = {}
        for prefix, obj in (("elements", st.elements), ("links", st.links),
                            ("contacts", st.contacts)):
            for name, value in vars(obj).items():
                if isinstance(value, np.ndarray):
                    arrays[f"{prefix}/{name}"] = value
        arrays["simulation/acc"] = self.acc
        for name in ("kind", "dirn", "params", "table", "force", "speed"):
            arrays[f"simulation/bc_{name}"] = getattr(self.bc, name)
        return arrays

    def state_attrs(self) -> dict:
        st = self.state
        return {"state_format": STATE_FORMAT, "step": st.clock.step, "time": st.clock.time,
                "dt": self.dt, "has_ext": int(self.law.has_ext),
                "retired_slip": st.contacts.retired_slip, "rebuilds": self.rebuilds}

    def restore(self, arrays: dict, attrs: dict, history_every: int | None = None) -> None:
        """Overwrite the state with a checkpoint of the same specimen (shapes and content are
        checked: :func:`sdec_cli.state.checkpoint_problem`, the masses of the build)."""
        st = self.state
        fmt = int(attrs.get("state_format", 1))
        if fmt != STATE_FORMAT:
            raise DeckError(Problem("state.h5", f"state format {fmt} (sdec "
                                    f"{attrs.get('sdec_version', '?')}); this sdec reads format "
                                    f"{STATE_FORMAT} only: finish the run with the sdec that "
                                    "started it, or start again with --force"))
        if abs(float(attrs["dt"]) - self.dt) > 1e-12 * self.dt:
            raise DeckError(Problem("state.h5", f"time step {attrs['dt']} differs from this "
                                    f"deck's {self.dt}: not the same run"))
        wrong = checkpoint_problem(arrays, attrs, self.dt, history_every)
        if wrong:
            raise DeckError(Problem("state.h5", f"{wrong}: not what a run writes; expected "
                                    "the checkpoint of this run: start again with --force"))
        fixed = {"elements/radius", "elements/group", "elements/pos0", "elements/mass",
                 "elements/kind", "elements/inertia", "links/i", "links/j", "links/d_eq", "links/area"}
        fixed |= {f"links/{p.name}" for p in LINK_PARAMETERS if p.checkpoint == "fixed"}
        for prefix, obj in (("elements", st.elements), ("links", st.links)):
            for name, value in vars(obj).items():
                if not isinstance(value, np.ndarray):
                    continue
                key = f"{prefix}/{name}"
                saved = arrays.get(key)
                if saved is None or saved.shape != value.shape:
                    raise DeckError(Problem("state.h5", f"{key} is missing or has another "
                                            "shape: the checkpoint is not of this deck"))
                if key in fixed and not np.array_equal(saved, value):
                    raise DeckError(Problem("state.h5", f"{key} differs from the specimen this "
                                            "deck builds (a packing or input file changed?)"))
                value[...] = saved
        c = {name: arrays[f"contacts/{name}"] for name in
             ("i", "j", "fs", "fn", "slip_work", "fvec", "ref_pos", "tvec")}
        rows = len(c["i"]) if self.law.rotations else 0
        if c["tvec"].shape != (rows, 3):
            raise DeckError(Problem("state.h5", "contacts/tvec has another shape: the "
                                    "checkpoint is not of this deck (material.rotations?)"))
        order, self.contact_split = partition.leaf_split(c["i"], c["j"], self.leaf,
                                                         st.elements.n)
        names = ("i", "j", "fs", "fn", "slip_work", "fvec") + (("tvec",) if rows else ())
        pair = {name: c[name][order] for name in names}
        st.contacts = Contacts(pair["i"].astype(np.int32), pair["j"].astype(np.int32),
                               pair["fs"], pair["fn"], pair["slip_work"], pair["fvec"],
                               c["ref_pos"], float(attrs["retired_slip"]),
                               pair.get("tvec", np.zeros((0, 3))))
        self.acc[...] = arrays["simulation/acc"]
        self.bc = self.bc._replace(
            elems=np.flatnonzero(st.elements.bc_id != 0).astype(np.int64),
            **{name: np.ascontiguousarray(arrays[f"simulation/bc_{name}"]) for name in
               ("kind", "dirn", "params", "table", "force", "speed")})
        self.law = self.law._replace(has_ext=bool(int(attrs["has_ext"])))
        st.clock.step = int(attrs["step"])
        st.clock.time = st.clock.step * self.dt
        self.rebuilds = int(attrs["rebuilds"])


def element_masses(radius, density: float, phi_g: float) -> np.ndarray:
    """m = rho_p 4/3 pi R^3 with rho_p = rho / phi_g: the specimen weighs rho V exactly."""
    return (density / phi_g) * 4.0 / 3.0 * np.pi * portable.cube(radius)


def build(deck, packing, specimen_volume: float, interior_mask=None) -> Simulation:
    """A ready-to-step Simulation from a validated deck and a packing."""
    pos = np.ascontiguousarray(packing.pos, dtype=np.float64)
    radius = np.ascontiguousarray(packing.radius, dtype=np.float64)
    group = np.ascontiguousarray(packing.group, dtype=np.int8)
    n = len(radius)
    spec = group == SPECIMEN
    n_spec = int(spec.sum())
    n_bottom = int(np.sum(group == BOTTOM))
    if not (np.all(spec[:n_spec]) and np.all(group[n_spec:n_spec + n_bottom] == BOTTOM)
            and np.all(group[n_spec + n_bottom:] == TOP)):
        raise DeckError(Problem("specimen.packing_file", "elements must be ordered specimen, "
                                "bottom platen, top platen"))
    phi_g = float(np.sum(4.0 / 3.0 * np.pi * portable.cube(radius[spec])) / specimen_volume)
    mass = element_masses(radius, deck.material.density, phi_g) * deck.run.mass_scaling
    elements = Elements(pos=pos.copy(), vel=np.zeros((n, 3)), force=np.zeros((n, 3)),
                        pos0=pos.copy(), radius=radius, mass=mass, group=group,
                        damp_work=np.zeros(n), bc_id=group.copy(), ext_force=np.zeros((n, 3)),
                        ext_work=np.zeros(n))
    links, law, report = build_links(pos, radius, group, deck.material, specimen_volume,
                                     interior_mask, seed=deck.run.seed)
    leaf = partition.element_leaves(pos, partition.link_weight(links.i, links.j, n))
    order, link_split = partition.leaf_split(links.i, links.j, leaf, n)
    for name, value in vars(links).items():
        if isinstance(value, np.ndarray) and len(value) == links.m:  # (moments: 0 if blocked)
            setattr(links, name, np.ascontiguousarray(value[order]))
    kn = law.kappa * links.area / links.d_eq
    spin = {}
    if law.rotations:  # I = 2/5 m R^2, and the step of the 6 degrees of freedom per element
        elements.free_rotations(mass)
        spin = dict(radius=radius, inertia=elements.inertia, beta_r=law.beta_r,
                    beta_t=law.beta_t)
    dt_crit, dt_bound = integrate.critical_timestep(pos, mass, group, links.i, links.j, kn,
                                                    law.xi * kn, law.alpha, **spin)
    if not math.isfinite(dt_crit):  # no links at all: bound by 12 contacts per element
        kn_c = law.kappa * law.efac * math.pi * radius / 2.0
        dt_crit = dt_bound = float(2.0 / np.sqrt(np.max(2.0 * 12.0 * kn_c / mass)))
    if deck.run.timestep > 0:
        if deck.run.timestep > dt_crit:
            raise DeckError(Problem("run.timestep", f"{deck.run.timestep:g} s is above the "
                                    f"critical time step {dt_crit:.4g} s of this specimen; use "
                                    f"at most {0.5 * dt_crit:.4g} s or set it to 0"))
        dt = deck.run.timestep
    else:
        dt = deck.run.timestep_safety * dt_crit
    state = State(elements, links, Contacts.empty(pos), law, Clock())
    r_mean = float(radius[spec].mean()) if n_spec else float(radius.mean())
    dynamic = not programme_class(deck.loading.programme).quasistatic
    skin = (DYNAMIC_VERLET_SKIN if dynamic else VERLET_SKIN) * r_mean
    kernel_law = integrate.Law(**asdict(law), damping=float(deck.damping), trigger=0.9 * skin,
                               has_ext=False, **shortcuts(links))
    sim = Simulation(state=state, law=kernel_law, dt=dt, dt_crit=dt_crit,
                     dt_crit_bound=dt_bound,
                     leaf=leaf, link_split=link_split,
                     n_spec=n_spec, n_bottom=n_bottom, phi_g=phi_g, skin=skin,
                     report=report)
    sim.set_groups(group)
    sim.threads = use_threads(deck.run.threads)
    sim.rebuild_contacts()
    sim.rebuilds = 0
    return sim
