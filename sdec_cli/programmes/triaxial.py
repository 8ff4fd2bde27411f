"""Triaxial compression: hydrostatic phase to the confining pressure, then axial loading.

The confining pressure ``sigma_3`` acts on the lateral surface as forces on the surface
elements (``state.elements.ext_force``): each outer element of the cylinder (within half a mean
radius of the lateral face) carries ``-p A_e n_e``, ``n_e`` its current outward radial
direction and ``A_e`` its share of the lateral area ``pi D H`` in proportion to ``R_e^2``, so
that the forces add up to ``p pi D H``.  In the hydrostatic phase the pressure rises linearly
over ``loading.hydrostatic_time`` and the top platen is force-controlled (a servo between kernel
calls) to carry ``p S`` too; after a hold of half that time the top platen moves at
``strain_rate * H`` with the lateral pressure held.  Stresses are compression-positive in the
summary: ``sigma_1`` (axial, platen force over the nominal section), the deviator
``sigma_1 - sigma_3``; ``axial_strain_at_peak_from_hydrostatic`` counts from the start of the
axial phase, the uniaxial measures (``strain_at_peak``...) from t = 0.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli.errors import DeckError, Problem, g3
from sdec_cli.programmes import servo
from sdec_cli.programmes.base import Key, wave_speed
from sdec_cli.programmes.platen import PlatenProgramme
from sdec_cli.programmes.uniaxial import Compression
from sdec_cli.state import SPECIMEN, TOP

SURFACE_DEPTH = 0.5  # outer elements: within this many mean radii of the lateral face
MAX_PRESSURE = 0.05  # confining_pressure at most this fraction of young_modulus
MAX_HYDROSTATIC_STRAIN = 0.5  # the hydrostatic phase's axial strain, in stop_strain

CONFINING_PRESSURE = Key(float, 0.0, "triaxial: the confining pressure sigma_3 on the lateral "
                         "surface and, in the hydrostatic phase, on the top platen", "Pa", ge=0,
                         le=1e12)
HYDROSTATIC_TIME = Key(float, 1e-4, "triaxial: time over which the pressure rises to "
                       "confining_pressure; the axial loading follows after a hold of half "
                       "that time", "s", gt=0, le=10)


class Triaxial(Compression):
    name = "triaxial"
    keys = {**PlatenProgramme.keys, "control_every": servo.CONTROL_EVERY,
            "control_time": servo.CONTROL_TIME, "confining_pressure": CONFINING_PRESSURE,
            "hydrostatic_time": HYDROSTATIC_TIME}
    controls = ("platen",)
    cycles = False
    servo_always = True  # the force control of the hydrostatic phase
    servo_transits = 2.0
    strength_name = "peak axial stress under confinement"
    rules_doc = (f"- Triaxial: `loading.confining_pressure` at most {MAX_PRESSURE:.0%} of "
                 "`young_modulus`, and its hydrostatic strain `p (1 - 2 nu) / E` at most half "
                 "`stop_strain`; with a pressure, `hydrostatic_time` at least one elastic "
                 "transit; `hydrostatic_time` needs a confining pressure.",)

    @classmethod
    def validate_inputs(cls, deck) -> None:
        if deck.specimen.shape != "cylinder":
            raise DeckError(Problem("specimen.shape", "triaxial needs a cylinder (the "
                                    "confining pressure acts on its lateral face)"))
        if deck.loading.control != "platen":
            raise DeckError(Problem("loading.control", "triaxial runs under platen control"))

    @classmethod
    def physical_duration(cls, deck) -> float:
        return super().physical_duration(deck) + 1.5 * deck.loading.hydrostatic_time

    @classmethod
    def physics(cls, deck) -> list[Problem]:
        """The pressure against the modulus and the stop strain, its rise against a transit."""
        out = super().physics(deck)
        m, ld = deck.material, deck.loading
        transit = deck.specimen.height / wave_speed(deck)
        if ld.confining_pressure > MAX_PRESSURE * m.young_modulus:
            out.append(Problem("loading.confining_pressure", f"{g3(ld.confining_pressure)} Pa "
                               f"is above {MAX_PRESSURE:.0%} of material.young_modulus "
                               f"({g3(m.young_modulus)} Pa): expected 0 to "
                               f"{g3(MAX_PRESSURE * m.young_modulus)} Pa"))
        compliance = (1 - 2 * m.poisson_ratio) / m.young_modulus  # axial strain per Pa
        squeeze = ld.confining_pressure * compliance
        if ld.confining_pressure <= MAX_PRESSURE * m.young_modulus and \
                squeeze > MAX_HYDROSTATIC_STRAIN * ld.stop_strain:
            out.append(Problem("loading.confining_pressure", f"{g3(ld.confining_pressure)} Pa "
                               f"squeezes the specimen by p (1 - 2 nu) / E = {g3(squeeze)} "
                               f"before the axial loading, more than half loading.stop_strain "
                               f"({g3(ld.stop_strain)}): the run would stop as it starts; "
                               f"expected at most "
                               f"{g3(MAX_HYDROSTATIC_STRAIN * ld.stop_strain / compliance)} Pa "
                               "or a larger stop_strain"))
        if ld.confining_pressure > 0 and ld.hydrostatic_time < transit:
            out.append(Problem("loading.hydrostatic_time", f"{g3(ld.hydrostatic_time)} s is "
                               f"shorter than one elastic transit over the height "
                               f"({g3(transit)} s): the pressure would strike as a shock; "
                               f"expected {g3(transit)} to 10 s"))
        return out

    @classmethod
    def needs(cls, deck) -> dict[str, tuple[bool, str]]:
        return dict(super().needs(deck), hydrostatic_time=(deck.loading.confining_pressure > 0,
                                                           "loading.confining_pressure > 0"))

    @classmethod
    def result_lines(cls, res: dict) -> list[str]:
        lines = super().result_lines(res)
        if "peak_deviator_Pa" in res:
            lines.append(f"triaxial: sigma_3 {res['confining_pressure_Pa'] / 1e6:.2f} MPa, "
                         f"sigma_1 {res['peak_axial_stress_Pa'] / 1e6:.2f} MPa, deviator "
                         f"{res['peak_deviator_Pa'] / 1e6:.2f} MPa")
        return lines

    @classmethod
    def from_history(cls, history: dict) -> bool:
        return False  # read as a compression (its uniaxial columns)

    def __init__(self, deck, sim, spec):
        self.validate_inputs(deck)
        ld = deck.loading
        self.pressure = float(ld.confining_pressure)
        self.t_hydro = float(ld.hydrostatic_time)
        self.axial_from = 1.5 * self.t_hydro if self.pressure > 0 else 0.0
        # E and nu from 10-40 % of the deviator added by the axial phase, so that a pressure
        # above 40 % of the peak still leaves points to fit
        self.fit_offset = self.pressure
        super().__init__(deck, sim, spec)
        self._surface(spec)
        self.force_time = ld.control_time or 2.0 * spec.height / wave_speed(deck)
        self.stiffness = deck.material.young_modulus * self.section / spec.height
        self.control_every = int(ld.control_every)
        self.base = {"strain": 0.0, "set": self.pressure == 0}
        if self.pressure > 0:
            sim.fix(TOP)
        self.control()

    def _surface(self, spec):
        e = self.sim.state.elements
        n = self.sim.n_spec
        p = e.pos0[:n]
        r = np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1])
        r_mean = float(e.radius[:n].mean())
        outer = (spec.diameter / 2 - (r + e.radius[:n])) < SURFACE_DEPTH * r_mean
        self.surface = np.flatnonzero(outer & (e.group[:n] == SPECIMEN))
        w = e.radius[self.surface] * e.radius[self.surface]
        self.surface_area = w / w.sum() * math.pi * spec.diameter * spec.height

    def pressure_at(self, t: float) -> float:
        return self.pressure * min(t / self.t_hydro, 1.0) if self.pressure > 0 else 0.0

    def control(self) -> None:
        """Lateral forces at the current pressure and directions; the top platen force-
        controlled in the hydrostatic phase, then at the loading speed."""
        sim = self.sim
        t = sim.time
        p = self.pressure_at(t)
        e = sim.state.elements
        if p > 0:
            q = e.pos[self.surface]
            rr = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1])
            f = -p * self.surface_area / rr
            e.ext_force[self.surface, 0] = f * q[:, 0]
            e.ext_force[self.surface, 1] = f * q[:, 1]
            if not sim.law.has_ext:  # the first non-zero pressure
                sim.applied_forces_changed()
        if t < self.axial_from:
            # compressive load the specimen puts on the top platen, N
            load = float(sim.group_force(TOP)[2])
            err = p * self.section - load
            sim.set_speed(TOP, -err / (self.stiffness * self.force_time))
            return
        if not self.base["set"]:
            self.base["strain"] = self.axial_now()[0]
            self.base["set"] = True
        if self.hold_from is None:
            ramp = self.deck.loading.ramp_time
            frac = min((t - self.axial_from) / ramp, 1.0) if ramp > 0 else 1.0
            sim.set_speed(TOP, -self.speed * frac)

    def observe(self) -> dict:
        row = super().observe()
        row["confining_pressure_Pa"] = self.pressure_at(row["time_s"])
        row["axial_phase"] = 1 if row["time_s"] >= self.axial_from else 0
        return row

    @property
    def columns(self):
        return super().columns + ("confining_pressure_Pa", "axial_phase")

    def update(self, row: dict) -> str:
        if not row["axial_phase"]:
            return ""
        return super().update(row)

    def get_state(self) -> dict:
        return dict(super().get_state(), base=dict(self.base))

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.base = dict(state["base"])

    def summary(self, rows: list[dict]) -> dict:
        axial = [r for r in rows if r["axial_phase"]]
        out = super().summary(axial)
        out["programme"] = "triaxial"
        out["confining_pressure_Pa"] = self.pressure
        if not axial:
            return out
        sig1 = np.array([-r["axial_stress_Pa"] for r in axial])
        eps = np.array([-r["axial_strain"] for r in axial]) - self.base["strain"]
        ipk = int(np.argmax(sig1))
        out["peak_axial_stress_Pa"] = float(sig1[ipk])
        out["peak_deviator_Pa"] = float(sig1[ipk] - self.pressure)
        out["axial_strain_at_peak_from_hydrostatic"] = float(eps[ipk])
        # brittle or ductile: the stress left at three times the peak strain
        later = np.flatnonzero(eps >= 3.0 * eps[ipk])
        if len(later):
            out["stress_at_3_peak_strains_over_peak"] = float(sig1[later[0]] / sig1[ipk])
        out["hydrostatic_end_axial_stress_Pa"] = float(sig1[0])
        return out
