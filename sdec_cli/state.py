"""The simulation state as struct-of-arrays: elements, cohesive links, contacts.  No physics.

Shapes are documented on each field: ``n`` elements, ``m`` links (fixed set made at t = 0;
a broken link stays in the set as a frictional contact of the same pair), ``k`` contacts
between pairs that were never linked (rebuilt with the Verlet list).  Element numbering:
specimen elements first (spatially sorted), then the bottom platen, then the top platen.
Imports numpy only.
"""

from __future__ import annotations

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
