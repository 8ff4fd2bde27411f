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

from sdec_cli import integrate
from sdec_cli.errors import DeckError, Problem
from sdec_cli.programmes.uniaxial import Uniaxial
from sdec_cli.state import SPECIMEN, TOP

SURFACE_DEPTH = 0.5  # outer elements: within this many mean radii of the lateral face


def validate_inputs(deck) -> None:
    if deck.specimen.shape != "cylinder":
        raise DeckError(Problem("specimen.shape", "triaxial needs a cylinder (the confining "
                                "pressure acts on its lateral face)"))
    if deck.loading.control != "platen":
        raise DeckError(Problem("loading.control", "triaxial runs under platen control"))


class Triaxial(Uniaxial):
    def __init__(self, deck, sim, spec):
        validate_inputs(deck)
        ld = deck.loading
        self.pressure = float(ld.confining_pressure)
        self.t_hydro = float(ld.hydrostatic_time)
        self.axial_from = 1.5 * self.t_hydro if self.pressure > 0 else 0.0
        # E and nu from 10-40 % of the deviator added by the axial phase, so that a pressure
        # above 40 % of the peak still leaves points to fit
        self.fit_offset = self.pressure
        super().__init__(deck, sim, spec)
        self._surface(spec)
        c = math.sqrt(deck.material.young_modulus / deck.material.density)
        self.force_time = ld.control_time or 2.0 * spec.height / c
        self.stiffness = deck.material.young_modulus * self.section / spec.height
        self.control_every = int(ld.control_every)
        self.base = {"strain": 0.0, "set": self.pressure == 0}
        if self.pressure > 0:
            sim.prescribe(TOP, integrate.RAMP, [0.0, 0.0, math.inf])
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
            sim.bc.params[TOP, 0] = -err / (self.stiffness * self.force_time)
            sim.bc.params[TOP, 1] = 0.0
            return
        if not self.base["set"]:
            self.base["strain"] = self.axial_now()[0]
            self.base["set"] = True
        if self.hold_from is None:
            ramp = self.deck.loading.ramp_time
            frac = min((t - self.axial_from) / ramp, 1.0) if ramp > 0 else 1.0
            sim.bc.params[TOP, 0] = -self.speed * frac
            sim.bc.params[TOP, 1] = 0.0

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
