"""Three-point bending of a notched beam (RILEM TC 50-FMC work of fracture; docs/bending.md).

The specimen: the deck's box read as a beam, length L along x (``specimen.width``), width b
along y (``specimen.depth``), depth d along z (``specimen.height``), packed and cached as for
any programme; :func:`prepare_packing` then removes the elements whose centres lie in the
notch (``|x| < w_n / 2``, ``z < a_0``, a_0 = ``notch_to_depth`` d) and puts in place of the
packing's platens two supports (the bottom group, at x = -S/2 and +S/2) and a loading nose
(the top group, at x = 0): each a strip of spheres of the specimen's mean radius spanning the
width b and ``STRIP_HALF_WIDTH`` mean radii along x, set tangent to the beam (the highest
position under it, the lowest above it, without overlap).  No link is made to them
(``material.platen_links = "none"``): they bear on the beam by frictional contact only.

Loading: the supports fixed along y and z and rollers along x (each slides as a dashpot,
``v_x = F_x / Z``: :func:`roller_impedance`); the nose coming down at ``strain_rate x d``
after the ``ramp_time`` ramp (``control = "platen"``: deflection control), or at the speed the
servo (:class:`~sdec_cli.programmes.servo.CmodServo`) sets so that the crack-mouth opening grows at ``control_rate x d`` (``control =
"cmod"``; the feed-forward through the CMOD / nose displacement ratio, the handbook's until
the run's own secant can be measured, plus the error over ``control_time``, by default half
the first flexural period: :meth:`Bending.servo_time`).  Measured: the
load P (the nose force), the load-point deflection (nose minus supports), the mid-span
deflection of the beam itself (a yoke: elements near mid-span at mid-ligament minus those
above the supports at mid-depth), the CMOD (mean x-displacement of the elements right of the
notch minus that of those left of it, centres within ``MOUTH_WINDOW`` mean radii of the
bottom face and of the notch edges), the share of the bending moment the links' axial forces
carry across the quarter-span sections.  Stops: the load below
``stop_post_peak`` of the peak after the peak, the deflection (platen) or the CMOD (cmod)
reaching ``stop_strain x d``, or the step limit.

The handbook values (Tada, Paris & Irwin, *The Stress Analysis of Cracks Handbook*, three-point
bend specimen, S/d = 4; K_I as Srawley 1976, ASTM E399) are module functions, plane stress
(E' = E).

On the programme contract (:mod:`sdec_cli.programmes.base`): the deck side (keys, checks,
estimate, specimen, result line, figures) is class-level on :class:`Bending`; the rollers
are the Simulation's named motion ``dashpot``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sdec_cli import portable
from sdec_cli.errors import Problem, g3
from sdec_cli.programmes import measures, servo
from sdec_cli.programmes.base import Key
from sdec_cli.programmes.platen import PLATEN_KEYS, PlatenProgramme
from sdec_cli.state import BOTTOM, SPECIMEN, TOP

STRIP_HALF_WIDTH = 2.0   # supports and nose span |x - x_0| <= this many mean radii
RIGHT_SUPPORT = 3        # the boundary group of the right support (the left one: BOTTOM)
# rollers, as in a laboratory: each support slides along x as a dashpot, v_x = F_x / Z; Z
# relaxes the contacts of ROLLER_CONTACTS elements in ROLLER_STEPS time steps (stable, and the
# horizontal force stays a few N at the loading speeds)
ROLLER_CONTACTS = 8
ROLLER_STEPS = 20
MOUTH_WINDOW = 3.0       # CMOD: elements within this many mean radii of the mouth
YOKE = 1 / 8             # yoke deflection: elements within d/8 of its points
BAND = 1 / 4             # crack path: broken links within d/4 of the mid-span plane
FIT_RANGE = (0.10, 0.40)  # elastic compliances over this share of P_max on the rising branch
# ... on the rows past the start-up whose supports and nose carry the same load within this
# share (a vibrating beam's load is not its elastic response: the start-up of a free-rotation
# run under CMOD control gave compliances 1.33 and 1.29 times the handbook's, the quasistatic
# rows of the same beam under deflection control 1.17 and 1.14)
FIT_IMBALANCE = 0.1
# the servo's time constant by default: half the beam's first flexural period (the CMOD
# answers the nose no faster; four wave transits over d, as in tension, with a fast rate,
# drove the nose into the beam while the CMOD lagged)
SERVO_PERIODS = 0.5
RATIO_RANGE = (1e-3, 10.0)  # the secant CMOD / nose ratio within these times the handbook's
# the secant is the run's own after this many servo time constants (the beam's response
# time): before, the nose indents while the beam has not yet bent, the secant is near 0, and
# on free rotations the nose was driven at its speed limit into the beam (a load spike of
# its own at step 200, then vibration)
SECANT_FROM = 1.0
NOTCH_MARGIN = 1.05       # derived notch width: this times the longest link, 2 gamma R_max
SPAN_PER_DEPTH = 4.0      # derived span: four depths (the handbook's S/d)
HANDBOOK_SPAN = 4.0       # the handbook formulas are those of S/d = 4
HANDBOOK_TOLERANCE = 0.02  # compared with the run when S/d is within 2 % of it
SHEAR_FACTOR = 5.0 / 6.0  # Timoshenko's shear coefficient of a rectangle
FIRST_CRACKS = 10         # where the crack starts: the first broken links
SIMPSON = 200             # intervals of the notch-compliance integral
# the start-up: the nose's first contact makes a load peak of its own, the beam's inertia,
# before the beam bends (on free rotations it stopped the run at 1000 steps as the "peak");
# a row counts as the peak only after half the beam's first flexural period (the time it
# takes to answer the nose) and once the supports bear at least this share of the nose's
# load (force_imbalance at most 1 - it)
STARTUP_SUPPORT_SHARE = 0.5

SPAN = Key(float, 0.0, "beam: distance S between the two supports along x, centred; 0 is four "
           "beam depths (4 x specimen.height)", "m", ge=0, le=10)
NOTCH_TO_DEPTH = Key(float, 0.5, "beam: notch depth a_0 over the beam depth d "
                     "(specimen.height), cut up from the bottom face at mid-span; 0 no notch",
                     ge=0, le=0.8)
NOTCH_WIDTH = Key(float, 0.0, "beam: notch width w_n along x (the elements whose centres lie "
                  "in it are removed); 0 is the narrowest no link crosses, 1.05 x 2 x "
                  "interaction_range x radius_max", "m", ge=0, le=10)
KEYS = {**{k: v for k, v in PLATEN_KEYS.items() if k != "hold_time"},
        **{k: servo.SERVO_KEYS[k] for k in ("control", "control_rate", "control_every",
                                           "control_time")},
        "span": SPAN, "notch_to_depth": NOTCH_TO_DEPTH, "notch_width": NOTCH_WIDTH}

COLUMNS = ("time_s", "step", "deflection_m", "yoke_deflection_m", "cmod_m", "load_N",
           "nominal_stress_Pa", "nose_velocity_m_per_s", "force_supports_N", "force_nose_N",
           "force_imbalance", "support_slide_m", "support_force_x_N", "section_moment_share",
           "kinetic_J", "elastic_J", "external_work_J", "damping_J", "slip_J", "softening_J",
           "rupture_J", "compaction_J", "energy_error", "kinetic_to_elastic",
           "links_intact", "links_softening", "links_broken", "contacts_touching")


@dataclasses.dataclass(frozen=True)
class Beam:
    length: float   # L along x, m
    width: float    # b along y, m
    depth: float    # d along z, m
    span: float     # S, m
    notch: float    # a_0, m
    notch_width: float  # w_n, m

    @property
    def ligament(self) -> float:
        return self.depth - self.notch

    @property
    def alpha(self) -> float:
        return self.notch / self.depth


def beam(deck) -> Beam:
    """The beam of a deck (derived span and notch width filled in)."""
    s, ld = deck.specimen, deck.loading
    d = float(s.height)
    wn = ld.notch_width or (NOTCH_MARGIN * 2.0 * deck.material.interaction_range
                            * float(s.radius_max))
    return Beam(length=float(s.width or 0.0), width=float(s.depth or 0.0), depth=d,
                span=ld.span or SPAN_PER_DEPTH * d, notch=ld.notch_to_depth * d,
                notch_width=wn if ld.notch_to_depth > 0 else 0.0)


def problems(deck) -> list[Problem]:
    """The beam's keys against each other and the specimen (before anything is built)."""
    s, ld, m = deck.specimen, deck.loading, deck.material
    if s.shape != "box":
        return [Problem("specimen.shape", f"the bending test loads a beam, got {s.shape!r}; "
                        "expected \"box\" (width: the length L along x, depth: the width b "
                        "along y, height: the depth d along z)")]
    out = []
    g = beam(deck)
    if m.platen_links != "none":
        out.append(Problem("material.platen_links", f"\"{m.platen_links}\": the supports and "
                           "the nose bear on the beam by contact only; expected \"none\""))
    room = g.length - 4.0 * float(s.radius_max)  # a support strip and its element beyond it
    if g.span > room:
        what = "" if ld.span else " (loading.span = 0: 4 x specimen.height)"
        out.append(Problem("loading.span", f"{g3(g.span)} m{what} does not fit on the beam "
                           f"(specimen.width = {g3(g.length)} m, less two largest elements "
                           f"at the ends); expected at most {g3(room)} m"))
    if g.span < 2.0 * g.depth:
        out.append(Problem("loading.span", f"{g3(g.span)} m is shorter than two beam depths "
                           f"(2 x {g3(g.depth)} m): not a beam; expected at least "
                           f"{g3(2.0 * g.depth)} m"))
    if g.notch > 0:
        least = 2.0 * m.interaction_range * float(s.radius_max)
        if ld.notch_width and ld.notch_width <= least:
            out.append(Problem("loading.notch_width", f"{g3(ld.notch_width)} m is narrower "
                               f"than the longest link (2 x interaction_range x radius_max = "
                               f"{g3(least)} m): links would cross the notch; expected more "
                               f"than {g3(least)} m, or 0 (derived)"))
        if g.notch_width > 0.25 * g.span:
            out.append(Problem("loading.notch_width", f"{g3(g.notch_width)} m is over a "
                               f"quarter of the span ({g3(g.span)} m); expected at most "
                               f"{g3(0.25 * g.span)} m"))
        if g.ligament < 4.0 * float(s.radius_max):
            out.append(Problem("loading.notch_to_depth", f"{g3(ld.notch_to_depth)} leaves a "
                               f"ligament of {g3(g.ligament)} m, under two largest elements "
                               f"({g3(4.0 * float(s.radius_max))} m); expected a shallower "
                               "notch"))
    return out


def _tangent(elem_pos, elem_r, strip_xy, rp: float, below: bool) -> float:
    """z of a rigid strip of spheres (radius rp, centres strip_xy) set tangent to the elements
    from below (the highest z without overlap) or above (the lowest)."""
    dx = strip_xy[:, 0][:, None] - elem_pos[:, 0][None, :]
    dy = strip_xy[:, 1][:, None] - elem_pos[:, 1][None, :]
    reach = rp + elem_r[None, :]
    h2 = dx * dx + dy * dy
    under = h2 < reach * reach
    if not under.any():
        return (float(elem_pos[:, 2].min() - elem_r.max() - rp) if below else
                float(elem_pos[:, 2].max() + elem_r.max() + rp))
    dz = np.sqrt(np.where(under, reach * reach - h2, 0.0))
    z = elem_pos[:, 2][None, :]
    if below:
        return float(np.min(np.where(under, z - dz, np.inf)))
    return float(np.max(np.where(under, z + dz, -np.inf)))


def prepare_packing(deck, packing):
    """The notched beam on its supports under the nose (see the module docstring).  The kept
    specimen elements stay where they were and in their order; the supports (bottom group)
    and the nose (top group) follow."""
    from sdec_cli.specimen.lattice import platen_strip

    g = beam(deck)
    spec = packing.group == SPECIMEN
    p, r = packing.pos[spec], packing.radius[spec]
    notch = (np.abs(p[:, 0]) < 0.5 * g.notch_width) & (p[:, 2] < g.notch)
    p, r = p[~notch], r[~notch]
    rp = float(r.mean())
    half = STRIP_HALF_WIDTH * rp
    strip = platen_strip(half, 0.5 * g.width, rp)
    near = 2.0 * (half + float(r.max()) + rp)
    parts, groups = [], []
    for x0, grp, below in ((-0.5 * g.span, BOTTOM, True), (0.5 * g.span, BOTTOM, True),
                           (0.0, TOP, False)):
        xy = strip + np.array([x0, 0.0])
        local = np.abs(p[:, 0] - x0) < near
        z = _tangent(p[local], r[local], xy, rp, below)
        parts.append(np.column_stack([xy, np.full(len(xy), z)]))
        groups.append(np.full(len(xy), grp, np.int8))
    extra = np.concatenate(parts)
    group = np.concatenate([np.full(len(r), SPECIMEN, np.int8)] + groups)
    return dataclasses.replace(
        packing, pos=np.ascontiguousarray(np.concatenate([p, extra])),
        radius=np.concatenate([r, np.full(len(extra), rp)]), group=group,
        quality=dict(packing.quality, platen_elements=int(len(extra)),
                     notch_elements_removed=int(notch.sum())))


# ---- handbook formulas (plane stress, E' = E) -----------------------------------------------
def srawley_f(alpha: float) -> float:
    """F(a/d) of K_I = sigma sqrt(pi a) F, sigma = 1.5 P S / (b d^2), S/d = 4 (Srawley 1976,
    ASTM E399; Tada, Paris & Irwin)."""
    a = alpha
    one = 1.0 - a
    return ((1.99 - a * one * (2.15 - 3.93 * a + 2.7 * a * a))
            / (math.sqrt(math.pi) * (1.0 + 2.0 * a) * one * math.sqrt(one)))


def tpi_v1(alpha: float) -> float:
    """V_1(a/d) of the crack-mouth opening CMOD = 4 sigma a V_1 / E', S/d = 4 (Tada, Paris &
    Irwin; 1 % for any a/d)."""
    a = alpha
    one = 1.0 - a
    return 0.76 - 2.28 * a + 3.87 * a * a - 2.04 * a * a * a + 0.66 / (one * one)


def cmod_compliance(g: Beam, young: float) -> float:
    """Elastic CMOD per unit load, m/N: 4 (1.5 S / (b d^2)) a_0 V_1(a_0/d) / E."""
    return 6.0 * g.span * g.notch * tpi_v1(g.alpha) / (young * g.width * g.depth * g.depth)


def timoshenko_compliance(g: Beam, young: float, poisson: float) -> float:
    """Mid-span deflection per unit load of the unnotched beam, m/N: bending S^3 / (48 E I)
    plus shear S / (4 kappa G b d), I = b d^3 / 12, kappa = 5/6, G = E / (2 (1 + nu))."""
    inertia = g.width * g.depth * g.depth * g.depth / 12.0
    shear = young / (2.0 * (1.0 + poisson))
    return (g.span * g.span * g.span / (48.0 * young * inertia)
            + g.span / (4.0 * SHEAR_FACTOR * shear * g.width * g.depth))


def notch_compliance(g: Beam, young: float) -> float:
    """The load-point deflection per unit load the notch adds, m/N: dC/da = 2 b K^2 / (E P^2)
    integrated over the notch, (9 pi S^2 / (2 E b d^2)) int_0^alpha x F(x)^2 dx (Simpson)."""
    if g.alpha <= 0:
        return 0.0
    n = SIMPSON
    h = g.alpha / n
    total = 0.0
    for k in range(n + 1):
        x = k * h
        f = srawley_f(x)
        w = 1.0 if k in (0, n) else (4.0 if k % 2 else 2.0)
        total += w * x * f * f
    integral = total * h / 3.0
    return 4.5 * math.pi * g.span * g.span * integral / (young * g.width * g.depth * g.depth)


def lefm_shape(alpha: float) -> float:
    """g(a/d) of the energy release rate G = sigma_N^2 d g / E' (K_I = sigma_N sqrt(d)
    sqrt(g)), g = pi alpha F(alpha)^2, sigma_N = 1.5 P S / (b d^2), S/d = 4."""
    f = srawley_f(alpha)
    return math.pi * alpha * f * f


def size_effect_fracture_energy(fit: dict, alpha: float, young: float) -> float:
    """The G_f that a fit of Bazant's law (:func:`measures.size_effect_fit`) implies, J/m^2:
    its large-size asymptote is LEFM, sigma_N = sqrt(E G_f / (g d)), so G_f = g(alpha) /
    (E C) with C the slope of 1 / sigma_N^2 against d."""
    return lefm_shape(alpha) / (young * fit["slope_per_Pa2_m"])


def flexural_period(g: Beam, young: float, density: float) -> float:
    """The first flexural period of the simply supported beam (Euler-Bernoulli), s:
    2 pi / omega_1, omega_1 = (pi / S)^2 sqrt(E I / (rho b d)) = (pi / S)^2 d sqrt(E / rho) /
    sqrt(12)."""
    k = math.pi / g.span
    omega = k * k * g.depth * math.sqrt(young / density) / math.sqrt(12.0)
    return 2.0 * math.pi / omega


def nominal_strength(load: float, g: Beam, ligament: bool = False) -> float:
    """1.5 P S / (b d^2), or on the ligament 1.5 P S / (b (d - a_0)^2), Pa."""
    h = g.ligament if ligament else g.depth
    return 1.5 * load * g.span / (g.width * h * h)


def past_startup(row: dict, settle: float) -> bool:
    """Whether a history row is past the start-up: at least ``settle`` seconds in (half the
    first flexural period: :meth:`Bending.settle_time`), and the supports bear at least
    STARTUP_SUPPORT_SHARE of the nose's load (the beam bends; before, the nose's load is the
    beam's inertia)."""
    return (row["time_s"] >= settle
            and row["force_imbalance"] <= 1.0 - STARTUP_SUPPORT_SHARE)


def peak_index(rows: list[dict], settle: float) -> int:
    """The row of the peak load past the start-up (:func:`past_startup`); of all rows when
    none is past it."""
    load = [r["load_N"] for r in rows]
    past = [k for k, r in enumerate(rows) if past_startup(r, settle)]
    return max(past or range(len(rows)), key=load.__getitem__)


def fit_rows(rows: list[dict], ipk: int, settle: float) -> np.ndarray:
    """The rows of the elastic fit: on the rising branch up to the peak ``ipk``, past the
    start-up, quasistatic (force_imbalance at most FIT_IMBALANCE) and with the load within
    FIT_RANGE of the peak's."""
    p_max = rows[ipk]["load_N"]
    lo, hi = FIT_RANGE[0] * p_max, FIT_RANGE[1] * p_max
    return np.array([k for k in range(ipk + 1)
                     if lo <= rows[k]["load_N"] <= hi and past_startup(rows[k], settle)
                     and rows[k]["force_imbalance"] <= FIT_IMBALANCE], dtype=np.int64)


def work_of_fracture(load, deflection) -> float:
    """Area under the load-deflection curve (trapezoids), J."""
    return measures.trapezoid(deflection, load)


def mouth_windows(pos0, radius, g: Beam) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) indices of the elements either side of the notch mouth: centres within
    MOUTH_WINDOW mean radii of the bottom face and of the notch edge."""
    r_mean = float(radius.mean())
    x, z = pos0[:, 0], pos0[:, 2]
    edge = 0.5 * g.notch_width
    low = z < MOUTH_WINDOW * r_mean
    band = np.abs(x) < edge + MOUTH_WINDOW * r_mean
    return np.flatnonzero(low & band & (x < 0)), np.flatnonzero(low & band & (x > 0))


def cmod_of(pos, pos0, left, right) -> float:
    """Mean x-displacement of ``right`` minus that of ``left``, m (opening > 0)."""
    if not (len(left) and len(right)):
        return 0.0
    ux_r = pos[right, 0] - pos0[right, 0]
    ux_l = pos[left, 0] - pos0[left, 0]
    return float(ux_r.mean() - ux_l.mean())


def section_links(pos0, links, x_plane: float) -> tuple[np.ndarray, np.ndarray]:
    """(links crossing the plane x = x_plane, +1 where i is left of it, -1 where j is)."""
    xi, xj = pos0[links.i, 0], pos0[links.j, 0]
    idx = np.flatnonzero((xi < x_plane) != (xj < x_plane))
    return idx, np.where(xi[idx] < x_plane, 1.0, -1.0)


def section_moment(pos0, links, section, z_centre: float) -> float:
    """Bending moment the links' axial forces carry across a section (sagging > 0), N m:
    sum F_x (z - z_c) of the forces on the part right of the plane from the part left of it
    (``fvec``: the force of i on j)."""
    idx, sign = section
    if not len(idx):
        return 0.0
    fx = links.fvec[idx, 0] * sign
    z = 0.5 * (pos0[links.i[idx], 2] + pos0[links.j[idx], 2])
    return float(np.sum(fx * (z - z_centre)))


def roller_impedance(sim) -> float:
    """Z of the roller supports, N s/m: ROLLER_CONTACTS contact stiffnesses of the mean
    element (kappa e pi r / 2) relaxed in ROLLER_STEPS time steps."""
    e = sim.state.elements
    r = float(e.radius[:sim.n_spec].mean())
    kn = sim.law.kappa * sim.law.efac * math.pi * r / 2.0
    return ROLLER_CONTACTS * kn * ROLLER_STEPS * sim.dt


class Bending(PlatenProgramme):
    name = "bending"
    keys = KEYS
    controls = ("platen", "cmod")
    columns = COLUMNS
    load_axis = (1.0, 0.0, 0.0)  # the flexural crack opens along x
    figures = ("energy", "load_cmod", "load_deflection")
    figure_columns = {"load_cmod": ("load_N", "cmod_m"),
                      "load_deflection": ("load_N", "deflection_m")}
    rules_doc = (
        "- Bending: `specimen.shape = \"box\"` (width: the beam length along x, depth: its "
        "width, height: its depth d), `material.platen_links = \"none\"` (the supports and "
        "the nose by contact only); `loading.span` (0: 4 d) between 2 d and the length less "
        "two largest elements; `loading.notch_width` (0: derived) wider than the longest link "
        "`2 x interaction_range x radius_max` and at most a quarter of the span; the "
        "ligament `d - a_0` at least two largest elements; `loading.control` `\"platen\"` "
        "(deflection) or `\"cmod\"`, whose derived time constant is half the beam's first "
        "flexural period (of the scaled masses).",)

    # ---- deck side ----------------------------------------------------------------------------
    @classmethod
    def physics(cls, deck) -> list[Problem]:
        return problems(deck) + super().physics(deck)

    @classmethod
    def needs(cls, deck) -> dict[str, tuple[bool, str]]:
        return {**super().needs(deck),
                "notch_width": (deck.loading.notch_to_depth > 0, "loading.notch_to_depth > 0")}

    @classmethod
    def settle_time(cls, deck) -> float:
        """Half the beam's first flexural period (of the scaled masses), s: how long it takes
        to answer the nose."""
        m = deck.material
        return SERVO_PERIODS * flexural_period(beam(deck), m.young_modulus,
                                               m.density * deck.run.mass_scaling)

    @classmethod
    def servo_time(cls, deck) -> float:
        """The servo's time constant: loading.control_time, or :meth:`settle_time`, s."""
        return deck.loading.control_time or cls.settle_time(deck)

    @classmethod
    def physical_duration(cls, deck) -> float:
        """The deflection (platen) or the CMOD (cmod) at its rate to stop_strain x d, after
        the ramp (the post-peak stop may come first)."""
        return cls.loading_time(deck) + deck.loading.ramp_time

    @classmethod
    def prepare_packing(cls, deck, packing):
        return prepare_packing(deck, packing)

    @classmethod
    def from_history(cls, history: dict) -> bool:
        return "cmod_m" in history

    @classmethod
    def result_lines(cls, res: dict) -> list[str]:
        return [result_line(res)] if "peak_load_N" in res else []

    @classmethod
    def draw_figure(cls, name: str, plt, history: dict, run_dir, res: dict) -> list[str]:
        return [draw_figure(name, plt, history, run_dir, res)]

    # ---- run side -----------------------------------------------------------------------------
    def __init__(self, deck, sim, spec):
        super().__init__(deck, sim, spec)
        self.g = g = beam(deck)
        ld = deck.loading
        self.speed = ld.strain_rate * g.depth
        self.sign = -1.0  # the nose comes down
        self.hold_from = None  # no hold phase (the servo's contract)
        e = sim.state.elements
        n, nb = sim.n_spec, sim.n_bottom
        self.supports = np.arange(n, n + nb)
        self.nose = np.arange(n + nb, e.n)
        self.supports_z0 = float(e.pos0[self.supports, 2].mean())
        right = e.pos0[self.supports, 0] > 0
        self.supports_lr = (self.supports[~right], self.supports[right])
        self.nose_z0 = float(e.pos0[self.nose, 2].mean())
        p = e.pos0[:n]
        self.left, self.right = mouth_windows(p, e.radius[:n], g)
        yoke = YOKE * g.depth
        mid_z = 0.5 * (g.notch + g.depth)
        self.yoke_mid = np.flatnonzero((np.abs(p[:, 0]) < yoke + 0.5 * g.notch_width)
                                       & (np.abs(p[:, 2] - mid_z) < yoke))
        ends = np.minimum(np.abs(p[:, 0] + 0.5 * g.span), np.abs(p[:, 0] - 0.5 * g.span))
        self.yoke_ends = np.flatnonzero((ends < yoke) & (np.abs(p[:, 2] - 0.5 * g.depth) < yoke))
        self.sections = [section_links(e.pos0, sim.state.links, side * 0.25 * g.span)
                         for side in (-1.0, 1.0)]
        self.control_mode = ld.control
        # elastic CMOD per deflection of the load point (E cancels): the servo's feed-forward
        self.control_ratio = (cmod_compliance(g, 1.0)
                              / (timoshenko_compliance(g, 1.0, deck.material.poisson_ratio)
                                 + notch_compliance(g, 1.0))) if g.notch > 0 else 1.0
        self.servo = servo.CmodServo(self, deck, spec) if ld.control == "cmod" else None
        self.secant_from = SECANT_FROM * self.servo.time if self.servo else 0.0
        self.settle = self.settle_time(deck)
        self.control_every = self.servo.every if self.servo else 0
        self.peak = 0.0
        self.peak_row: dict | None = None
        # the supports: fixed along z and y, rollers along x, each a group of its own
        bc_id = e.bc_id.copy()
        bc_id[self.supports[e.pos0[self.supports, 0] > 0]] = RIGHT_SUPPORT
        sim.set_groups(bc_id)
        self.roller = roller_impedance(sim)
        for grp in (BOTTOM, RIGHT_SUPPORT):
            sim.dashpot(grp, self.roller, (1.0, 0.0, 0.0))
        sim.ramp_to(TOP, -self.speed, ld.ramp_time)
        if self.control_every:
            self.control()

    # ---- measures ---------------------------------------------------------------------------
    def cmod(self) -> float:
        e = self.sim.state.elements
        return cmod_of(e.pos, e.pos0, self.left, self.right)

    def yoke_deflection(self) -> float:
        """Mean downward displacement at mid-span (mid-ligament) minus that above the
        supports (mid-depth), m: the beam's own deflection, without the indentations."""
        if not (len(self.yoke_mid) and len(self.yoke_ends)):
            return 0.0
        e = self.sim.state.elements
        uz = e.pos[:, 2] - e.pos0[:, 2]
        return float(uz[self.yoke_ends].mean() - uz[self.yoke_mid].mean())

    def cmod_ratio(self, cmod: float) -> float:
        """CMOD per nose displacement for the servo's feed-forward: the secant of the run once
        both have grown (the nose's indentation and a crack change it), else the handbook's."""
        e = self.sim.state.elements
        nose = float(e.pos0[self.nose, 2].mean() - e.pos[self.nose, 2].mean())
        hand = self.control_ratio
        if nose <= 0.0 or cmod <= 0.0 or self.sim.time < self.secant_from:
            return hand
        return min(max(cmod / nose, hand * RATIO_RANGE[0]), hand * RATIO_RANGE[1])

    def control(self) -> None:
        """The CMOD servo (servo.CmodServo): the nose speed that makes the CMOD follow its
        ramp."""
        self.servo.control()

    def observe(self) -> dict:
        from sdec_cli.observables import balance_row, force_imbalance

        sim = self.sim
        st = sim.state
        e = st.elements
        nose_dz = float(e.pos[self.nose, 2].mean()) - self.nose_z0
        sup_dz = float(e.pos[self.supports, 2].mean()) - self.supports_z0
        fs = float(sim.group_force(BOTTOM)[2] + sim.group_force(RIGHT_SUPPORT)[2])
        fn = float(sim.group_force(TOP)[2])
        left, right = self.supports_lr
        slide = float((e.pos[right, 0] - e.pos0[right, 0]).mean()
                      - (e.pos[left, 0] - e.pos0[left, 0]).mean())
        load = fn  # the beam pushes the nose up
        row = dict(time_s=st.clock.time, step=st.clock.step, deflection_m=sup_dz - nose_dz,
                   yoke_deflection_m=self.yoke_deflection(), cmod_m=self.cmod(), load_N=load,
                   nominal_stress_Pa=nominal_strength(load, self.g),
                   nose_velocity_m_per_s=sim.group_speed(TOP), force_supports_N=fs,
                   force_nose_N=fn, force_imbalance=force_imbalance(fs, fn),
                   support_slide_m=slide,
                   support_force_x_N=float(sim.group_force(RIGHT_SUPPORT)[0]))
        # the moment at the quarter spans is P S / 8 in beam theory; with the rotations
        # blocked the elements can take part of it as couples: the share the links' axial
        # forces carry says how much
        moment = 0.5 * sum(section_moment(e.pos0, st.links, sec, 0.5 * self.g.depth)
                           for sec in self.sections)
        beam_moment = load * self.g.span / 8.0
        row["section_moment_share"] = moment / beam_moment if beam_moment > 0 else 0.0
        row.update(balance_row(sim))
        return row

    def _reached(self, row: dict) -> float:
        """The stop measure in units of stop_strain: deflection / d or CMOD / d."""
        key = "cmod_m" if self.control_mode == "cmod" else "deflection_m"
        return row[key] / self.g.depth

    def peak_counts(self, row: dict) -> bool:
        return past_startup(row, self.settle)

    def update(self, row: dict) -> str:
        stop = self.post_peak_stop(row)
        # nor is the post-peak a row whose supports do not bear (the nose off the beam, no
        # load at all, or bouncing back onto it: the servo backed it off and brings it back);
        # they stopped a 20 mm beam at step 15 400 before its peak
        if stop and row["load_N"] > 0.0 and self.peak_counts(row):
            return stop
        ld = self.deck.loading
        if self._reached(row) >= ld.stop_strain:
            what = "CMOD" if self.control_mode == "cmod" else "deflection"
            return f"{what} {ld.stop_strain:g} d reached"
        return ""

    def progress(self, row: dict) -> float:
        return min(1.0, max(0.0, self._reached(row) / self.deck.loading.stop_strain))

    def status(self, row: dict) -> str:
        return (f"deflection {row['deflection_m'] * 1e6:8.2f} um  CMOD "
                f"{row['cmod_m'] * 1e6:8.2f} um  load {row['load_N']:9.2f} N  broken "
                f"{row['links_broken']}")

    def get_state(self) -> dict:
        return {"peak": self.peak, "peak_row": self.peak_row}

    def set_state(self, state: dict) -> None:
        self.peak = float(state["peak"])
        self.peak_row = state["peak_row"]

    # ---- summary ----------------------------------------------------------------------------
    def crack_path(self, peak_step: int) -> dict:
        """Share of the broken links within d/4 of the mid-span plane, the height they reach
        (over the ligament, from the notch tip) and where the first ones broke."""
        from sdec_cli.io.cracks import crack_table

        g = self.g
        t = crack_table(self.sim, self.load_axis)
        n = len(t["step"])
        out = {"broken_links_final": n,
               "broken_links_at_peak": int(np.sum(t["step"] <= peak_step)),
               "band_half_width_over_depth": BAND}
        if not n:
            return out
        pos = t["position"]
        near = np.abs(pos[:, 0]) < BAND * g.depth
        out["broken_fraction_near_midspan"] = float(near.mean())
        if near.any():
            top = float(pos[near, 2].max())
            out["crack_height_reached_m"] = top
            out["crack_height_over_ligament"] = float((top - g.notch) / g.ligament)
        first = pos[:FIRST_CRACKS]
        out["first_cracks_mean_abs_x_m"] = float(np.abs(first[:, 0]).mean())
        out["first_cracks_mean_z_m"] = float(first[:, 2].mean())
        out["mean_normal_angle_to_x_deg"] = float(t["angle_to_axis_deg"].mean())
        return out

    def _compliances(self, rows, load, ipk) -> dict:
        """Elastic compliances fitted over FIT_RANGE of the peak, against the handbook with
        the deck's E, nu and with the affine (Voigt) estimate of the built specimen."""
        g = self.g
        p_max = float(load[ipk])
        sel = fit_rows(rows, ipk, self.settle)
        out: dict = {"fit_range_of_peak": list(FIT_RANGE), "fit_points": int(len(sel)),
                     "fit_force_imbalance_max": FIT_IMBALANCE}
        if len(sel) < 3 or p_max <= 0:
            return out
        fit = {}
        for name, col in (("deflection", "deflection_m"), ("yoke", "yoke_deflection_m"),
                          ("cmod", "cmod_m")):
            fit[name] = portable.slope(load[sel], np.array([rows[k][col] for k in sel]))
        out["section_moment_share_elastic"] = float(np.mean(
            [rows[k]["section_moment_share"] for k in sel]))
        out["deflection_compliance_m_per_N"] = fit["deflection"]
        out["yoke_deflection_compliance_m_per_N"] = fit["yoke"]
        out["cmod_compliance_m_per_N"] = fit["cmod"]
        rep = self.sim.report
        m = self.deck.material
        out["handbook"] = "Tada, Paris & Irwin, three-point bend S/d = 4, plane stress"
        out["handbook_span_over_depth_used"] = HANDBOOK_SPAN
        out["span_over_depth"] = g.span / g.depth
        handbook = abs(g.span / g.depth - HANDBOOK_SPAN) <= HANDBOOK_TOLERANCE * HANDBOOK_SPAN
        if not handbook:
            out["handbook_note"] = (f"S/d = {g.span / g.depth:.3g}: the CMOD and notch formulas "
                                    "are those of S/d = 4, not compared")
        for tag, young, nu in (("deck", m.young_modulus, m.poisson_ratio),
                               ("voigt", rep.voigt_young_modulus, rep.voigt_poisson_ratio)):
            if not (math.isfinite(young) and young > 0 and math.isfinite(nu)):
                continue
            beam_c = timoshenko_compliance(g, young, nu)
            out[f"timoshenko_compliance_{tag}_m_per_N"] = beam_c
            out[f"yoke_over_timoshenko_{tag}"] = fit["yoke"] / beam_c
            if not handbook:
                continue
            notch_c = notch_compliance(g, young)
            out[f"notch_compliance_{tag}_m_per_N"] = notch_c
            out[f"yoke_over_timoshenko_with_notch_{tag}"] = fit["yoke"] / (beam_c + notch_c)
            if g.notch > 0:
                c_hb = cmod_compliance(g, young)
                out[f"cmod_compliance_handbook_{tag}_m_per_N"] = c_hb
                out[f"cmod_over_handbook_{tag}"] = fit["cmod"] / c_hb
        if g.notch > 0 and fit["yoke"] > 0 and handbook:
            # E cancels: the CMOD per beam deflection against the handbook's
            out["cmod_over_yoke_deflection"] = fit["cmod"] / fit["yoke"]
            out["cmod_over_yoke_deflection_handbook"] = self.control_ratio
        return out

    def summary(self, rows: list[dict]) -> dict:
        g = self.g
        out: dict = {"programme": "bending", "control": self.control_mode,
                     "strength_sign_convention": "magnitudes (positive)",
                     "formula": "sigma_N = 1.5 P S / (b d^2); G_f = W / (b (d - a_0))",
                     "length_m": g.length, "width_m": g.width, "depth_m": g.depth,
                     "span_m": g.span, "notch_depth_m": g.notch, "notch_width_m": g.notch_width,
                     "ligament_m": g.ligament}
        if not rows:
            return out
        load = np.array([r["load_N"] for r in rows])
        defl = np.array([r["deflection_m"] for r in rows])
        ipk = peak_index(rows, self.settle)
        pk = rows[ipk]
        p_max = float(load[ipk])
        work = work_of_fracture(load, defl)
        lowest = float(load[ipk:].min() / p_max) if p_max > 0 else 0.0
        out.update(peak_load_N=p_max, deflection_at_peak_m=float(defl[ipk]),
                   cmod_at_peak_m=float(pk["cmod_m"]), peak_time_s=float(pk["time_s"]),
                   nominal_strength_Pa=nominal_strength(p_max, g),
                   ligament_strength_Pa=nominal_strength(p_max, g, ligament=True),
                   # the names every programme's summary shares (log line, batch tables)
                   peak_stress_Pa=nominal_strength(p_max, g),
                   strain_at_peak=float(defl[ipk] / g.depth),
                   work_of_fracture_J=work,
                   fracture_energy_J_per_m2=work / (g.width * g.ligament) if g.ligament else 0.0,
                   # the same with the beam's own deflection: without the work that indents
                   # the beam under the nose and on the supports
                   fracture_energy_yoke_J_per_m2=(work_of_fracture(
                       load, np.array([r["yoke_deflection_m"] for r in rows]))
                       / (g.width * g.ligament)) if g.ligament else 0.0,
                   fracture_energy_end=f"end of run, load {lowest:.3f} of the peak",
                   lowest_load_after_peak_over_peak=lowest,
                   final_deflection_m=float(defl[-1]), final_cmod_m=float(rows[-1]["cmod_m"]))
        out.update(self._compliances(rows, load, ipk))
        after = rows[ipk:]
        stored = max(pk["elastic_J"], 1e-300)
        out["kinetic_after_peak_over_elastic_at_peak"] = float(
            max(r["kinetic_J"] for r in after) / stored)
        controlled = "cmod_m" if self.control_mode == "cmod" else "deflection_m"
        out.update(measures.followed(
            np.array([r[controlled] for r in rows]), load,
            np.array([r["kinetic_J"] for r in rows]), pk["elastic_J"], ipk, p_max,
            "CMOD" if self.control_mode == "cmod" else "deflection"))
        out["force_imbalance_at_peak"] = float(pk["force_imbalance"])
        out["kinetic_to_elastic_at_peak"] = float(pk["kinetic_to_elastic"])
        out["quasistatic"] = bool(pk["force_imbalance"] < 0.1 and pk["kinetic_to_elastic"] < 0.05)
        last = rows[-1]
        out["dissipated_J"] = float(last["softening_J"] + last["rupture_J"] + last["slip_J"])
        out["external_work_J"] = float(last["external_work_J"])
        out["final_energy_error"] = float(last["energy_error"])
        out.update(self.crack_path(int(pk["step"])))
        out["stop_reason"] = self.stop_reason
        return out


def result_line(res: dict) -> str:
    """The run's result line: ``peak load 2022 N (nominal strength 60.6 MPa, 136 MPa on
    the ligament); G_f = 810 J/m2 (work of fracture over the ligament, to 0.05 of the
    peak); CMOD compliance 0.0346 x the handbook's (deck E); ...``."""
    parts = [f"peak load {res['peak_load_N']:.4g} N (nominal strength "
             f"{res['nominal_strength_Pa'] / 1e6:.3g} MPa, "
             f"{res['ligament_strength_Pa'] / 1e6:.3g} MPa on the ligament)",
             f"G_f = {res['fracture_energy_J_per_m2']:.3g} J/m2 (work of fracture over the "
             f"ligament, to {res['lowest_load_after_peak_over_peak']:.2f} of the peak)"]
    if "cmod_over_handbook_deck" in res:
        parts.append(f"CMOD compliance {res['cmod_over_handbook_deck']:.3g} x the handbook's "
                     "(deck E)")
    if "yoke_over_timoshenko_with_notch_deck" in res:
        parts.append("deflection compliance "
                     f"{res['yoke_over_timoshenko_with_notch_deck']:.3g} x Timoshenko's "
                     "with the notch (deck E)")
    if "broken_fraction_near_midspan" in res:
        parts.append(f"{100 * res['broken_fraction_near_midspan']:.0f} % of the broken links "
                     "within d/4 of mid-span")
    return "; ".join(parts)


# ---- figures (`sdec plot`) ------------------------------------------------------------------
FIGURE_AXES = {"load_cmod": ("cmod_m", "crack-mouth opening CMOD [um]"),
               "load_deflection": ("deflection_m", "load-point deflection [um]")}


def draw_figure(name: str, plt, h: dict, run_dir, res: dict) -> str:
    """load_cmod.png (load against the CMOD) or load_deflection.png (against the load-point
    deflection, the work of fracture said), the peak marked."""
    from sdec_cli.io import plot

    col, label = FIGURE_AXES[name]
    load = list(h["load_N"])
    times = list(h.get("time_s", ()))
    ipk = (times.index(res["peak_time_s"]) if res.get("peak_time_s") in times  # past the start-up
           else max(range(len(load)), key=load.__getitem__))
    x = [v * 1e6 for v in h[col]]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    gf = res.get("fracture_energy_J_per_m2")
    ax.plot(x, load, c="C0", label=(f"G_f = {gf:.3g} J/m$^2$ (work of fracture)"
                                    if name == "load_deflection" and gf is not None
                                    else "load"))
    ax.plot([x[ipk]], [load[ipk]], "k^", label=f"peak {load[ipk]:.4g} N")
    ax.set_xlabel(label)
    ax.set_ylabel("load P (nose force) [N]")
    ax.set_title(f"{run_dir.name} (bending): {name.replace('_', '-')}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return plot.save_figure(fig, run_dir / f"{name}.png")
