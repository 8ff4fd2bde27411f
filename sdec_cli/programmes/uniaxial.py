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
"""

from __future__ import annotations

import math

import numpy as np

from sdec_cli import integrate, portable
from sdec_cli.observables import balance_row, force_imbalance
from sdec_cli.packing import specimen_section
from sdec_cli.state import BOTTOM, SPECIMEN, TOP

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
SERVO_SPEED_LIMIT = 40.0  # |platen speed| <= this times the nominal speed under a servo


def ramped(t: float, tr: float) -> float:
    """Time integral of the ramp factor min(t / tr, 1): how far a servo target moving at its
    rate after the ramp of ``tr`` seconds has gone at time t (in units of the rate)."""
    if tr > 0 and t < tr:
        return 0.5 * t * t / tr
    return t - 0.5 * tr if tr > 0 else t


class Uniaxial:
    columns = COLUMNS

    # stress at which the fit window of the moduli starts counting (Triaxial: the pressure)
    fit_offset = 0.0

    def __init__(self, deck, sim, spec):
        self.deck = deck
        self.sim = sim
        self.sign = 1.0 if deck.loading.programme == "tension" else -1.0
        self.height = spec.height
        self.section = specimen_section(spec)
        self.speed = deck.loading.strain_rate * spec.height
        e = sim.state.elements
        top = e.group == TOP
        self.top_z0 = float(e.pos0[top, 2].mean())
        bottom = np.arange(sim.n_spec, sim.n_spec + sim.n_bottom)
        self.bottom_z0 = float(e.pos0[bottom, 2].mean())
        self._lateral(spec)
        self._gauge_layers(spec)
        self._servo_setup(deck, spec)
        self.peak = 0.0
        self.peak_strain = 0.0
        self.peak_row: dict | None = None
        self.hold_from: float | None = None
        self.stop_reason = ""
        sim.prescribe(BOTTOM, integrate.RAMP, [0.0, 0.0, math.inf])  # fixed
        sim.prescribe(TOP, integrate.RAMP, [self.sign * self.speed, deck.loading.ramp_time,
                                            math.inf])
        if self.control_every:
            self.control()

    # ---- gauge and servo --------------------------------------------------------------------
    def _gauge_layers(self, spec):
        """Specimen elements in layers of two mean radii along z; a gauge spans n_gauge
        layers, and its opening is the largest over every position along the axis."""
        e = self.sim.state.elements
        n = self.sim.n_spec
        r_mean = float(e.radius[:n].mean())
        self.layer_h = 2.0 * r_mean
        z = e.pos0[:n, 2]
        self.layer = np.clip((z / self.layer_h).astype(np.int64), 0, None)
        self.n_layers = int(self.layer.max()) + 1
        self.layer_count = np.bincount(self.layer, minlength=self.n_layers)
        want = self.deck.loading.gauge_length or 0.25 * spec.height
        self.n_gauge = int(max(1, min(round(want / self.layer_h), self.n_layers - 1)))
        self.gauge_length = self.n_gauge * self.layer_h

    def gauge_opening(self) -> float:
        """Largest axial elongation over a window of gauge_length (m; tension-positive)."""
        e = self.sim.state.elements
        n = self.sim.n_spec
        uz = e.pos[:n, 2] - e.pos0[:n, 2]
        cnt = self.layer_count
        mean = np.bincount(self.layer, uz, minlength=self.n_layers) / np.maximum(cnt, 1)
        k = self.n_gauge
        ok = (cnt[k:] > 0) & (cnt[:-k] > 0)
        d = (mean[k:] - mean[:-k])[ok]
        return float(d.max()) if len(d) else 0.0

    def _servo_setup(self, deck, spec):
        ld = deck.loading
        self.control_mode = ld.control
        self.control_every = 0 if ld.control == "platen" else int(ld.control_every)
        # cyclic loading: the platen reverses between two strain levels (set by control())
        self.cycle = {"phase": "loading", "next": ld.cycle_strain, "reversal_load": 0.0,
                      "reversal_strain": 0.0}
        if ld.cycle_strain > 0:
            self.control_every = int(ld.control_every)
        if not self.control_every or ld.control == "platen":
            return
        nu = max(float(deck.material.poisson_ratio), 0.05)
        if ld.control == "gauge":
            self.control_rate = ld.control_rate or ld.strain_rate
            # elastic: the gauge opens by gauge_length / height of the platen displacement
            self.control_ratio = self.gauge_length / spec.height
            self.control_scale = self.gauge_length
        else:
            self.control_rate = ld.control_rate or nu * ld.strain_rate
            # elastic: the radial strain is nu times the axial strain
            self.control_ratio = nu / spec.height
            self.control_scale = 1.0
        c = math.sqrt(deck.material.young_modulus / deck.material.density)
        # four elastic transits: two gave a servo that chattered after the peak (the gauge
        # closing and reopening by 22 um in all, inflating the crack energy: docs/fracture.md)
        self.control_time = ld.control_time or 4.0 * spec.height / c

    def _ramped(self, t: float) -> float:
        return ramped(t, self.deck.loading.ramp_time)

    def controlled(self) -> float:
        """The servo's measure: the gauge opening (m) or the radial strain."""
        return self.gauge_opening() if self.control_mode == "gauge" else self.radial_strain()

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

    def _cycle_control(self) -> None:
        """Reverse the platen at each strain level, reload once the stress has dropped to
        cycle_unload_to of the stress at the reversal."""
        ld = self.deck.loading
        c = self.cycle
        strain, load = self.axial_now()
        if c["phase"] == "loading" and strain >= c["next"] and self.hold_from is None:
            c.update(phase="unloading", reversal_load=load, reversal_strain=strain)
            self.sim.bc.params[TOP, 0] = -self.sign * self.speed
            self.sim.bc.params[TOP, 1] = 0.0
        elif c["phase"] == "unloading" and load <= ld.cycle_unload_to * c["reversal_load"]:
            c.update(phase="loading", next=c["next"] + ld.cycle_strain)
            self.sim.bc.params[TOP, 0] = self.sign * self.speed

    def control(self) -> None:
        """Set the top platen's speed so that the controlled measure follows its ramp:
        feed-forward from the elastic ratio plus the error over the servo time constant."""
        if self.control_mode == "platen":
            self._cycle_control()
            return
        sim = self.sim
        t = sim.time
        tr = self.deck.loading.ramp_time
        ramp = min(t / tr, 1.0) if tr > 0 else 1.0
        rate = self.control_rate * self.control_scale  # m/s of gauge, or 1/s of radial strain
        target = rate * self._ramped(t)
        err = target - self.controlled()
        v = (rate * ramp + err / self.control_time) / self.control_ratio
        limit = SERVO_SPEED_LIMIT * self.speed
        v = min(max(v, -limit), limit)
        if self.hold_from is not None:
            v = 0.0
        sim.bc.params[TOP, 0] = self.sign * v
        sim.bc.params[TOP, 1] = 0.0

    def _lateral(self, spec):
        """Outer elements for the radial strain and their outward unit normals at t = 0."""
        e = self.sim.state.elements
        spec_el = e.group == SPECIMEN
        r_mean = float(e.radius[spec_el].mean())
        p = e.pos0
        mid = np.abs(p[:, 2] - spec.height / 2) < spec.height / 8
        if spec.shape == "cylinder":
            r = np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1])
            outer = spec_el & mid & (spec.diameter / 2 - (r + e.radius) < 0.3 * r_mean)
            nrm = np.zeros_like(p)
            nrm[outer, :2] = p[outer, :2] / r[outer, None]
            self.lateral_ref = r
        else:
            hx, hy = spec.width / 2, spec.depth / 2
            gx = hx - (np.abs(p[:, 0]) + e.radius) < 0.3 * r_mean
            gy = hy - (np.abs(p[:, 1]) + e.radius) < 0.3 * r_mean
            outer = spec_el & mid & (gx | gy)
            nrm = np.zeros_like(p)
            nrm[outer & gx, 0] = np.sign(p[outer & gx, 0])
            nrm[outer & gy & ~gx, 1] = np.sign(p[outer & gy & ~gx, 1])
            self.lateral_ref = np.where(gx, np.abs(p[:, 0]), np.abs(p[:, 1]))
        self.outer = np.flatnonzero(outer)
        self.outer_normal = nrm[self.outer]

    def radial_strain(self) -> float:
        """Mean relative radial displacement of the outer elements at mid-height."""
        if not len(self.outer):
            return 0.0
        e = self.sim.state.elements
        u = e.pos[self.outer] - e.pos0[self.outer]
        nrm = self.outer_normal  # u . n, x + y + z in that order
        ur = u[:, 0] * nrm[:, 0] + u[:, 1] * nrm[:, 1] + u[:, 2] * nrm[:, 2]
        return float(np.mean(ur / self.lateral_ref[self.outer]))

    def observe(self) -> dict:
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
        if (lp.stop_post_peak > 0 and self.peak > 0 and self.peak_row is not None and on_envelope
                and row["step"] > self.peak_row["step"] and load < lp.stop_post_peak * self.peak):
            return f"stress fell below {lp.stop_post_peak:g} of the peak"
        if self.control_mode == "gauge":
            reached = row["gauge_opening_m"] / self.gauge_length
        elif self.control_mode == "lateral":
            reached = row["radial_strain"] / max(float(self.deck.material.poisson_ratio), 0.05)
        else:
            reached = self.sign * row["axial_strain"]
        if self.hold_from is None and reached >= lp.stop_strain:
            self.hold_from = row["time_s"]
            self.sim.bc.params[TOP, 2] = row["time_s"]  # the platen stops: hold phase
        if self.hold_from is not None and row["time_s"] - self.hold_from >= lp.hold_time:
            return f"strain limit {lp.stop_strain:g} reached"
        return ""

    def get_state(self) -> dict:
        """What a checkpoint must hold to continue (JSON-able)."""
        return {"peak": self.peak, "peak_strain": self.peak_strain, "peak_row": self.peak_row,
                "hold_from": self.hold_from, "cycle": dict(self.cycle)}

    def set_state(self, state: dict) -> None:
        self.peak = float(state["peak"])
        self.peak_strain = float(state["peak_strain"])
        self.peak_row = state["peak_row"]
        self.hold_from = state["hold_from"]
        self.cycle = dict(state.get("cycle", self.cycle))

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
        if self.deck.loading.programme == "tension" and math.isfinite(e_fit) and e_fit > 0:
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
        if self.control_mode == "gauge":
            return min(1.0, row["gauge_opening_m"] / self.gauge_length
                       / self.deck.loading.stop_strain)
        if self.control_mode == "lateral":  # the stop's measure: radial strain / nu
            nu = max(float(self.deck.material.poisson_ratio), 0.05)
            return min(1.0, max(0.0, row["radial_strain"] / nu) / self.deck.loading.stop_strain)
        return min(1.0, abs(row["axial_strain"]) / self.deck.loading.stop_strain)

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
        if self.deck.loading.cycle_strain > 0:
            out.update(self._cycles(rows, load, strain, out.get("young_modulus_Pa", math.nan)))
        out.update(self._damage_pattern())
        out["stop_reason"] = self.stop_reason
        return out
