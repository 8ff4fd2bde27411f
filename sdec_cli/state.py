"""The simulation state as struct-of-arrays: elements, cohesive links, contacts.  No physics.

Shapes are documented on each field: ``n`` elements, ``m`` links (fixed set made at t = 0;
a broken link stays in the set as a frictional contact of the same pair), ``k`` contacts
between pairs that were never linked (rebuilt with the Verlet list).  Element numbering:
specimen elements first (spatially sorted), then the bottom platen, then the top platen.
Every law parameter is declared once (:data:`LAW_PARAMETERS`: dtype, per link or uniform,
default, checkpoint); the link arrays, the kernel's tuples and the resume checks come from
there.  Element kinds and link laws are closed lists of codes (:data:`KINDS`, :data:`LAWS`).
Imports numpy only; :func:`checkpoint_problem` tells what in a checkpoint no run can have
written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, make_dataclass

import numpy as np

SPECIMEN, BOTTOM, TOP = 0, 1, 2
# element kinds (Elements.kind) and link laws (Links.law_id): closed lists, a code each; a new
# kind or law is a new entry here and its own kernel (the step dispatches on the code)
KINDS = ("concrete",)
CONCRETE = 0
LAWS = ("paper",   # the paper's cohesive law with softening, rupture and friction (laws.py)
        "tail")    # bilinear softening with a tail, damaged shear capacity (law_tail.py)
PAPER_LAW, TAIL_LAW = 0, 1


@dataclass
class Elements:
    pos: np.ndarray      # (n, 3) float64, m, at the current time
    vel: np.ndarray      # (n, 3) float64, m/s, over the last half step (leapfrog)
    force: np.ndarray    # (n, 3) float64, N, at the current positions (after the last step)
    pos0: np.ndarray     # (n, 3) float64, m, positions at t = 0
    radius: np.ndarray   # (n,) float64, m
    mass: np.ndarray     # (n,) float64, kg
    group: np.ndarray    # (n,) int8: SPECIMEN, BOTTOM, TOP
    damp_work: np.ndarray  # (n,) float64, J, energy dissipated by local damping per element
    bc_id: np.ndarray    # (n,) int8: 0 free, g > 0 moves with prescribed group g (platens)
    ext_force: np.ndarray  # (n, 3) float64, N, applied force on free elements (pressures)
    ext_work: np.ndarray   # (n,) float64, J, work done by ext_force
    # (n, 3) float64, N: the part of the pair forces of the last step that the element's leaf
    # added (the step kernel's accumulator; force = leaf_force + the cut pairs ending on it)
    leaf_force: np.ndarray = None
    kind: np.ndarray = None  # (n,) int8, a code of KINDS (CONCRETE)
    # free rotations (material.rotations = "free"; rows 0 when they are blocked): angular
    # velocity over the last half step (rad/s), torque of the pair forces and moments at the
    # current positions and the leaf's part of it (N m, as force / leaf_force), moment of
    # inertia 2/5 m R^2 (kg m^2), energy dissipated by the local damping of the rotations (J)
    angvel: np.ndarray = None     # (n, 3) or (0, 3)
    torque: np.ndarray = None     # (n, 3) or (0, 3)
    leaf_torque: np.ndarray = None  # (n, 3) or (0, 3)
    inertia: np.ndarray = None    # (n,) or (0,)
    spin_damp_work: np.ndarray = None  # (n,) or (0,)

    def __post_init__(self):
        if self.leaf_force is None:
            self.leaf_force = np.zeros_like(self.pos)
        if self.kind is None:
            self.kind = np.full(len(self.radius), CONCRETE, np.int8)
        for name in ("angvel", "torque", "leaf_torque"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((0, 3)))
        for name in ("inertia", "spin_damp_work"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(0))

    def free_rotations(self, mass_for_inertia: np.ndarray) -> None:
        """Give every element its rotational degrees of freedom (at rest): I = 2/5 m R^2."""
        n = self.n
        self.angvel = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.leaf_torque = np.zeros((n, 3))
        self.inertia = 0.4 * mass_for_inertia * self.radius * self.radius
        self.spin_damp_work = np.zeros(n)

    @property
    def n(self) -> int:
        return len(self.radius)


@dataclass(frozen=True)
class LawParameter:
    """One parameter of a link law, declared once; the link arrays, the kernel's tuples
    (``integrate.LinkArrays``, ``integrate.Law``) and the checkpoint come from these.

    ``per_link``: an array of the links (``Links.<name>``, (m,) of ``dtype``), else one value
    for every link (``State.law[name]``, a scalar of the kernel's ``Law``).  A per-link float
    parameter whose values are all equal also has its value in ``Law`` (read instead of the
    array: no load per link; ``Law.per_link`` False when every such parameter is uniform).
    ``default``: its value where the build gives none (None: the build must give it).
    ``checkpoint``: ``"fixed"``, written to state.h5 and, on resume, required equal to what
    the deck builds; ``"deck"``, not written: built again from the deck (whose digest the
    checkpoint carries)."""

    name: str
    dtype: type
    per_link: bool
    default: object
    checkpoint: str
    doc: str


LAW_PARAMETERS = (
    LawParameter("law_id", np.int8, True, PAPER_LAW, "fixed", "the link's law, a code of LAWS"),
    LawParameter("breakable", np.bool_, True, True, "fixed", "False for glued platen links"),
    LawParameter("tensile", np.float64, True, None, "fixed", "Pa, tensile strength T (eq. 9)"),
    LawParameter("cohesion", np.float64, True, None, "fixed", "Pa, cohesion c (eq. 13)"),
    LawParameter("beta", np.float64, True, None, "fixed", "softening factor (eq. 10)"),
    LawParameter("kappa", float, False, None, "deck", "Pa, K_n = kappa A / D_eq"),
    LawParameter("xi", float, False, None, "deck", "K_s / K_n"),
    LawParameter("tan_i", float, False, None, "deck", "tan(phi_i), internal friction"),
    LawParameter("tan_c", float, False, None, "deck", "tan(phi_c), contact friction"),
    LawParameter("alpha", float, False, 1.0, "deck", "unloading factor (Fig. 3)"),
    LawParameter("efac", float, False, 1.0, "deck", "interaction surface factor e (contacts)"),
    LawParameter("g_shear", float, False, 0.0, "deck",
                 "J/m^2, shear rupture after this sliding dissipation per surface; 0 never"),
    LawParameter("rotations", bool, False, False, "deck",
                 "True: free rotations with the moment transfer law (rotations.py)"),
    LawParameter("beta_r", float, False, 0.0, "deck",
                 "rolling stiffness K_r = beta_r K_s R_a R_b"),
    LawParameter("eta_r", float, False, 0.0, "deck", "rolling strength factor"),
    LawParameter("beta_t", float, False, 0.0, "deck",
                 "twisting stiffness K_t = beta_t K_s R_a R_b"),
    LawParameter("eta_t", float, False, 0.0, "deck", "twisting strength factor"),
    LawParameter("knee_stress", float, False, 1.0 / 3.0, "deck",
                 "tail law: force at the knee over T A"),
    LawParameter("knee_opening", float, False, 2.0 / 9.0, "deck",
                 "tail law: opening past the peak at the knee over the whole, beta x_p"),
    LawParameter("rate_law", bool, False, False, "deck",
                 "True: the strain-rate law raises the link strength (forces.rate_factor)"),
    LawParameter("rate_reference", float, False, 1.0, "deck",
                 "1/s, rate law: the strength rises above this filtered extension rate"),
    LawParameter("rate_exponent", float, False, 1.0 / 3.0, "deck",
                 "rate law: factor (rate / rate_reference)^rate_exponent"),
    LawParameter("rate_filter_time", float, False, 0.0, "deck",
                 "s, rate law: time constant of the first-order filter of the link's rate"),
    LawParameter("rate_energy_exponent", float, False, 1.0, "deck",
                 "rate law: the link's energy to rupture times DIF^this (2: a stronger link)"),
)

# version of the checkpoint layout (state.h5; a newly declared array is a new layout): 2 since
# the links are in partition order, 3 since boundary conditions are data, links carry their
# own strengths and the file carries its checksum and the digest of its deck, 4 since the
# pairs are in leaf order (partition.pair_order) and elements/leaf_force holds the leaf's part
# of the pair forces, 5 since elements carry a kind (elements/kind) and links a law id
# (links/law_id), 6 since elements may rotate (elements/angvel, torque, leaf_torque, inertia,
# spin_damp_work; links/mr, mt, roll_work, tvec; contacts/tvec: rows 0 with rotations blocked),
# 7 since links may carry a filtered strain rate and a strength factor (links/rate, dif: rows 0
# without the rate law)
STATE_FORMAT = 7

LINK_PARAMETERS = tuple(p for p in LAW_PARAMETERS if p.per_link)
UNIFORM_PARAMETERS = tuple(p for p in LAW_PARAMETERS if not p.per_link)
# per-link parameters that the kernel reads from Law when all links share the value
SHORTCUT_PARAMETERS = tuple(p for p in LINK_PARAMETERS if p.dtype is np.float64)


def link_parameter_arrays(m: int, **given) -> dict:
    """The per-link parameter arrays of m links: ``given`` ones (converted to their dtype),
    the others at their default."""
    out = {}
    for p in LINK_PARAMETERS:
        if p.name in given:
            value = given.pop(p.name)
        elif p.default is None:
            raise TypeError(f"link parameter {p.name} has no default: give it")
        else:
            value = p.default
        a = np.array(value, p.dtype)  # a copy: the links own their arrays
        out[p.name] = np.full(m, a, p.dtype) if a.ndim == 0 else a
        if out[p.name].shape != (m,):
            raise ValueError(f"link parameter {p.name}: shape {a.shape}, expected ({m},)")
    if given:
        raise TypeError(f"not link parameters: {sorted(given)}")
    return out


def uniform_parameters(**given) -> "UniformLaw":
    """The uniform law parameters (``State.law``): ``given`` ones, the others at their default."""
    out = {}
    for p in UNIFORM_PARAMETERS:
        value = given.pop(p.name, p.default)
        if value is None:
            raise TypeError(f"law parameter {p.name} has no default: give it")
        out[p.name] = p.dtype(value)
    if given:
        raise TypeError(f"not uniform law parameters: {sorted(given)}")
    return UniformLaw(**out)


def shortcuts(links) -> dict:
    """The kernel's ``Law`` fields that tell what all links share: ``per_link`` False and
    each per-link float parameter's value when every link has the same values (the paper's
    law), else True; ``paper_only``: every link is of the paper's law (PAPER_LAW) and no rate law
    (links.dif has no rows)."""
    arrays = [getattr(links, p.name) for p in SHORTCUT_PARAMETERS]
    same = all(len(a) == 0 or bool(np.all(a == a[0])) for a in arrays)
    out = {p.name: float(a[0]) if len(a) else 0.0 for p, a in zip(SHORTCUT_PARAMETERS, arrays)}
    out["per_link"] = not same
    # with the rate law every link goes through the scalar law-id switch (forces.law_leaves)
    out["paper_only"] = bool(np.all(links.law_id == PAPER_LAW)) and len(links.dif) == 0
    return out


# the uniform law parameters by name (UNIFORM_PARAMETERS), the deck's values: State.law
UniformLaw = make_dataclass("UniformLaw", [(p.name, p.dtype) for p in UNIFORM_PARAMETERS],
                            frozen=True)
UniformLaw.__module__ = __name__


class _Links:
    @property
    def m(self) -> int:
        return len(self.i)


# the link arrays: pair and history (each (m,) unless shown), then the per-link parameters
_LINK_STATE = (
    ("i", "(m,) int32, element a"),
    ("j", "(m,) int32, element b (i < j)"),
    ("d_eq", "(m,) float64, m, equilibrium distance = initial distance"),
    ("area", "(m,) float64, m^2, interaction surface e pi min(R)^2 (eq. 8)"),
    ("state", "(m,) int8: laws.INTACT, SOFTENING, BROKEN"),
    ("fs", "(m, 3) float64, N, shear force on b"),
    ("d_min", "(m,) float64, m, most compressed distance reached"),
    ("soft", "(m,) float64, m, largest extension on the softening branch (0: none)"),
    ("fn", "(m,) float64, N, normal force of the last step (compression > 0)"),
    ("slip_work", "(m,) float64, J, energy dissipated by sliding"),
    ("rupture_work", "(m,) float64, J, energy released at rupture"),
    ("fvec", "(m, 3) float64, N, force of a on b of the last step"),
    ("broken_step", "(m,) int64, step at which the link broke; -1 while cohesive"),
    ("rupture_mode", "(m,) int8: 0 cohesive, 1 tension, 2 shear (it was sliding on its "
                     "Mohr-Coulomb limit when it broke)"),
    # free rotations (0 rows when blocked): the moment of a on b, rolling part (tangent to n,
    # carried with the normal as fs is) and twisting part (along n), their plastic work, and
    # the torque of the pair on b (its force at the contact point and its moment)
    ("mr", "(m, 3) or (0, 3) float64, N m, rolling moment on b"),
    ("mt", "(m,) or (0,) float64, N m, twisting moment on b along n"),
    ("roll_work", "(m,) or (0,) float64, J, dissipated by rolling and twisting"),
    ("tvec", "(m, 3) or (0, 3) float64, N m, torque of the pair on b of the last step"),
    # the strain-rate law (0 rows without it): the link's filtered extension rate and the
    # factor of its strength, the largest the rate has given while the link was elastic
    ("rate", "(m,) or (0,) float64, 1/s, filtered extension rate of the link"),
    ("dif", "(m,) or (0,) float64, dynamic increase factor of the link strength (>= 1)"),
)
Links = make_dataclass(
    "Links", [(name, np.ndarray) for name, _ in _LINK_STATE]
    + [(p.name, np.ndarray) for p in LINK_PARAMETERS], bases=(_Links,))
Links.__module__ = __name__
Links.__doc__ = ("The cohesive links (m, fixed set made at t = 0): "
                 + "; ".join(f"{n}: {d}" for n, d in _LINK_STATE) + "; and per link "
                 + "; ".join(f"{p.name}: {p.doc}" for p in LINK_PARAMETERS) + ".")


@dataclass
class Contacts:
    """Pairs never linked, within the Verlet distance R_a + R_b + skin."""

    i: np.ndarray        # (k,) int32
    j: np.ndarray        # (k,) int32
    fs: np.ndarray       # (k, 3) float64, N, shear force on b
    fn: np.ndarray       # (k,) float64, N
    slip_work: np.ndarray  # (k,) float64, J
    fvec: np.ndarray     # (k, 3) float64, N, force of a on b of the last step
    ref_pos: np.ndarray  # (n, 3) float64, m, positions when the list was built
    retired_slip: float = 0.0  # J, slip energy of contacts dropped at earlier rebuilds
    tvec: np.ndarray = None  # (k, 3) or (0, 3) float64, N m, torque on b (free rotations)

    def __post_init__(self):
        if self.tvec is None:
            self.tvec = np.zeros((0, 3))

    @property
    def k(self) -> int:
        return len(self.i)

    @staticmethod
    def empty(pos: np.ndarray) -> "Contacts":
        z = np.zeros(0)
        return Contacts(np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros((0, 3)), z.copy(),
                        z.copy(), np.zeros((0, 3)), pos.copy())


@dataclass
class Clock:
    step: int = 0
    time: float = 0.0


@dataclass
class State:
    elements: Elements
    links: Links
    contacts: Contacts
    law: UniformLaw  # the uniform law parameters (UNIFORM_PARAMETERS), from the deck
    clock: Clock = field(default_factory=Clock)


# checkpoint content (state.h5): what a checksum cannot tell -------------------------------

# values 0 .. k-1 (laws.INTACT..BROKEN; rupture modes; KINDS; LAWS)
_CODES = {"links/state": 3, "links/rupture_mode": 3, "elements/kind": len(KINDS),
          "links/law_id": len(LAWS)}
_MAY_BE_INFINITE = {"simulation/bc_params"}  # a ramp's end time is inf (never NaN)


def _first_bad(a: np.ndarray, ok: np.ndarray) -> str:
    """' (value v at index k)' of the first entry of ``a`` where ``ok`` is False."""
    k = int(np.argmin(ok.reshape(-1)))
    v = a.reshape(-1)[k]
    return f" ({float(v):.3g} at index {k})"


def checkpoint_problem(arrays: dict, attrs: dict, dt: float,
                       history_every: int | None = None) -> str:
    """The first thing in a checkpoint that no run can have written ("" if none): numbers
    not finite, masses or radii not > 0, a step below 0, a clock that is not step x dt,
    history rows that the steps cannot have made, pairs of elements that do not exist, state
    codes out of their range, links broken after the current step.  The checksum only tells
    that the file is the one its writer made; this tells that the writer was a run."""
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        if a.dtype.kind == "f":
            ok = ~np.isnan(a) if name in _MAY_BE_INFINITE else np.isfinite(a)
            if not ok.all():
                return f"{name} holds a non-finite number{_first_bad(a, ok)}"
    for name in ("elements/mass", "elements/radius"):
        a = arrays.get(name)
        if a is not None and not (a > 0).all():
            return f"{name} must be > 0 everywhere, got{_first_bad(a, a > 0)}"
    try:
        step = int(attrs["step"])
        time = float(attrs["time"])
        rows = int(attrs["history_rows"])
    except (KeyError, TypeError, ValueError) as exc:
        return f"the clock attributes are missing or not numbers ({exc})"
    if step < 0:
        return f"step {step} is negative; expected a step >= 0"
    if not abs(time - step * dt) <= 1e-9 * max(abs(time), dt):
        return (f"time {time:.6g} s is not step x time step = {step} x {dt:.6g} s = "
                f"{step * dt:.6g} s")
    low = 1 + step // history_every if history_every else 1
    if not low <= rows <= step + 1:
        return (f"history_rows {rows} cannot be made in {step} steps; expected {low} to "
                f"{step + 1}")
    for name in ("retired_slip", "stepping_wall_time_s", "rebuilds"):
        v = attrs.get(name, 0)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            return f"attribute {name} = {v!r}; expected a finite number >= 0"
    n = len(arrays.get("elements/radius", ()))
    for kind in ("links", "contacts"):
        i, j = arrays.get(f"{kind}/i"), arrays.get(f"{kind}/j")
        if i is None or j is None or i.shape != j.shape:
            continue
        ok = (i >= 0) & (j < n) & ((i < j) if kind == "links" else (i != j)) & (j >= 0) & (i < n)
        if not ok.all():
            k = int(np.argmin(ok))
            return (f"{kind} pair {k} joins elements {int(i[k])} and {int(j[k])}; expected "
                    f"two elements of the {n}" + (", i < j" if kind == "links" else ""))
    for name, k in _CODES.items():
        a = arrays.get(name)
        if a is not None and not ((a >= 0) & (a < k)).all():
            return f"{name} holds codes outside 0..{k - 1}{_first_bad(a, (a >= 0) & (a < k))}"
    broken = arrays.get("links/broken_step")
    if broken is not None:
        ok = (broken >= -1) & (broken <= step)
        if not ok.all():
            return f"links/broken_step holds a step outside -1..{step}{_first_bad(broken, ok)}"
    groups = arrays.get("simulation/bc_kind")
    bc = arrays.get("elements/bc_id")
    if groups is not None and bc is not None and not ((bc >= 0) & (bc < len(groups))).all():
        return (f"elements/bc_id names groups outside 0..{len(groups) - 1}"
                f"{_first_bad(bc, (bc >= 0) & (bc < len(groups)))}")
    return ""
