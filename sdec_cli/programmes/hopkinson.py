"""Split Hopkinson pressure bar (docs/model.md; the paper's eqs. 22-27).

The bottom platen is the **input** face (it moves +z, into the specimen), the top platen the
**output** face.  Two ways of driving them:

* prescribed (``loading.bars = false``): ``V_input(t)``, ``V_output(t)`` from
  ``loading.velocity_file`` (CSV ``time_s,v_input_m_per_s,v_output_m_per_s``, linear
  interpolation, velocities along +z, i.e. along the bar axis from the input to the output bar),
  or a synthetic pulse: ``V_input`` rises linearly from 0 to ``strain_rate * height`` over
  ``pulse_rise_time``, stays, and (if ``pulse_duration > 0``) falls linearly over
  ``pulse_rise_time`` to 0 at ``pulse_duration``; ``V_output = 0`` (a rigid output face), so the
  plateau strain rate of eq. 26 is exactly ``-strain_rate``;
* bar-coupled (``loading.bars = true``): elastic bars of impedance ``Z = rho_B C_B S_B``,
  ``V_input = (2 F_I - F_input) / Z``, ``V_output = F_output / Z`` every step (the step kernel's
  BAR_COUPLED mode) with the incident force ``F_I = E_B S_B eps_i(t)``; ``eps_i`` from
  ``loading.incident_strain_file`` (CSV ``time_s,incident_strain``, compression positive) or the
  same synthetic pulse shape with amplitude ``strain_rate * height / (2 C_B)`` (the amplitude
  that gives the target rate when the specimen carries no load: ``V_input -> 2 F_I / Z``).  The
  reflected and transmitted strains ``eps_r = (F_input - F_I) / (E_B S_B)``,
  ``eps_t = F_output / (E_B S_B)`` are recorded (eq. 24-25, compression positive).

Recorded (compression-positive face forces, ``F_input = -F_bottom``, ``F_output = F_top``):
eq. 26 ``strain_rate = (V_output - V_input) / l_s`` (negative in compression), its time
integral ``strain`` (from the platen displacements: exact for the leapfrog drift), eq. 27
``stress = (F_input + F_output) / (2 S_s)`` (**positive in compression**), energies, link
counts and ``F_output / F_input``.  Stops at ``loading.duration`` (or the step limit).

Input files are checked by :func:`validate_inputs` (a ``DeckError`` naming the key); the
constructor calls it too.
"""

from __future__ import annotations

import csv
import math

import numpy as np

from sdec_cli import portable
from sdec_cli.errors import DeckError, Problem, g3
from sdec_cli.programmes.base import DAMPING, STRAIN_RATE, Key, Programme, wave_speed
from sdec_cli.state import BOTTOM, TOP

VELOCITY_COLUMNS = ("time_s", "v_input_m_per_s", "v_output_m_per_s")
INCIDENT_COLUMNS = ("time_s", "incident_strain")

COLUMNS = ("time_s", "step", "v_input_m_per_s", "v_output_m_per_s", "force_input_N",
           "force_output_N", "strain_rate_per_s", "stress_Pa", "strain", "kinetic_J",
           "elastic_J", "external_work_J", "damping_J", "slip_J", "softening_J", "rupture_J",
           "compaction_J", "energy_error", "links_intact", "links_softening", "links_broken",
           "broken_fraction", "contacts_touching", "face_force_ratio")
BAR_COLUMNS = ("force_incident_N", "eps_incident", "eps_reflected", "eps_transmitted")

STRESS_LEVELS_PA = tuple(float(s) * 1e6 for s in range(10, 210, 10))  # damage at these stresses
DYNAMIC_SPEED = 0.05  # a face moves at most this fraction of sqrt(E/rho) (synthetic pulse)

KEYS = {
    "strain_rate": STRAIN_RATE, "damping": DAMPING,
    "duration": Key(float, 200e-6, "physical time simulated (hopkinson, spalling)", "s", gt=0,
                    le=0.01),
    "velocity_file": Key(str, "", "CSV of measured face velocities (hopkinson): columns "
                         "time_s, v_input_m_per_s, v_output_m_per_s; empty: synthetic pulse",
                         file=True),
    "pulse_rise_time": Key(float, 20e-6, "rise time of the synthetic pulse (hopkinson: its "
                           "fall time too; spalling: it then falls linearly to 0 at "
                           "pulse_duration)", "s", gt=0, le=0.01),
    "pulse_duration": Key(float, 0.0, "length of the synthetic pulse, rise included "
                          "(hopkinson, spalling); 0 lasts the whole run (hopkinson only)", "s",
                          ge=0, le=0.01),
    "bars": Key(bool, False, "hopkinson: couple the specimen to elastic input and output bars "
                "(reflected and transmitted waves computed) instead of prescribing the face "
                "velocities"),
    "bar_young_modulus": Key(float, 200e9, "Young's modulus E_B of the bars", "Pa", ge=1e8,
                             le=1e13),
    "bar_density": Key(float, 7800.0, "density rho_B of the bars", "kg/m^3", ge=100, le=1e5),
    "bar_diameter": Key(float, 0.04, "diameter of the bars", "m", gt=0, le=10),
    "incident_strain_file": Key(str, "", "CSV of the incident strain pulse eps_i(t) at the "
                                "input face (hopkinson with bars = true, spalling): columns "
                                "time_s, incident_strain; empty: the synthetic pulse",
                                file=True),
}


# --------------------------------------------------------------------------------------------
# input files and pulses

def read_table_csv(path: str, columns: tuple[str, ...], key: str, duration: float) -> np.ndarray:
    """The named columns of a CSV file as an (n, len(columns)) array, checked.

    Raises ``DeckError(Problem(key, ...))`` when the file is unreadable, lacks a column, holds a
    non-numeric or non-finite value, has fewer than 2 data rows, a time that does not increase
    strictly, or a time range that does not cover [0, ``duration``].
    """
    def bad(msg: str) -> DeckError:
        return DeckError(Problem(key, f"{path}: {msg}"))

    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise bad(f"cannot be read as a CSV text file ({exc})") from None
    want = ", ".join(columns)
    if not rows:
        raise bad(f"is empty; expected a header line {want} and at least 2 data rows")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise bad(f"missing column(s) {', '.join(missing)} in the header {','.join(header)!s}; "
                  f"expected the columns {want}")
    idx = [header.index(c) for c in columns]
    data = []
    for line, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise bad(f"row {line} has {len(r)} fields, the header {len(header)}")
        vals = []
        for c, i in zip(columns, idx):
            text = r[i].strip()
            try:
                v = float(text)
            except ValueError:
                raise bad(f"row {line}, column {c}: {text!r} is not a number") from None
            if not math.isfinite(v):
                raise bad(f"row {line}, column {c}: {text!r} is not a finite number")
            vals.append(v)
        data.append(vals)
    if len(data) < 2:
        raise bad(f"has {len(data)} data row(s); expected at least 2 (linear interpolation)")
    table = np.array(data, dtype=np.float64)
    t = table[:, 0]
    dec = np.flatnonzero(np.diff(t) <= 0)
    if len(dec):
        k = int(dec[0])
        raise bad(f"time_s must increase strictly: row {k + 3} has {t[k + 1]:g} s after "
                  f"{t[k]:g} s")
    tol = 1e-9 * max(duration, abs(t[-1]))
    if t[0] > tol or t[-1] < duration - tol:
        raise bad(f"time_s covers {t[0]:g} .. {t[-1]:g} s, shorter than the run: it must cover "
                  f"0 .. loading.duration = {duration:g} s")
    return table


def pulse_shape(amplitude: float, rise: float, pulse_duration: float,
                duration: float) -> np.ndarray:
    """(time, value) points of the synthetic trapezoid: linear rise over ``rise`` to
    ``amplitude``, plateau, linear fall over ``rise`` to 0 at ``pulse_duration`` (> 0), then 0;
    ``pulse_duration = 0``: the plateau lasts the run."""
    end = 2.0 * max(duration, rise, pulse_duration) + 1.0
    if pulse_duration > 0:
        pts = [(0.0, 0.0), (rise, amplitude), (pulse_duration - rise, amplitude),
               (pulse_duration, 0.0), (end, 0.0)]
        if pulse_duration - rise <= rise:  # no plateau (validate_inputs refuses < 2 rise)
            pts = [(0.0, 0.0), (rise, amplitude), (pulse_duration, 0.0), (end, 0.0)]
    else:
        pts = [(0.0, 0.0), (rise, amplitude), (end, amplitude)]
    return np.array(pts, dtype=np.float64)


def bar_properties(deck) -> dict:
    """E_B, rho_B, C_B = sqrt(E_B / rho_B), S_B = pi d_B^2 / 4, Z = rho_B C_B S_B."""
    lp = deck.loading
    c = math.sqrt(lp.bar_young_modulus / lp.bar_density)
    s = math.pi * lp.bar_diameter * lp.bar_diameter / 4.0
    return dict(young=lp.bar_young_modulus, density=lp.bar_density, celerity=c, section=s,
                impedance=lp.bar_density * c * s, rigidity=lp.bar_young_modulus * s)


def velocity_table(deck) -> np.ndarray:
    """TABULATED table (time, v_input, v_output) of the prescribed mode."""
    lp = deck.loading
    if lp.velocity_file:
        return read_table_csv(lp.velocity_file, VELOCITY_COLUMNS, "loading.velocity_file",
                              lp.duration)
    v = lp.strain_rate * deck.specimen.height
    p = pulse_shape(v, lp.pulse_rise_time, lp.pulse_duration, lp.duration)
    return np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p))])


def incident_table(deck) -> np.ndarray:
    """BAR_COUPLED table (time, F_I) of the bar-coupled mode."""
    lp = deck.loading
    if lp.incident_strain_file:
        return measured_incident(deck)
    bar = bar_properties(deck)
    amp = lp.strain_rate * deck.specimen.height / (2.0 * bar["celerity"])
    eps = pulse_shape(amp, lp.pulse_rise_time, lp.pulse_duration, lp.duration)
    return np.column_stack([eps[:, 0], bar["rigidity"] * eps[:, 1]])


def measured_incident(deck) -> np.ndarray:
    """The table (time, F_I = E_B S_B eps_i) of ``loading.incident_strain_file`` (checked)."""
    lp = deck.loading
    eps = read_table_csv(lp.incident_strain_file, INCIDENT_COLUMNS,
                         "loading.incident_strain_file", lp.duration)
    return np.column_stack([eps[:, 0], bar_properties(deck)["rigidity"] * eps[:, 1]])


def validate_inputs(deck) -> None:
    """Check everything of a hopkinson deck that the schema cannot: the input files, the key
    combinations.  Raises DeckError; cheap (reads the CSV files only)."""
    lp = deck.loading
    problems = []
    if lp.bars and lp.velocity_file:
        problems.append(Problem("loading.velocity_file", "prescribes the face velocities, but "
                                "loading.bars = true computes them from the bars; remove it or "
                                "set loading.bars = false"))
    if not lp.bars and lp.incident_strain_file:
        problems.append(Problem("loading.incident_strain_file", "applies only to "
                                "loading.bars = true; remove it or set loading.bars = true"))
    if 0 < lp.pulse_duration < 2.0 * lp.pulse_rise_time and not (
            lp.velocity_file if not lp.bars else lp.incident_strain_file):
        problems.append(Problem("loading.pulse_duration", f"{lp.pulse_duration:g} s is shorter "
                                f"than rise + fall (2 x loading.pulse_rise_time = "
                                f"{2 * lp.pulse_rise_time:g} s); expected 0 (the whole run) or "
                                f">= {2 * lp.pulse_rise_time:g} s"))
    if problems:
        raise DeckError(problems)
    if lp.bars:
        incident_table(deck)
    else:
        velocity_table(deck)


# --------------------------------------------------------------------------------------------
# the programme

class Timed(Programme):
    """A dynamic programme that runs for ``loading.duration`` (hopkinson, spalling)."""

    quasistatic = False

    @classmethod
    def physical_duration(cls, deck) -> float:
        return deck.loading.duration

    def update(self, row: dict) -> str:
        if row["time_s"] >= self.deck.loading.duration - 0.5 * self.sim.dt:
            return f"loading.duration = {self.deck.loading.duration:g} s reached"
        return ""

    def progress(self, row: dict) -> float:
        return min(1.0, row["time_s"] / self.deck.loading.duration)


class Hopkinson(Timed):
    name = "hopkinson"
    keys = KEYS
    strength_name = "dynamic compressive strength"
    figures = ("forces", "energy")
    figure_columns = {"forces": ("force_input_N", "force_output_N", "time_s", "links_broken",
                                 "strain", "stress_Pa", "broken_fraction"),
                      "waves": ("eps_incident", "eps_reflected", "eps_transmitted", "time_s")}
    rules_doc = (f"- Hopkinson (synthetic pulse): the face speed `strain_rate x height` at most "
                 f"{DYNAMIC_SPEED:.0%} of the elastic wave speed; `pulse_rise_time` at most "
                 "`duration`; `run.mass_scaling` 1 (the true inertia); `bar_*` need `bars = "
                 "true`, `pulse_rise_time` and `pulse_duration` the synthetic pulse (no "
                 "measured file).",)

    @classmethod
    def validate_inputs(cls, deck) -> None:
        validate_inputs(deck)

    @classmethod
    def physics(cls, deck) -> list[Problem]:
        """The face speed against the wave speed, the pulse's rise against the run."""
        out = super().physics(deck)
        ld = deck.loading
        wave = wave_speed(deck)
        speed = ld.strain_rate * deck.specimen.height
        synthetic = not (ld.incident_strain_file if ld.bars else ld.velocity_file)
        if synthetic and speed > DYNAMIC_SPEED * wave:
            out.append(Problem("loading.strain_rate", f"{g3(ld.strain_rate)} 1/s moves the face "
                               f"at {g3(speed)} m/s (strain_rate x height), above "
                               f"{DYNAMIC_SPEED:.0%} of the elastic wave speed sqrt(E/rho) = "
                               f"{g3(wave)} m/s; expected at most "
                               f"{g3(DYNAMIC_SPEED * wave / deck.specimen.height)} 1/s"))
        if synthetic and ld.pulse_rise_time > ld.duration:
            out.append(Problem("loading.pulse_rise_time", f"{g3(ld.pulse_rise_time)} s is longer "
                               f"than the run (loading.duration = {g3(ld.duration)} s): the "
                               f"pulse never reaches its rate; expected at most "
                               f"{g3(ld.duration)} s"))
        return out

    @classmethod
    def needs(cls, deck) -> dict[str, tuple[bool, str]]:
        ld = deck.loading
        synthetic = not (ld.incident_strain_file if ld.bars else ld.velocity_file)
        bars = (ld.bars, "loading.bars = true")
        pulse = (synthetic, "no measured file (the synthetic pulse)")
        return {"bar_young_modulus": bars, "bar_density": bars, "bar_diameter": bars,
                "pulse_rise_time": pulse, "pulse_duration": pulse}

    @classmethod
    def figures_for(cls, res: dict, control, history: dict) -> list[str]:
        return super().figures_for(res, control, history) + (
            ["waves"] if "eps_incident" in history else [])  # bar-coupled

    @classmethod
    def draw_figure(cls, name: str, plt, history: dict, run_dir, res: dict) -> list[str]:
        from sdec_cli.programmes import hopkinson_figures

        return hopkinson_figures.draw(name, plt, history, run_dir, res)

    @classmethod
    def from_history(cls, history: dict) -> bool:
        return "force_input_N" in history

    def __init__(self, deck, sim, spec):
        from sdec_cli.specimen.geometry import specimen_section

        validate_inputs(deck)
        super().__init__(deck, sim, spec)
        self.height = float(spec.height)
        self.section = specimen_section(spec)
        self.bars = bool(deck.loading.bars)
        e = sim.state.elements
        n0, n1 = sim.n_spec, sim.n_spec + sim.n_bottom
        self.bottom_z0 = float(e.pos0[n0:n1, 2].mean())
        self.top_z0 = float(e.pos0[n1:, 2].mean())
        self.breakable = max(int(np.sum(sim.state.links.breakable)), 1)
        self.columns = COLUMNS + (BAR_COLUMNS if self.bars else ())
        if self.bars:
            self.bar = bar_properties(deck)
            self.table = incident_table(deck)
            z = self.bar["impedance"]
            sim.set_table(self.table)
            sim.bar_input(BOTTOM, z, 1)  # table column 1: F_I
            sim.bar_output(TOP, z)
        else:
            self.bar = None
            self.table = velocity_table(deck)
            sim.set_table(self.table)
            sim.follow_table(BOTTOM, 1)  # columns: time, v_input, v_output
            sim.follow_table(TOP, 2)

    def incident_force(self, t: float) -> float:
        return float(np.interp(t, self.table[:, 0], self.table[:, 1])) if self.bars else 0.0

    def observe(self) -> dict:
        from sdec_cli.observables import balance_row

        sim = self.sim
        st = sim.state
        e = st.elements
        n0, n1 = sim.n_spec, sim.n_spec + sim.n_bottom
        bot_dz = float(e.pos[n0:n1, 2].mean()) - self.bottom_z0
        top_dz = float(e.pos[n1:, 2].mean()) - self.top_z0
        f_in = -float(sim.group_force(BOTTOM)[2])
        f_out = float(sim.group_force(TOP)[2])
        v_in = sim.group_speed(BOTTOM)
        v_out = sim.group_speed(TOP)
        row = dict(
            time_s=st.clock.time, step=st.clock.step, v_input_m_per_s=v_in,
            v_output_m_per_s=v_out, force_input_N=f_in, force_output_N=f_out,
            strain_rate_per_s=(v_out - v_in) / self.height,
            stress_Pa=(f_in + f_out) / (2.0 * self.section),
            strain=(top_dz - bot_dz) / self.height)
        row.update(balance_row(sim))
        row["broken_fraction"] = row["links_broken"] / self.breakable
        row["face_force_ratio"] = f_out / f_in if f_in != 0.0 else 0.0
        if self.bars:
            f_i = self.incident_force(st.clock.time)
            es = self.bar["rigidity"]
            row.update(force_incident_N=f_i, eps_incident=f_i / es,
                       eps_reflected=(f_in - f_i) / es, eps_transmitted=f_out / es)
        return row

    def status(self, row: dict) -> str:
        return (f"t {row['time_s'] * 1e6:7.2f} us  stress {row['stress_Pa'] / 1e6:8.3f} MPa  "
                f"F_in {row['force_input_N'] / 1e3:8.2f} kN  F_out "
                f"{row['force_output_N'] / 1e3:8.2f} kN  broken {row['links_broken']}")

    def summary(self, rows: list[dict]) -> dict:
        return summarise(rows, self.height, self.section, self.deck, self.bar, self.stop_reason)


def summarise(rows, height, section, deck, bar=None, stop_reason="") -> dict:
    """The [result] table: peak (apparent dynamic strength), rates, equilibrium, damage."""
    out: dict = {"programme": "hopkinson",
                 "mode": "bar-coupled" if bar else "prescribed velocities",
                 "sign_convention": "stress_Pa and face forces compression-positive (eq. 27); "
                                    "strain and strain_rate_per_s of history.csv "
                                    "compression-negative (eq. 26); the summary gives "
                                    "magnitudes",
                 "specimen_length_m": height, "specimen_section_m2": section,
                 "target_strain_rate_per_s": deck.loading.strain_rate}
    if bar:
        out["bar_impedance_kg_per_s"] = bar["impedance"]
        out["bar_celerity_m_per_s"] = bar["celerity"]
    if len(rows) < 2:
        out["stop_reason"] = stop_reason
        return out
    t = np.array([r["time_s"] for r in rows])
    stress = np.array([r["stress_Pa"] for r in rows])
    strain = -np.array([r["strain"] for r in rows])
    rate = -np.array([r["strain_rate_per_s"] for r in rows])
    f_in = np.array([r["force_input_N"] for r in rows])
    f_out = np.array([r["force_output_N"] for r in rows])
    broken = np.array([r["broken_fraction"] for r in rows])
    ipk = int(np.argmax(stress))
    peak = float(stress[ipk])
    pk = rows[ipk]
    out.update(peak_stress_Pa=peak, strain_at_peak=float(strain[ipk]),
               peak_time_s=float(t[ipk]),
               mean_strain_rate_before_peak_per_s=float(strain[ipk] / t[ipk]) if t[ipk] > 0
               else 0.0,
               strain_rate_at_peak_per_s=float(rate[ipk]),
               force_input_at_peak_N=float(f_in[ipk]), force_output_at_peak_N=float(f_out[ipk]),
               face_force_ratio_at_peak=float(pk["face_force_ratio"]),
               broken_fraction_at_peak=float(broken[ipk]),
               broken_links_at_peak=int(pk["links_broken"]))
    # equilibrium on the rising branch: mean F_output / F_input between 50 % and 100 % of the peak
    rise = np.arange(ipk + 1)
    sel = rise[stress[rise] >= 0.5 * peak]
    if len(sel) and peak > 0:
        out["face_force_ratio_mean_50_to_100_of_peak"] = float(
            np.mean(f_out[sel] / np.where(f_in[sel] != 0, f_in[sel], np.nan)))
    # dynamic modulus: slope of eqs. 26-27 stress-strain over 10-40 % of the peak (Fig. 13)
    sel = rise[(stress[rise] >= 0.1 * peak) & (stress[rise] <= 0.4 * peak)]
    if len(sel) >= 3 and np.ptp(strain[sel]) > 0:
        out["young_modulus_10_40_of_peak_Pa"] = portable.slope(strain[sel], stress[sel])
    # damage at given stresses on the rising branch (the paper's Fig. 16 compares 50 MPa)
    levels, fracs = [], []
    for s in STRESS_LEVELS_PA:
        hit = rise[stress[rise] >= s]
        if not len(hit):
            break
        levels.append(s)
        fracs.append(float(broken[hit[0]]))
    out["stress_levels_Pa"] = levels
    out["broken_fraction_at_stress_levels"] = fracs
    out.update(wave_measure(t, f_in, f_out, height, deck))
    er = rows[-1]
    out["final_energy_error"] = float(er["energy_error"])
    out["final_broken_fraction"] = float(er["broken_fraction"])
    out["stop_reason"] = stop_reason
    return out


WAVE_RESOLUTION = 5  # history rows at least per transit time for the wave speed to be told


def wave_measure(t, f_in, f_out, height, deck) -> dict:
    """:func:`wave_arrival`, or a NaN speed with the reason when the history rows are too far
    apart to time a transit of height / sqrt(E / rho)."""
    transit = height / math.sqrt(deck.material.young_modulus / deck.material.density)
    interval = float(np.median(np.diff(t))) if len(t) > 1 else math.inf
    if interval > transit / WAVE_RESOLUTION:
        nan = float("nan")
        return {"wave_transit_time_s": nan, "wave_speed_m_per_s": nan,
                "wave_speed_note": f"not measured: the history interval {interval:.3g} s "
                f"(output.history_every x time step) is longer than 1/{WAVE_RESOLUTION} of the "
                f"transit time {transit:.3g} s (height / sqrt(E/rho)); lower "
                "output.history_every to measure it"}
    return wave_arrival(t, f_in, f_out, height)


def wave_arrival(t, f_in, f_out, height, levels=(0.1, 0.3)) -> dict:
    """Transit time of the compression front through the specimen, and l_s over it.

    The rising front of each face force is extrapolated to zero force (its "foot") through its
    first crossings of ``levels`` x max(F_input); speed = l_s / (foot_output - foot_input).  For
    a linear rise the foot does not depend on the amplitude (the output face sees a multiple of
    the input front: 2 on a rigid face, 2 Z_B / (Z_B + Z_s) on a bar).  An estimate: the
    discrete medium disperses the front; tests compare it with sqrt(E / rho) within 10 %.
    """
    if len(t) < 4:
        return {}
    fmax = float(np.max(f_in))
    if not fmax > 0:
        return {}

    def foot(f):
        times = []
        for lev in levels:
            thr = lev * fmax
            hit = np.flatnonzero(f >= thr)
            if not len(hit) or hit[0] == 0:
                return None
            i = int(hit[0])
            times.append(t[i - 1] + (thr - f[i - 1]) / (f[i] - f[i - 1]) * (t[i] - t[i - 1]))
        (t1, t2), (l1, l2) = times, levels
        if t2 <= t1:
            return t1
        return t1 - l1 * (t2 - t1) / (l2 - l1)

    t_in, t_out = foot(np.asarray(f_in)), foot(np.asarray(f_out))
    if t_in is None or t_out is None or t_out <= t_in:
        return {}
    return {"wave_transit_time_s": float(t_out - t_in),
            "wave_speed_m_per_s": float(height / (t_out - t_in)),
            "wave_front_levels_of_max_force_input": list(levels)}
