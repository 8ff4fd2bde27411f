"""The simulation state as struct-of-arrays: elements, cohesive links, contacts.  No physics.

Shapes are documented on each field: ``n`` elements, ``m`` links (fixed set made at t = 0;
a broken link stays in the set as a frictional contact of the same pair), ``k`` contacts
between pairs that were never linked (rebuilt with the Verlet list).  Element numbering:
specimen elements first (spatially sorted), then the bottom platen, then the top platen.
Imports numpy only; :func:`checkpoint_problem` tells what in a checkpoint no run can have
written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SPECIMEN, BOTTOM, TOP = 0, 1, 2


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

    def __post_init__(self):
        if self.leaf_force is None:
            self.leaf_force = np.zeros_like(self.pos)

    @property
    def n(self) -> int:
        return len(self.radius)


@dataclass
class Links:
    i: np.ndarray        # (m,) int32, element a
    j: np.ndarray        # (m,) int32, element b (i < j)
    d_eq: np.ndarray     # (m,) float64, m, equilibrium distance = initial distance
    area: np.ndarray     # (m,) float64, m^2, interaction surface e pi min(R)^2 (eq. 8)
    state: np.ndarray    # (m,) int8: laws.INTACT, SOFTENING, BROKEN
    fs: np.ndarray       # (m, 3) float64, N, shear force on b
    d_min: np.ndarray    # (m,) float64, m, most compressed distance reached
    soft: np.ndarray     # (m,) float64, m, largest extension on the softening branch (0: none)
    fn: np.ndarray       # (m,) float64, N, normal force of the last step (compression > 0)
    slip_work: np.ndarray   # (m,) float64, J, energy dissipated by sliding
    rupture_work: np.ndarray  # (m,) float64, J, energy released at rupture
    fvec: np.ndarray     # (m, 3) float64, N, force of a on b of the last step
    breakable: np.ndarray  # (m,) bool: False for glued platen links
    tensile: np.ndarray  # (m,) float64, Pa, tensile strength T of this link (eq. 9)
    cohesion: np.ndarray  # (m,) float64, Pa, cohesion c of this link (eq. 13)
    beta: np.ndarray     # (m,) float64, softening factor of this link (eq. 10)
    broken_step: np.ndarray  # (m,) int64, step at which the link broke; -1 while cohesive
    rupture_mode: np.ndarray  # (m,) int8: 0 cohesive, 1 tension, 2 shear (it was sliding on
    #                           its Mohr-Coulomb limit when it broke)

    @property
    def m(self) -> int:
        return len(self.i)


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
class LawParams:
    """Global parameters of the interaction law (per-link T, c and beta are in Links; the
    values here are the deck's means)."""

    xi: float            # K_s / K_n
    kappa: float         # K_n = kappa A / D_eq, Pa
    tensile_strength: float  # T, Pa
    cohesion: float      # c, Pa
    tan_internal: float  # tan(phi_i)
    tan_contact: float   # tan(phi_c)
    beta: float
    alpha: float
    energy_factor: float = 1.0


@dataclass
class State:
    elements: Elements
    links: Links
    contacts: Contacts
    law: LawParams
    clock: Clock = field(default_factory=Clock)


# checkpoint content (state.h5): what a checksum cannot tell -------------------------------

_CODES = {"links/state": 3, "links/rupture_mode": 3}  # values 0 .. k-1 (laws.INTACT..BROKEN)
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
