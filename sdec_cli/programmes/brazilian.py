"""The Brazilian (splitting tensile) test, as ASTM C496 and EN 12390-6 run it.

The specimen: the deck's cylinder (``diameter`` D, ``height`` t: the disc thickness), packed and
cached as for any programme, then turned on its side by :func:`prepare_packing`: the disc axis
along y (centred on y = 0), the loaded diameter vertical (z in [0, D], centre at z = D/2, x the
horizontal diameter).  The packing's own platens (whole end faces) are dropped; two flat
platens take their place: one hexagonal layer of spheres of the specimen's mean radius below
and above the disc, tangent to it (centres at z = -r and z = D + r), spanning the thickness and
``STRIP_HALF_WIDTH`` mean radii either side of the loaded line.  Only the elements near the two
loaded generatrices are then within the interaction range of a platen element: their links
(glued, or breakable if ``material.platen_links`` says so) are the loading strips.

Loading: the bottom platen fixed, the top one coming down at ``strain_rate * D`` after the
``ramp_time`` ramp.  Measured: the load P (mean of the two platen forces), the nominal
splitting stress 2 P / (pi D t) (f_ct at the peak), the platen displacement, the horizontal
opening across the centre (the lateral extensometer: mean x-displacement of the outer elements
near x = +D/2 minus that near x = -D/2, both at mid height, |z - D/2| < D/8) and the
horizontal and vertical stress at the centre (eq. 19, element stresses averaged over the
elements within D/8 of the disc axis; the elastic solution gives sigma_x = 2 P / (pi D t),
sigma_z = -6 P / (pi D t) at the centre point, and 15/16 and -47/16 of 2 P / (pi D t) as the
mean over that region, :data:`CENTRE_ELASTIC_X`).  Stops: the load below ``stop_post_peak`` of the peak after the
peak, the platen displacement reaching ``stop_strain * D``, or the step limit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sdec_cli import portable
from sdec_cli.errors import DeckError, Problem
from sdec_cli.programmes import measures
from sdec_cli.programmes.platen import PlatenProgramme
from sdec_cli.state import BOTTOM, SPECIMEN, TOP

STRIP_HALF_WIDTH = 2.0   # platen layers span |x| <= this many mean radii of the loaded line
CENTRE_RADIUS = 1 / 8    # centre stress: elements within D/8 of the disc axis
# The elastic disc under two opposite line loads (Hertz's solution) is not uniform over that
# region: the mean over a central circle of radius a R (R = D/2) is exactly (1 - a^2) 2P/(pi D t)
# for sigma_x and -(3 - a^2) 2P/(pi D t) for sigma_z (the integral of the closed-form stresses),
# so the region's mean of the elements is compared with 15/16 of the nominal for a = 1/4
_A = 2 * CENTRE_RADIUS  # the region's radius over D/2
CENTRE_ELASTIC_X = 1.0 - _A * _A
CENTRE_ELASTIC_Z = -(3.0 - _A * _A)
BAND = 1 / 8             # crack pattern: links broken within +-D/8 of the loaded diameter
EDGE = 0.5               # extensometer: elements whose surface is within 0.5 mean radii of the rim
FIT_RANGE = (0.10, 0.40)  # load-displacement slope and centre stress ratios over this share of P_max

COLUMNS = ("time_s", "step", "platen_displacement_m", "load_N", "splitting_stress_Pa",
           "horizontal_opening_m", "centre_stress_x_Pa", "centre_stress_z_Pa",
           "centre_stress_x_weighted_Pa", "platen_velocity_m_per_s", "force_bottom_N",
           "force_top_N", "force_imbalance",
           "kinetic_J", "elastic_J", "external_work_J", "damping_J", "slip_J", "softening_J",
           "rupture_J", "compaction_J", "energy_error", "kinetic_to_elastic", "links_intact",
           "links_softening", "links_broken", "contacts_touching")


def validate_inputs(deck) -> None:
    if deck.specimen.shape != "cylinder":
        raise DeckError(Problem("specimen.shape", f"the brazilian test loads a disc, got "
                                f"{deck.specimen.shape!r}; expected \"cylinder\" (diameter D, "
                                "height = the disc thickness)"))


def prepare_packing(deck, packing):
    """The disc on its side between two loading strips (see the module docstring).

    (x, y, z) of the packed cylinder becomes (x, t/2 - z, D/2 + y): a rotation by 90 degrees
    about x and a shift.  Specimen elements keep their order; the new platens follow (bottom,
    then top)."""
    from sdec_cli.specimen.lattice import platen_strip

    validate_inputs(deck)
    d, t = float(deck.specimen.diameter), float(deck.specimen.height)
    spec = packing.group == SPECIMEN
    p, r = packing.pos[spec], packing.radius[spec]
    pos = np.column_stack([p[:, 0], 0.5 * t - p[:, 2], 0.5 * d + p[:, 1]])
    rp = float(r.mean())
    strip = platen_strip(STRIP_HALF_WIDTH * rp, 0.5 * t, rp)
    m = len(strip)
    bottom = np.column_stack([strip, np.full(m, -rp)])
    top = np.column_stack([strip, np.full(m, d + rp)])
    group = np.concatenate([np.full(len(r), SPECIMEN, np.int8), np.full(m, BOTTOM, np.int8),
                            np.full(m, TOP, np.int8)])
    return dataclasses.replace(
        packing, pos=np.ascontiguousarray(np.concatenate([pos, bottom, top])),
        radius=np.concatenate([r, np.full(2 * m, rp)]), group=group,
        quality=dict(packing.quality, platen_elements=2 * m))


class Brazilian(PlatenProgramme):
    name = "brazilian"
    keys = {k: v for k, v in PlatenProgramme.keys.items() if k != "hold_time"}
    columns = COLUMNS
    load_axis = (1.0, 0.0, 0.0)  # the splitting crack opens along x: normals near 0 degrees
    strength_name = "splitting tensile strength"

    @classmethod
    def validate_inputs(cls, deck) -> None:
        validate_inputs(deck)

    @classmethod
    def prepare_packing(cls, deck, packing):
        return prepare_packing(deck, packing)

    def __init__(self, deck, sim, spec):
        super().__init__(deck, sim, spec)
        self.diameter = float(spec.diameter)
        self.thickness = float(spec.height)
        self.speed = deck.loading.strain_rate * self.diameter
        e = sim.state.elements
        n, nb = sim.n_spec, sim.n_bottom
        self.bottom = np.arange(n, n + nb)
        self.top = np.arange(n + nb, e.n)
        self.bottom_z0 = float(e.pos0[self.bottom, 2].mean())
        self.top_z0 = float(e.pos0[self.top, 2].mean())
        p, r = e.pos0[:n], e.radius[:n]
        x, zc = p[:, 0], p[:, 2] - 0.5 * self.diameter
        rho = np.sqrt(x * x + zc * zc)
        rim = (0.5 * self.diameter - (rho + r) < EDGE * float(r.mean()))
        mid = np.abs(zc) < self.diameter / 8
        self.right = np.flatnonzero(rim & mid & (x > 0))
        self.left = np.flatnonzero(rim & mid & (x < 0))
        self.centre = np.flatnonzero(rho < CENTRE_RADIUS * self.diameter)
        self.peak = 0.0
        self.peak_row: dict | None = None
        sim.fix(BOTTOM)
        sim.ramp_to(TOP, -self.speed, deck.loading.ramp_time)

    def nominal(self, load: float) -> float:
        """The splitting stress of a load: 2 P / (pi D t), Pa."""
        return 2.0 * load / (math.pi * self.diameter * self.thickness)

    def opening(self) -> float:
        """Horizontal opening across the centre (the lateral extensometer), m."""
        if not (len(self.left) and len(self.right)):
            return 0.0
        e = self.sim.state.elements
        ux = e.pos[:, 0] - e.pos0[:, 0]
        return float(ux[self.right].mean() - ux[self.left].mean())

    def centre_stress(self) -> tuple[float, float, float]:
        """(sigma_xx, sigma_zz) averaged over the elements near the disc axis, tension > 0,
        and sigma_xx weighted by the element volumes (the stress of the central region)."""
        from sdec_cli.observables import element_stress

        if not len(self.centre):
            return 0.0, 0.0, 0.0
        sig = element_stress(self.sim.state, self.sim.phi_g)[self.centre]
        vol = portable.cube(self.sim.state.elements.radius[self.centre])
        return (float(sig[:, 0, 0].mean()), float(sig[:, 2, 2].mean()),
                measures.weighted_mean(sig[:, 0, 0], vol))

    def observe(self) -> dict:
        from sdec_cli.observables import balance_row, force_imbalance

        sim = self.sim
        st = sim.state
        e = st.elements
        top_dz = float(e.pos[self.top, 2].mean()) - self.top_z0
        bot_dz = float(e.pos[self.bottom, 2].mean()) - self.bottom_z0
        fb = float(sim.group_force(BOTTOM)[2])
        ft = float(sim.group_force(TOP)[2])
        load = 0.5 * (ft - fb)  # the disc pushes the top platen up and the bottom one down
        sx, sz, sxw = self.centre_stress()
        row = dict(time_s=st.clock.time, step=st.clock.step,
                   platen_displacement_m=bot_dz - top_dz, load_N=load,
                   splitting_stress_Pa=self.nominal(load), horizontal_opening_m=self.opening(),
                   centre_stress_x_Pa=sx, centre_stress_z_Pa=sz, centre_stress_x_weighted_Pa=sxw,
                   platen_velocity_m_per_s=sim.group_speed(TOP), force_bottom_N=fb,
                   force_top_N=ft,
                   force_imbalance=force_imbalance(fb, ft))
        row.update(balance_row(sim))
        return row

    def update(self, row: dict) -> str:
        """Track the peak load; the stop reason or ''."""
        stop = self.post_peak_stop(row)
        if stop:
            return stop
        lp = self.deck.loading
        if row["platen_displacement_m"] >= lp.stop_strain * self.diameter:
            return f"platen displacement {lp.stop_strain:g} D reached"
        return ""

    def progress(self, row: dict) -> float:
        return min(1.0, max(0.0, row["platen_displacement_m"] / self.diameter
                            / self.deck.loading.stop_strain))

    def status(self, row: dict) -> str:
        return (f"displacement {row['platen_displacement_m'] * 1e6:8.2f} um  splitting stress "
                f"{row['splitting_stress_Pa'] / 1e6:7.3f} MPa  broken {row['links_broken']}")

    def get_state(self) -> dict:
        return {"peak": self.peak, "peak_row": self.peak_row}

    def set_state(self, state: dict) -> None:
        self.peak = float(state["peak"])
        self.peak_row = state["peak_row"]

    # ---- summary ----------------------------------------------------------------------------
    def loading_strips(self) -> dict:
        """Width of each loading strip: the x-span of the specimen elements linked to it."""
        st = self.sim.state
        lk, e = st.links, st.elements
        out = {"platen_links": 0}
        widths = []
        for g, name in ((BOTTOM, "bottom"), (TOP, "top")):
            on = (e.group[lk.i] == g) | (e.group[lk.j] == g)
            spec_end = np.where(e.group[lk.i[on]] == SPECIMEN, lk.i[on], lk.j[on])
            out["platen_links"] += int(on.sum())
            if on.any():
                x = e.pos0[spec_end, 0]
                widths.append(float(x.max() - x.min()))
                out[f"loaded_elements_{name}"] = int(len(np.unique(spec_end)))
        if widths:
            out["loading_strip_width_m"] = float(np.mean(widths))
            out["loading_strip_width_over_diameter"] = float(np.mean(widths) / self.diameter)
        return out

    def crack_pattern(self, peak_step: int) -> dict:
        """Where the cracks are: the share within +-D/8 of the loaded diameter (|x| < D/8) and
        the mean angle of their normals to x (0 for a clean splitting crack)."""
        from sdec_cli.io.cracks import crack_table

        t = crack_table(self.sim, self.load_axis)
        n = len(t["step"])
        out = {"broken_links_final": n,
               "broken_links_at_peak": int(np.sum(t["step"] <= peak_step))}
        if n:
            near = np.abs(t["position"][:, 0]) < BAND * self.diameter
            out["broken_fraction_near_loaded_diameter"] = float(near.mean())
            out["band_half_width_over_diameter"] = BAND
            out["mean_normal_angle_to_x_deg"] = float(t["angle_to_axis_deg"].mean())
        return out

    def summary(self, rows: list[dict]) -> dict:
        out: dict = {"programme": "brazilian",
                     "strength_sign_convention": "magnitudes (positive)",
                     "formula": "f_ct = 2 P_max / (pi D t)",
                     "diameter_m": self.diameter, "thickness_m": self.thickness}
        if not rows:
            return out
        load = np.array([r["load_N"] for r in rows])
        disp = np.array([r["platen_displacement_m"] for r in rows])
        ipk = int(np.argmax(load))
        pk = rows[ipk]
        p_max = float(load[ipk])
        out.update(splitting_strength_Pa=self.nominal(p_max), load_at_peak_N=p_max,
                   displacement_at_peak_m=float(disp[ipk]), peak_time_s=float(pk["time_s"]),
                   opening_at_peak_m=float(pk["horizontal_opening_m"]),
                   # the names every programme's summary shares (log line, batch tables)
                   peak_stress_Pa=self.nominal(p_max),
                   strain_at_peak=float(disp[ipk] / self.diameter))
        rise = np.arange(ipk + 1)
        sel = rise[(load[rise] >= FIT_RANGE[0] * p_max) & (load[rise] <= FIT_RANGE[1] * p_max)]
        out["fit_range_of_peak"] = list(FIT_RANGE)
        out["fit_points"] = int(len(sel))
        if len(sel) >= 3 and p_max > 0:
            out["stiffness_N_per_m"] = portable.slope(disp[sel], load[sel])
            nom = np.array([rows[k]["splitting_stress_Pa"] for k in sel])
            sx = np.array([rows[k]["centre_stress_x_Pa"] for k in sel])
            sz = np.array([rows[k]["centre_stress_z_Pa"] for k in sel])
            # elastic disc under two line loads: sigma_x = 2P/(pi D t), sigma_z = -3 sigma_x
            out["centre_stress_x_over_nominal"] = float(np.mean(sx / nom))
            out["centre_stress_z_over_nominal"] = float(np.mean(sz / nom))
        out.update(measures.brazilian(rows, self.nominal(p_max)))
        out["centre_region_elastic_solution_x_over_nominal"] = CENTRE_ELASTIC_X
        out["centre_region_elastic_solution_z_over_nominal"] = CENTRE_ELASTIC_Z
        if "centre_stress_x_over_nominal_elastic" in out:
            out["centre_stress_x_over_elastic_solution_elastic"] = (
                out["centre_stress_x_over_nominal_elastic"] / CENTRE_ELASTIC_X)
        out["force_imbalance_at_peak"] = float(pk["force_imbalance"])
        out["kinetic_to_elastic_at_peak"] = float(pk["kinetic_to_elastic"])
        out["quasistatic"] = bool(pk["force_imbalance"] < 0.1 and pk["kinetic_to_elastic"] < 0.05)
        out["lowest_load_after_peak_over_peak"] = (float(load[ipk:].min() / p_max)
                                                   if p_max > 0 else 0.0)
        last = rows[-1]
        out["dissipated_J"] = float(last["softening_J"] + last["rupture_J"] + last["slip_J"])
        out["final_energy_error"] = float(last["energy_error"])
        out.update(self.loading_strips())
        out.update(self.crack_pattern(int(pk["step"])))
        out["stop_reason"] = self.stop_reason
        return out
