"""Quasistatic uniaxial compression and tension (docs/model.md, the paper's Monitoring).

The bottom platen is fixed; the top platen follows the three-phase law: constant acceleration
over ``loading.ramp_time`` up to the speed ``strain_rate * height``, constant speed, then rest
(hold) once the strain limit is reached.  Stops: strain limit (after the hold), the stress falling
below ``stop_post_peak`` of the peak after the peak, or the step limit.

Measured (docs/model.md): axial stress = mean platen force / nominal section
(tension-positive in the history; the summary gives magnitudes); axial strain = platen gap change /
initial gap; radial strain = mean relative radial displacement of the outer elements (surface
within 0.3 mean radii of the lateral face, |z - H/2| < H/8); E and nu from a linear fit over
10-40 % of the peak on the rising branch.

The servo modes (``loading.control``: platen with cycles, gauge, lateral) are the control
classes of :mod:`sdec_cli.programmes.servo`, the extensometers those of
:mod:`sdec_cli.programmes.gauges`; :class:`Compression` and :class:`Tension` differ in their
sign, their servo modes and what their summary and result line tell.
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli import portable
from sdec_cli.errors import Problem
from sdec_cli.programmes import measures, servo
from sdec_cli.programmes.gauges import Gauge, LateralRing
from sdec_cli.programmes.platen import PlatenProgramme
from sdec_cli.state import BOTTOM, TOP

COLUMNS = ("time_s", "step", "gap_m", "axial_strain", "radial_strain", "gauge_opening_m",
           "platen_velocity_m_per_s", "axial_stress_Pa",
           "force_bottom_N", "force_top_N", "force_imbalance", "kinetic_J", "elastic_J",
           "external_work_J", "damping_J", "slip_J", "softening_J", "rupture_J", "compaction_J",
           "energy_error", "kinetic_to_elastic", "links_intact", "links_softening",
           "links_broken", "contacts_touching")

FIT_RANGE = (0.10, 0.40)
END_FRACTION = 0.05  # G_f counts dissipation until the stress is below 5 % of the peak
SECANT_AT = 0.70     # secant modulus at 70 % of the peak on the rising branch
BAND_SHARE = 0.80    # damage band: the thinnest slab holding 80 % of the broken links


class Uniaxial(PlatenProgramme):
    columns = COLUMNS
    sign = -1.0
    keys = {**PlatenProgramme.keys, **servo.SERVO_KEYS}
    figures = ("stress_strain", "damage", "energy")
    crack_opening = False  # the summary tells the crack opening (sigma-w) after the peak

    # stress at which the fit window of the moduli starts counting (Triaxial: the pressure)
    fit_offset = 0.0

    @classmethod
    def from_history(cls, history: dict) -> bool:
        """A uniaxial history: axial strain, and a stress whose sign is the programme's."""
        if "axial_strain" not in history:
            return False
        return (min(history.get("axial_stress_Pa", [0.0])) < 0) == (cls.sign < 0)

    def __init__(self, deck, sim, spec):
        from sdec_cli.specimen.geometry import specimen_section

        super().__init__(deck, sim, spec)
        self.height = spec.height
        self.section = specimen_section(spec)
        self.speed = deck.loading.strain_rate * spec.height
        e = sim.state.elements
        top = e.group == TOP
        self.top_z0 = float(e.pos0[top, 2].mean())
        bottom = np.arange(sim.n_spec, sim.n_spec + sim.n_bottom)
        self.bottom_z0 = float(e.pos0[bottom, 2].mean())
        self.ring = LateralRing(sim, spec)
        self.gauge = Gauge(sim, spec, deck.loading.gauge_length)
        self.control_mode = deck.loading.control
        # cyclic loading: the platen reverses between two strain levels (set by control())
        self.cycle = {"phase": "loading", "next": deck.loading.cycle_strain,
                      "reversal_load": 0.0, "reversal_strain": 0.0}
        self.servo = servo.make_control(self, deck, spec)
        self.control_every = self.servo.every
        self.peak = 0.0
        self.peak_strain = 0.0
        self.peak_row: dict | None = None
        self.hold_from: float | None = None
        self.damping_lowered: int | None = None  # the step loading.post_peak_damping began
        sim.fix(BOTTOM)
        sim.ramp_to(TOP, self.sign * self.speed, deck.loading.ramp_time)
        if self.control_every:
            self.control()

    @property
    def gauge_length(self) -> float:
        return self.gauge.length

    def gauge_opening(self) -> float:
        return self.gauge.opening()

    def radial_strain(self) -> float:
        return self.ring.strain()

    def control(self) -> None:
        self.servo.control()

    def _platens(self) -> tuple[float, float, float, float]:
        """(top and bottom platen displacements along z, m; their pair forces along z, N)."""
        sim = self.sim
        e = sim.state.elements
        n1 = sim.n_spec + sim.n_bottom
        top_dz = float(e.pos[n1:, 2].mean()) - self.top_z0
        bot_dz = float(e.pos[sim.n_spec:n1, 2].mean()) - self.bottom_z0
        return top_dz, bot_dz, float(sim.group_force(BOTTOM)[2]), float(sim.group_force(TOP)[2])

    def axial_now(self) -> tuple[float, float]:
        """(strain, stress) along the load, magnitudes in the programme's sense."""
        top_dz, bot_dz, fb, ft = self._platens()
        return (self.sign * (top_dz - bot_dz) / self.height,
                self.sign * (fb - ft) / (2.0 * self.section))

    def observe(self) -> dict:
        from sdec_cli.observables import balance_row, force_imbalance

        sim = self.sim
        top_dz, bot_dz, fb, ft = self._platens()
        row = dict(time_s=sim.time, step=sim.step, gap_m=self.height + top_dz - bot_dz,
                   axial_strain=(top_dz - bot_dz) / self.height,
                   radial_strain=self.radial_strain(), gauge_opening_m=self.gauge_opening(),
                   platen_velocity_m_per_s=sim.group_speed(TOP),
                   axial_stress_Pa=(fb - ft) / (2.0 * self.section), force_bottom_N=fb,
                   force_top_N=ft, force_imbalance=force_imbalance(fb, ft))
        row.update(balance_row(sim))
        return row

    def update(self, row: dict) -> str:
        """Track the peak and decide whether to stop; returns a stop reason or ''."""
        load = self.sign * row["axial_stress_Pa"]
        if load > self.peak:
            self.peak = load
            self.peak_strain = self.sign * row["axial_strain"]
            self.peak_row = row
        lp = self.deck.loading
        on_envelope = (self.cycle["phase"] == "loading"
                       and self.sign * row["axial_strain"] >= self.cycle["reversal_strain"])
        if (lp.post_peak_damping is not None and self.damping_lowered is None and on_envelope
                and self.peak_row is not None and row["step"] > self.peak_row["step"]
                and load < measures.POST_PEAK_DAMPING_AT * self.peak):
            self.damping_lowered = int(row["step"])
            self.sim.set_damping(lp.post_peak_damping)
        if (lp.stop_post_peak > 0 and self.peak > 0 and self.peak_row is not None and on_envelope
                and row["step"] > self.peak_row["step"] and load < lp.stop_post_peak * self.peak):
            return f"stress fell below {lp.stop_post_peak:g} of the peak"
        if self.hold_from is None and self.servo.reached(row) >= lp.stop_strain:
            self.hold_from = row["time_s"]
            self.sim.hold(TOP, row["time_s"])  # the platen stops: hold phase
        if self.hold_from is not None and row["time_s"] - self.hold_from >= lp.hold_time:
            return f"strain limit {lp.stop_strain:g} reached"
        return ""

    def get_state(self) -> dict:
        """What a checkpoint must hold to continue (JSON-able)."""
        return {"peak": self.peak, "peak_strain": self.peak_strain, "peak_row": self.peak_row,
                "hold_from": self.hold_from, "cycle": dict(self.cycle),
                "damping_lowered": self.damping_lowered}

    def set_state(self, state: dict) -> None:
        self.peak = float(state["peak"])
        self.peak_strain = float(state["peak_strain"])
        self.peak_row = state["peak_row"]
        self.hold_from = state["hold_from"]
        self.cycle = dict(state.get("cycle", self.cycle))
        self.damping_lowered = state.get("damping_lowered")
        if self.damping_lowered is not None:
            self.sim.set_damping(self.deck.loading.post_peak_damping)

    def _damage_pattern(self) -> dict:
        """Where the broken links are: a crack across the axis (tension) puts most of them in
        one thin slab; cones from the platens (compression) spread them along the height."""
        st = self.sim.state
        lk, e = st.links, st.elements
        br = lk.state == 2
        if not br.any():
            return {"broken_links_final": 0}
        z = 0.5 * (e.pos0[lk.i[br], 2] + e.pos0[lk.j[br], 2])
        slab = self.height / 5
        edges = np.linspace(0.0, self.height - slab, 41)
        counts = [int(np.sum((z >= a) & (z < a + slab))) for a in edges]
        k = int(np.argmax(counts))
        zs = np.sort(z)
        need = max(1, int(math.ceil(BAND_SHARE * len(zs))))
        widths = zs[need - 1:] - zs[:len(zs) - need + 1]
        return {"broken_links_final": int(br.sum()),
                "damage_band_width_m": float(widths.min()),
                "damage_band_width_over_height": float(widths.min() / self.height),
                "broken_fraction_in_densest_fifth_of_height": counts[k] / int(br.sum()),
                "densest_slab_centre_m": float(edges[k] + slab / 2)}

    def _cycles(self, rows, load, strain, e_fit) -> dict:
        """Each unloading branch (platen moving back): the strain and stress at the reversal,
        the secant modulus of the unloading, the damage 1 - E_unload / E and the permanent
        strain (the unloading secant extended to zero stress)."""
        v = np.array([self.sign * r["platen_velocity_m_per_s"] for r in rows])
        back = v < 0
        starts = np.flatnonzero(back[1:] & ~back[:-1]) + 1
        out = {k: [] for k in ("cycle_reversal_strain", "cycle_reversal_stress_Pa",
                               "cycle_unloading_modulus_Pa", "cycle_damage",
                               "cycle_permanent_strain")}
        for a in starts:
            b = a
            while b + 1 < len(rows) and back[b + 1]:
                b += 1
            r0 = a - 1
            d_eps = strain[r0] - strain[b]
            if d_eps <= 0:
                continue
            e_un = float((load[r0] - load[b]) / d_eps)
            out["cycle_reversal_strain"].append(float(strain[r0]))
            out["cycle_reversal_stress_Pa"].append(float(load[r0]))
            out["cycle_unloading_modulus_Pa"].append(e_un)
            out["cycle_damage"].append(float(1.0 - e_un / e_fit) if e_fit > 0 else math.nan)
            out["cycle_permanent_strain"].append(float(strain[b] - load[b] / e_un)
                                                 if e_un > 0 else math.nan)
        out["cycles"] = len(out["cycle_reversal_strain"])
        return out

    def _fracture_measures(self, rows, load, strain, ipk, end, out) -> dict:
        """What separates a crack from bulk damage (energies per specimen section, J/m^2)."""
        peak = float(load[ipk])
        res: dict = {"control": self.control_mode}
        if peak <= 0:
            return res
        e_fit = out.get("young_modulus_Pa", math.nan)
        pk, er = rows[ipk], rows[end]

        def diss(r):
            return r["softening_J"] + r["rupture_J"] + r["slip_J"]

        res["dissipated_before_peak_J_per_m2"] = float(diss(pk) / self.section)
        res["crack_fracture_energy_J_per_m2"] = float((diss(er) - diss(pk)) / self.section)
        total = diss(er)
        res["sliding_share_of_dissipation"] = float(er["slip_J"] / total) if total > 0 else 0.0
        if math.isfinite(e_fit) and e_fit > 0:
            res["peak_strain_over_elastic"] = float(strain[ipk] * e_fit / peak)
            rise = np.flatnonzero(load[:ipk + 1] >= SECANT_AT * peak)
            k = int(rise[0]) if len(rise) else ipk
            if strain[k] > 0:
                res["secant_modulus_at_70_percent_Pa"] = float(load[k] / strain[k])
                res["secant_over_young_modulus"] = float(load[k] / strain[k] / e_fit)
        after = np.arange(ipk, len(rows))
        res["lowest_stress_after_peak_over_peak"] = float(load[after].min() / peak)
        stored = max(pk["elastic_J"], 1e-300)
        res["kinetic_after_peak_over_elastic_at_peak"] = float(
            max(r["kinetic_J"] for r in rows[ipk:]) / stored)
        res["no_dynamic_drop"] = bool(res["kinetic_after_peak_over_elastic_at_peak"] < 0.01)
        if self.crack_opening and math.isfinite(e_fit) and e_fit > 0:
            # crack opening: the gauge minus its elastic part; the sigma-w curve after the peak
            g = np.array([r["gauge_opening_m"] for r in rows[ipk:end + 1]])
            sig = load[ipk:end + 1]
            w = g - sig * self.gauge_length / e_fit
            res["gauge_length_m"] = float(self.gauge_length)
            res["crack_opening_at_peak_m"] = float(w[0])
            res["crack_opening_at_end_m"] = float(w[-1])
            res["sigma_w_area_J_per_m2"] = float(np.sum(0.5 * (sig[1:] + sig[:-1]) * np.diff(w)))
        return res

    def progress(self, row: dict) -> float:
        """Fraction of the run done (an upper bound on what is left: the strain limit)."""
        return self.servo.progress(row)

    def status(self, row: dict) -> str:
        return (f"strain {row['axial_strain']:+.3e}  stress {row['axial_stress_Pa'] / 1e6:+8.3f} "
                f"MPa  broken {row['links_broken']}")

    def summary(self, rows: list[dict]) -> dict:
        """Moduli, peak, fracture energy and equilibrium from the history rows."""
        out: dict = {"programme": self.deck.loading.programme,
                     "strength_sign_convention": "magnitudes (positive)"}
        if not rows:
            return out
        s = self.sign
        load = np.array([s * r["axial_stress_Pa"] for r in rows])
        strain = np.array([s * r["axial_strain"] for r in rows])
        radial = np.array([r["radial_strain"] for r in rows])
        ipk = int(np.argmax(load))
        peak = float(load[ipk])
        out.update(peak_stress_Pa=peak, strain_at_peak=float(strain[ipk]),
                   peak_time_s=float(rows[ipk]["time_s"]))
        rise = np.arange(ipk + 1)
        if self.deck.loading.cycle_strain > 0:  # E from the first loading branch only
            v = np.array([s * r["platen_velocity_m_per_s"] for r in rows])
            back = np.flatnonzero(v < 0)
            if len(back):
                rise = rise[rise < back[0]]
        # the fit window is a share of the stress added by the loading (a triaxial test starts
        # its axial phase at the confining pressure: fit_offset)
        lo = self.fit_offset + FIT_RANGE[0] * (peak - self.fit_offset)
        hi = self.fit_offset + FIT_RANGE[1] * (peak - self.fit_offset)
        sel = rise[(load[rise] >= lo) & (load[rise] <= hi)]
        out["fit_range_of_peak"] = list(FIT_RANGE)
        out["fit_points"] = int(len(sel))
        if len(sel) >= 3 and peak > 0:
            e_fit = portable.slope(strain[sel], load[sel])
            nu_fit = -portable.slope(s * strain[sel], radial[sel])
            out["young_modulus_Pa"] = float(e_fit)
            out["poisson_ratio"] = float(nu_fit)
        pk = rows[ipk]
        out["force_imbalance_at_peak"] = float(pk["force_imbalance"])
        out["kinetic_to_elastic_at_peak"] = float(pk["kinetic_to_elastic"])
        out["quasistatic"] = bool(pk["force_imbalance"] < 0.1 and pk["kinetic_to_elastic"] < 0.05)
        # post-peak: fracture energy until the stress falls below END_FRACTION of the peak
        after = np.arange(ipk, len(rows))
        below = after[load[after] < END_FRACTION * peak]
        end = int(below[0]) if len(below) else len(rows) - 1
        er = rows[end]
        diss = er["softening_J"] + er["rupture_J"] + er["slip_J"]  # docs/model.md
        out["dissipated_J"] = float(diss)
        out["compaction_dissipated_J"] = float(er["compaction_J"])
        out["damping_dissipated_J"] = float(er["damping_J"])
        out["fracture_energy_J_per_m2"] = float(diss / self.section)
        out["fracture_energy_end"] = (f"stress below {END_FRACTION:g} of the peak"
                                      if len(below) else
                                      f"end of run (stress still {load[-1] / peak:.2f} of peak)")
        half = after[load[after] < 0.5 * peak]
        if len(half) and strain[ipk] > 0:
            ratio = float((strain[half[0]] - strain[ipk]) / strain[ipk])
            out["post_peak_strain_to_half_peak_over_peak_strain"] = ratio
            # a resolved softening branch runs on well past the peak strain; a drop to half the
            # peak within a quarter of it is the dynamic snap-back of a rigid-platen test
            out["post_peak"] = "snap-back (sudden drop)" if ratio < 0.25 else "softening"
        elif len(after) > 1 and load[after].min() < 0.95 * peak:
            out["post_peak"] = (f"followed down to {load[after].min() / peak:.2f} of the peak "
                                "when the run stopped (softening or snap-back is told below "
                                "half the peak: lower loading.stop_post_peak to see it)")
        else:
            out["post_peak"] = "not reached"
        out["final_energy_error"] = float(rows[-1]["energy_error"])
        out.update(self._fracture_measures(rows, load, strain, ipk, end, out))
        out.update(measures.uniaxial(rows, s, rise, self.fit_offset, self.control_mode,
                                     self.deck.loading.programme, self.section,
                                     self.deck.loading.cycle_strain > 0))
        if self.deck.loading.cycle_strain > 0:
            out.update(self._cycles(rows, load, strain, out.get("young_modulus_Pa", math.nan)))
        out.update(self._damage_pattern())
        if self.damping_lowered is not None:
            out["post_peak_damping_from_step"] = self.damping_lowered
        out["stop_reason"] = self.stop_reason
        return out


class Compression(Uniaxial):
    name = "compression"
    keys = {**Uniaxial.keys, **servo.CYCLE_KEYS}
    controls = ("platen", "lateral")
    cycles = True
    strength_name = "compressive strength"
    plot_sign = -1.0


class Tension(Uniaxial):
    name = "tension"
    sign = 1.0
    controls = ("platen", "gauge")
    crack_opening = True
    strength_name = "tensile strength"
    rules_doc = ('- `material.platen_links = "none"` (contact only) cannot pull: refused in '
                 'tension.',)

    @classmethod
    def physics(cls, deck) -> list[Problem]:
        out = super().physics(deck)
        if deck.material.platen_links == "none":
            out.append(Problem("material.platen_links", "\"none\" leaves the platens touching "
                               "the specimen by contact only, and a contact cannot pull: "
                               "tension needs \"glued\" or \"breakable\""))
        return out

    @classmethod
    def result_lines(cls, res: dict) -> list[str]:
        lines = super().result_lines(res)
        if "crack_fracture_energy_J_per_m2" in res:
            lines.append(f"fracture: {res['dissipated_before_peak_J_per_m2']:.3g} J/m2 "
                         f"dissipated before the peak, {res['crack_fracture_energy_J_per_m2']:.3g}"
                         " J/m2 after it (crack)"
                         + (f", peak strain {res['peak_strain_over_elastic']:.2f} sigma/E"
                            if "peak_strain_over_elastic" in res else ""))
        return lines
