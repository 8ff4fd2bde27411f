"""The spalling test: dynamic tension by a compressive pulse reflected at a free face
(docs/spalling.md).

An elastic input bar (the bar coupling of the Hopkinson programme: the bottom platen is its
face, ``V = (2 F_I - F_input) / Z_B`` every step) sends a compressive pulse into a long
cylinder whose other face (z = height) is free: :meth:`Spalling.prepare_packing` removes the
top platen.  The pulse reflects at the free face as tension; where the reflected tension
overtakes the pulse's tail it exceeds the strength and the specimen breaks (a spall plane).

The incident pulse is a triangle of bar stress ``pulse_stress`` (compression positive): a
linear rise over ``pulse_rise_time``, then a linear fall to 0 at ``pulse_duration``; or a
measured ``incident_strain_file`` (the Hopkinson programme's CSV).  The fall sets the rate of
the reflected tension: ``sigma_s / (E t_fall)``, sigma_s the stress the pulse carries in the
specimen.

Recorded every history row: the incident and the face stress of the input bar, the face
velocity, the **rear-face velocity** (mean axial velocity of the specimen elements within one
mean radius of the free face), and on planes across the axis every mean element diameter the
axial stress, from the momentum of the part beyond each plane (``sigma S = -dP/dt``: nothing
else acts on it), and the strain rate (the mean velocities of the slabs on either side of the
plane): the largest tension, its depth from the rear face and the strain rate there.

Summary (:func:`summarise`): the wave speed C_0 from the pulse's travel to the rear face
(half height to half height; sqrt(E/rho) of the deck when it cannot be timed), the pull-back
velocity and Novikov's spall strength ``0.5 rho C_0 dv_pb``, the spall planes from the cracks
(planes that at least half the links across them broke), the tension measured at the first
one and its strain rate, the fragments (sets of elements still linked).
"""

from __future__ import annotations

import numpy as np

from sdec_cli import portable
from sdec_cli.errors import Problem, g3
from sdec_cli.programmes.base import DAMPING, Key, three, wave_speed
from sdec_cli.programmes.hopkinson import (DYNAMIC_SPEED, KEYS as HOPKINSON, Timed,
                                           bar_properties, measured_incident)
from sdec_cli.state import BOTTOM, TOP

MIN_SLENDERNESS = 2.0  # height / diameter: a 1-D wave needs a long specimen
ROW_RESOLUTION = 5  # history rows at least per rise, per fall and per transit time
REBOUND = 0.05  # a rise of the rear velocity by this share of its peak ends the pull-back
MIN_FALL = 1.5  # pulse_duration over the rise at least: a fall of half the rise
THROUGH_CRACK = 0.5  # a spall plane: at least this share of the links across it broke
MAX_SERIES = 20000  # rows of the planes' tension kept for the summary (and the checkpoint)
SHOULDER = 0.4  # the fall of the rear velocity ends where its slope is this share of the steepest
FALLING = 0.2  # the fall has begun once it is this steep against the rise (not a plateau's ripple)
FLOOR = 0.2  # a spall signal: the fall ends above this share of the peak (else the pulse ended)
MERGE = 2.0  # cracked planes closer than this many mean element diameters are one spall plane
FRAGMENT_SHARE = 0.01  # a fragment holds at least this share of the specimen's mass

COLUMNS = ("time_s", "step", "incident_stress_Pa", "bar_stress_Pa", "v_input_m_per_s",
           "force_input_N", "rear_velocity_m_per_s", "max_tension_Pa", "max_tension_depth_m",
           "strain_rate_at_max_tension_per_s", "kinetic_J", "elastic_J", "external_work_J",
           "damping_J", "slip_J", "softening_J", "rupture_J", "compaction_J", "energy_error",
           "links_intact", "links_softening", "links_broken", "broken_fraction",
           "contacts_touching")

KEYS = {
    "damping": DAMPING,
    "duration": HOPKINSON["duration"],
    "pulse_stress": Key(float, 20e6, "amplitude of the synthetic incident pulse (spalling): "
                        "the compressive stress it carries in the input bar", "Pa", gt=0,
                        le=1e10),
    "pulse_rise_time": HOPKINSON["pulse_rise_time"],
    "pulse_duration": HOPKINSON["pulse_duration"],
    "bar_young_modulus": HOPKINSON["bar_young_modulus"],
    "bar_density": HOPKINSON["bar_density"],
    "bar_diameter": HOPKINSON["bar_diameter"],
    "incident_strain_file": HOPKINSON["incident_strain_file"],
}


# --------------------------------------------------------------------------------------------
# the pulse and the impedances (deck side: no build)

def impedances(deck) -> tuple[float, float]:
    """(Z_B of the bar, Z_s = rho C S of the specimen with the deck's E), kg/s."""
    from sdec_cli.specimen.geometry import specimen_section

    zs = deck.material.density * wave_speed(deck) * specimen_section(deck.specimen)
    return bar_properties(deck)["impedance"], zs


def face_speed(deck) -> float:
    """The bar face's speed under the synthetic pulse's plateau before any reflection comes
    back: 2 F_I / (Z_B + Z_s), m/s (the particle velocity of the pulse in the specimen)."""
    bar = bar_properties(deck)
    zb, zs = impedances(deck)
    return 2.0 * deck.loading.pulse_stress * bar["section"] / (zb + zs)


def incident_table(deck) -> np.ndarray:
    """The BAR_COUPLED table (time, F_I): the synthetic pulse or the measured strain file."""
    lp = deck.loading
    if lp.incident_strain_file:
        return measured_incident(deck)
    bar = bar_properties(deck)
    p = pulse_points(lp.pulse_stress, lp.pulse_rise_time, lp.pulse_duration, lp.duration)
    return np.column_stack([p[:, 0], bar["section"] * p[:, 1]])


def pulse_points(amplitude: float, rise: float, length: float, duration: float) -> np.ndarray:
    """(time, stress) of the synthetic pulse: a linear rise over ``rise`` to ``amplitude``,
    then a linear fall to 0 at ``length`` (> rise), then 0: the fall sets the rate of the
    reflected tension."""
    end = 2.0 * max(duration, length) + 1.0
    return np.array([(0.0, 0.0), (rise, amplitude), (length, 0.0), (end, 0.0)])


def fall_time(deck) -> float:
    """The synthetic pulse's fall, s."""
    return deck.loading.pulse_duration - deck.loading.pulse_rise_time


def malvar_ross_dif(rate: float, compressive_strength: float = 50e6) -> float:
    """Malvar & Ross (1998): the dynamic increase factor of the tensile strength at a strain
    rate (1/s) for a compressive strength f'_c (Pa): delta = 1 / (1 + 8 f'_c / 10 MPa),
    (rate / 1e-6)^delta up to 1 1/s, beta (rate / 1e-6)^(1/3) above, log10 beta = 6 delta - 2."""
    delta = 1.0 / (1.0 + 8.0 * compressive_strength / 10e6)
    ratio = rate / 1e-6
    if rate <= 1.0:
        return portable.pow_(ratio, delta)
    return portable.pow_(10.0, 6.0 * delta - 2.0) * portable.cbrt_(ratio)


def mc2010_dif(rate: float) -> float:
    """fib Model Code 2010 (5.1-110): f_ctm,imp / f_ctm = (rate / 1e-6)^0.018 up to 10 1/s,
    0.0062 (rate / 1e-6)^(1/3) above."""
    ratio = rate / 1e-6
    return portable.pow_(ratio, 0.018) if rate <= 10.0 else 0.0062 * portable.cbrt_(ratio)


# --------------------------------------------------------------------------------------------
# the programme

class Spalling(Timed):
    name = "spalling"
    keys = KEYS
    platens = ("bottom",)  # the rear face is free
    columns = COLUMNS
    figures = ("rear_velocity", "energy")
    figure_columns = {"rear_velocity": ("rear_velocity_m_per_s", "time_s", "v_input_m_per_s",
                                        "incident_stress_Pa", "bar_stress_Pa",
                                        "max_tension_Pa")}
    rules_doc = ("- Spalling: a cylinder at least "
                 f"{MIN_SLENDERNESS:g} diameters long; the synthetic pulse a triangle "
                 f"(`pulse_duration` over {MIN_FALL:g} x `pulse_rise_time`, 0 refused: a step "
                 "never reflects as tension) whose peak moves the bar face at most "
                 f"{DYNAMIC_SPEED:.0%} of sqrt(E/rho); `duration` at least the pulse and two "
                 "transits of the specimen; a history row at least every "
                 f"1/{ROW_RESOLUTION} of the rise, of the fall and of the transit; "
                 "`run.mass_scaling` 1; `pulse_*` need no `incident_strain_file`.",)

    @classmethod
    def validate_inputs(cls, deck) -> None:
        if deck.loading.incident_strain_file:
            incident_table(deck)

    @classmethod
    def physics(cls, deck) -> list[Problem]:
        out = super().physics(deck)
        sp, ld = deck.specimen, deck.loading
        if sp.shape != "cylinder":
            return out + [Problem("specimen.shape", f'"{sp.shape}": the spalling test loads a '
                                  'cylinder along its axis; expected "cylinder"')]
        if sp.height < MIN_SLENDERNESS * sp.diameter:
            out.append(Problem("specimen.height", f"{g3(sp.height)} m is "
                               f"{g3(sp.height / sp.diameter)} diameters: the spalling test "
                               "needs a long specimen (a one-dimensional wave); expected at "
                               f"least {g3(MIN_SLENDERNESS * sp.diameter)} m "
                               f"({MIN_SLENDERNESS:g} x specimen.diameter)"))
        transit = sp.height / wave_speed(deck)
        pulse = 0.0
        if not ld.incident_strain_file:
            pulse = ld.pulse_duration
            if ld.pulse_duration <= MIN_FALL * ld.pulse_rise_time:
                what = ("0 is a step that never ends: it reflects at the free face without "
                        "tension" if ld.pulse_duration == 0 else
                        f"{g3(ld.pulse_duration)} s leaves a fall of "
                        f"{g3(max(ld.pulse_duration - ld.pulse_rise_time, 0.0))} s after the "
                        f"rise (loading.pulse_rise_time = {g3(ld.pulse_rise_time)} s), under "
                        "half the rise")
                out.append(Problem("loading.pulse_duration", f"{what}; expected more than "
                                   f"{g3(MIN_FALL * ld.pulse_rise_time)} s ({MIN_FALL:g} x "
                                   "loading.pulse_rise_time: the fall makes the tension)"))
            speed = face_speed(deck)
            if speed > DYNAMIC_SPEED * wave_speed(deck):
                room = DYNAMIC_SPEED * wave_speed(deck) / speed
                out.append(Problem("loading.pulse_stress", f"{g3(ld.pulse_stress)} Pa moves "
                                   f"the bar face at {g3(speed)} m/s, above "
                                   f"{DYNAMIC_SPEED:.0%} of the elastic wave speed sqrt(E/rho) "
                                   f"= {g3(wave_speed(deck))} m/s; expected at most "
                                   f"{g3(room * ld.pulse_stress)} Pa"))
        need = pulse + 2.0 * transit
        if ld.duration < need:
            out.append(Problem("loading.duration", f"{g3(ld.duration)} s ends before the "
                               "reflected tension has crossed the specimen (the pulse "
                               f"{g3(pulse)} s and two transits of {g3(transit)} s at "
                               f"sqrt(E/rho)); expected at least {g3(need)} s"))
        return out

    @classmethod
    def needs(cls, deck) -> dict[str, tuple[bool, str]]:
        pulse = (not deck.loading.incident_strain_file,
                 "no loading.incident_strain_file (the synthetic pulse)")
        return {"pulse_stress": pulse, "pulse_rise_time": pulse, "pulse_duration": pulse}

    @classmethod
    def check_built(cls, deck, dt: float) -> list[Problem]:
        """A history row often enough to time the front and follow the pull-back."""
        ld, every = deck.loading, deck.output.history_every
        span = deck.specimen.height / wave_speed(deck)
        what = "the transit of the specimen at sqrt(E/rho)"
        if not ld.incident_strain_file and min(ld.pulse_rise_time, fall_time(deck)) < span:
            span = min(ld.pulse_rise_time, fall_time(deck))
            what = "the pulse's rise time" if span == ld.pulse_rise_time else "its fall time"
        most = int(span / (ROW_RESOLUTION * dt))
        if every > most:
            return [Problem("output.history_every", f"{every} steps of {g3(dt)} s give a row "
                            f"every {g3(every * dt)} s, more than 1/{ROW_RESOLUTION} of {what} "
                            f"({g3(span)} s): the front and the pull-back cannot be timed; "
                            f"expected at most {max(1, most)}")]
        return []

    @classmethod
    def prepare_packing(cls, deck, packing):
        """The deck's cylinder without its top platen: the rear face is free."""
        import dataclasses

        keep = packing.group != TOP
        return dataclasses.replace(
            packing, pos=np.ascontiguousarray(packing.pos[keep]), radius=packing.radius[keep],
            group=packing.group[keep],
            quality=dict(packing.quality, platen_elements=int(np.sum(packing.group == BOTTOM))))

    @classmethod
    def result_lines(cls, res: dict) -> list[str]:
        return [result_line(res)] if "peak_rear_velocity_m_per_s" in res else []

    @classmethod
    def draw_figure(cls, name: str, plt, history: dict, run_dir, res: dict) -> list[str]:
        return [draw_rear_velocity(plt, history, run_dir, res)]

    @classmethod
    def from_history(cls, history: dict) -> bool:
        return "rear_velocity_m_per_s" in history

    # ---- run side -----------------------------------------------------------------------------
    def __init__(self, deck, sim, spec):
        from sdec_cli.specimen.geometry import specimen_section

        super().__init__(deck, sim, spec)
        self.height = float(spec.height)
        self.section = specimen_section(spec)
        self.bar = bar_properties(deck)
        self.table = incident_table(deck)
        sim.set_table(self.table)
        sim.bar_input(BOTTOM, self.bar["impedance"], 1)  # table column 1: F_I
        e = sim.state.elements
        n = sim.n_spec
        z0, r = e.pos0[:n, 2], e.radius[:n]
        self.r_mean = float(r.mean())
        self.rear = np.flatnonzero(z0 + r >= self.height - self.r_mean)
        self.breakable = max(int(np.sum(sim.state.links.breakable)), 1)
        # planes across the axis, one mean element diameter apart; the elements sorted by z
        w = 2.0 * self.r_mean
        self.planes = np.arange(w, self.height - 0.5 * w, w)
        self.order = np.argsort(z0, kind="stable")
        zs = z0[self.order]
        self.cut = np.searchsorted(zs, self.planes)
        self.cut_lo = np.searchsorted(zs, self.planes - w)
        self.cut_hi = np.searchsorted(zs, self.planes + w)
        self.slab = w
        self.momentum = np.zeros(len(self.planes))  # of the part beyond each plane, last row
        self.last_time = 0.0
        self.started = False
        self.series: list[list[float]] = []  # (time, tension at each plane) of every row

    def _planes(self) -> tuple[np.ndarray, np.ndarray]:
        """(momentum of the part beyond each plane, strain rate across each plane)."""
        sim = self.sim
        e = sim.state.elements
        n = sim.n_spec
        vz = e.vel[:n, 2][self.order]
        beyond = np.cumsum((e.mass[:n][self.order] * vz)[::-1])[::-1]
        momentum = np.where(self.cut < n, beyond[np.minimum(self.cut, n - 1)], 0.0)
        run = np.concatenate([[0.0], np.cumsum(vz)])
        below = (run[self.cut] - run[self.cut_lo]) / np.maximum(self.cut - self.cut_lo, 1)
        above = (run[self.cut_hi] - run[self.cut]) / np.maximum(self.cut_hi - self.cut, 1)
        return momentum, (above - below) / self.slab

    def observe(self) -> dict:
        from sdec_cli.observables import balance_row

        sim = self.sim
        st = sim.state
        t = st.clock.time
        f_in = -float(sim.group_force(BOTTOM)[2])
        f_i = float(np.interp(t, self.table[:, 0], self.table[:, 1]))
        momentum, rate = self._planes()
        tension = np.zeros(len(self.planes))
        if self.started and t > self.last_time:
            tension = -(momentum - self.momentum) / ((t - self.last_time) * self.section)
            if len(self.series) < MAX_SERIES:
                self.series.append([t] + tension.tolist())
        self.momentum, self.last_time, self.started = momentum, t, True
        k = int(np.argmax(tension)) if len(tension) else 0
        row = dict(time_s=t, step=st.clock.step, incident_stress_Pa=f_i / self.bar["section"],
                   bar_stress_Pa=f_in / self.bar["section"],
                   v_input_m_per_s=sim.group_speed(BOTTOM), force_input_N=f_in,
                   rear_velocity_m_per_s=float(st.elements.vel[self.rear, 2].mean()),
                   max_tension_Pa=float(tension[k]) if len(tension) else 0.0,
                   max_tension_depth_m=(self.height - float(self.planes[k])
                                        if len(tension) else 0.0),
                   strain_rate_at_max_tension_per_s=float(rate[k]) if len(rate) else 0.0)
        row.update(balance_row(sim))
        row["broken_fraction"] = row["links_broken"] / self.breakable
        return {c: row[c] for c in COLUMNS}

    def status(self, row: dict) -> str:
        return (f"t {row['time_s'] * 1e6:7.2f} us  bar {row['bar_stress_Pa'] / 1e6:7.2f} MPa  "
                f"rear {row['rear_velocity_m_per_s']:7.3f} m/s  tension "
                f"{row['max_tension_Pa'] / 1e6:6.2f} MPa  broken {row['links_broken']}")

    def get_state(self) -> dict:
        return {"momentum": self.momentum.tolist(), "last_time": self.last_time,
                "started": self.started, "series": self.series}

    def set_state(self, state: dict) -> None:
        self.momentum = np.asarray(state["momentum"], dtype=np.float64)
        self.last_time, self.started = float(state["last_time"]), bool(state["started"])
        self.series = [list(map(float, r)) for r in state["series"]]

    def summary(self, rows: list[dict]) -> dict:
        series = np.array(self.series, dtype=np.float64).reshape(-1, len(self.planes) + 1)
        planes = {"depth": self.height - self.planes, "time": series[:, 0],
                  "tension": series[:, 1:]}
        return summarise(rows, self.deck, self.sim, self.rear, planes, self.stop_reason)


# --------------------------------------------------------------------------------------------
# the summary

def pull_back(t: np.ndarray, v: np.ndarray, window: int = 1) -> dict:
    """The rear velocity's peak, then the end of its fall: a minimum (the lowest value before
    it rises again by REBOUND of the peak) or a shoulder (where the slope over ``window`` rows
    either side has come back to SHOULDER of the steepest fall, once that fall was FALLING of
    the steepest rise), whichever comes first.  The
    spall signal; none if the fall ends below FLOOR of the peak: the
    pulse went by whole (``spall_signal`` false)."""
    i = int(np.argmax(v))
    peak = float(v[i])
    out = {"peak_rear_velocity_m_per_s": peak, "peak_rear_velocity_time_s": float(t[i])}

    def slope(j):
        a, b = max(j - window, 0), min(j + window, len(v) - 1)
        return (v[b] - v[a]) / (t[b] - t[a]) if t[b] > t[a] else 0.0

    rise = max((slope(j) for j in range(i + 1)), default=0.0)
    low, j_low, steepest, kind = peak, i, 0.0, ""
    for j in range(i, len(v)):
        if v[j] < low:
            low, j_low = float(v[j]), j
        if v[j] > low + REBOUND * peak:
            kind = "minimum"
            break
        now = slope(j)
        steepest = min(steepest, now)
        if steepest < -FALLING * rise and now > SHOULDER * steepest and j > i + window:
            low, j_low, kind = float(v[j]), j, "minimum" if now >= 0 else "shoulder"
            break
    out.update(pull_back_velocity_m_per_s=peak - low, pull_back_time_s=float(t[j_low]),
               pull_back_end=kind or "end of the run",
               spall_signal=bool(kind) and low > FLOOR * peak)
    return out


def plane_rate(t: np.ndarray, tension: np.ndarray, young: float) -> dict:
    """The peak tension at a plane, its time, and the strain rate of its rise: 0.8 of the
    peak over the time from 10 % to 90 % of it, over E."""
    k = int(np.argmax(tension))
    peak = float(tension[k])
    out = {"spall_plane_stress_Pa": peak, "spall_plane_stress_time_s": float(t[k])}
    if peak > 0:
        t10 = t[int(np.flatnonzero(tension[:k + 1] >= 0.1 * peak)[0])]
        t90 = t[int(np.flatnonzero(tension[:k + 1] >= 0.9 * peak)[0])]
        out["spall_plane_strain_rate_per_s"] = (0.8 * peak / (young * (t90 - t10))
                                                if t90 > t10 else 0.0)
    return out


def slope_window(t: np.ndarray, v: np.ndarray) -> int:
    """Rows either side for the slope of the rear velocity: a quarter of its rise from 10 %
    of its peak to the peak (the pulse's rise, as the specimen dispersed it)."""
    i = int(np.argmax(v))
    start = int(np.flatnonzero(v[:i + 1] >= 0.1 * v[i])[0]) if v[i] > 0 else i
    return max(1, (i - start) // 4)


def half_height_delay(t: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The time from the first crossing of half its peak by ``a`` to the same by ``b`` (linear
    interpolation), or 0 when either never rises: the half height of a dispersed front travels
    at the bar speed, its foot faster."""
    times = []
    for v in (a, b):
        level = 0.5 * float(np.max(v))
        hit = np.flatnonzero(v >= level)
        if not level > 0 or not len(hit) or hit[0] == 0:
            return 0.0
        k = int(hit[0])
        times.append(t[k - 1] + (level - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1]))
    return max(0.0, float(times[1] - times[0]))


def crossing_share(zi: np.ndarray, zj: np.ndarray, broken: np.ndarray,
                   planes: np.ndarray) -> np.ndarray:
    """The share of the links across each plane z (one end below, one above) that broke."""
    lo, hi = np.minimum(zi, zj), np.maximum(zi, zj)
    out = np.zeros(len(planes))
    for k, z in enumerate(planes):
        across = (lo < z) & (hi > z)
        total = int(np.sum(across))
        out[k] = float(np.sum(broken & across)) / total if total else 0.0
    return out


def spall_planes(sim, height: float, r_mean: float) -> list[dict]:
    """The planes across the axis that at least THROUGH_CRACK of their links broke, each the
    sharpest of a run of such planes (a meandering crack): its depth from the rear face, the
    share and the median time its links broke, earliest first."""
    from sdec_cli.state import SPECIMEN

    lk, e = sim.state.links, sim.state.elements
    g = e.group
    inside = (g[lk.i] == SPECIMEN) & (g[lk.j] == SPECIMEN)
    zi, zj = e.pos0[lk.i[inside], 2], e.pos0[lk.j[inside], 2]
    step = lk.broken_step[inside]
    broken = step >= 0
    grid = np.arange(0.5 * r_mean, height, 0.5 * r_mean)
    share = crossing_share(zi, zj, broken, grid)
    found, k = [], 0
    while k < len(grid):
        if share[k] < THROUGH_CRACK:
            k += 1
            continue
        end = k  # one crack: the planes above the share, gaps under MERGE diameters included
        gap = int(MERGE * 4)  # the grid is half a mean radius
        while True:
            ahead = np.flatnonzero(share[end + 1:end + 1 + gap] >= THROUGH_CRACK)
            if not len(ahead):
                break
            end += 1 + int(ahead[-1])
        best = k + int(np.argmax(share[k:end + 1]))
        z = grid[best]
        across = (np.minimum(zi, zj) < z) & (np.maximum(zi, zj) > z) & broken
        found.append({"depth": float(height - z), "share": float(share[best]),
                      "time": float(np.median(step[across])) * sim.dt})
        k = end + 1
    return sorted(found, key=lambda p: p["time"])


def fragments(sim) -> tuple[list[float], int]:
    """The mass shares (largest first) of the sets of specimen elements still joined by
    unbroken links that hold at least FRAGMENT_SHARE of its mass, and the number of elements
    in smaller sets."""
    from sdec_cli.state import SPECIMEN

    lk, e = sim.state.links, sim.state.elements
    n = sim.n_spec
    keep = (e.group[lk.i] == SPECIMEN) & (e.group[lk.j] == SPECIMEN) & (lk.broken_step < 0)
    i, j = lk.i[keep].astype(np.int64), lk.j[keep].astype(np.int64)
    label = np.arange(n)
    while True:  # each element takes the least label of its linked neighbours, to a fixed point
        low = np.minimum(label[i], label[j])
        new = label.copy()
        np.minimum.at(new, i, low)
        np.minimum.at(new, j, low)
        new = new[new]
        if np.array_equal(new, label):
            break
        label = new
    mass = e.mass[:n]
    total = float(mass.sum())
    sets = np.bincount(label, weights=mass, minlength=n) / total
    counts = np.bincount(label, minlength=n)
    big = sets >= FRAGMENT_SHARE
    shares = sorted((float(s) for s in sets[big]), reverse=True)
    return shares, int(np.sum(counts[~big]))


def summarise(rows, deck, sim, rear, planes: dict, stop_reason="") -> dict:
    """The [result] table (see the module docstring)."""
    from sdec_cli.specimen.geometry import specimen_section

    height = float(deck.specimen.height)
    rho = float(deck.material.density)
    section = specimen_section(deck.specimen)
    bar = bar_properties(deck)
    out: dict = {"programme": "spalling",
                 "sign_convention": "bar stresses compression-positive; velocities along +z "
                                    "(from the input bar to the rear face); tension and strain "
                                    "rates tension-positive",
                 "specimen_length_m": height, "specimen_section_m2": section,
                 "rear_face_elements": int(len(rear)),
                 "bar_impedance_kg_per_s": bar["impedance"]}
    if len(rows) < 4:
        out["stop_reason"] = stop_reason
        return out
    h = {k: np.array([r[k] for r in rows], dtype=np.float64) for k in
         ("time_s", "v_input_m_per_s", "rear_velocity_m_per_s", "incident_stress_Pa",
          "energy_error")}
    t, v_rear = h["time_s"], h["rear_velocity_m_per_s"]
    transit = half_height_delay(t, h["v_input_m_per_s"], v_rear)
    if transit > 0:
        c0, source = height / transit, ("measured: the pulse's half height from the bar face "
                                        "to the rear face")
        out["wave_transit_time_s"] = transit
    else:
        c0, source = wave_speed(deck), "sqrt(E/rho) of the deck (the front could not be timed)"
    young = rho * c0 * c0
    out.update(wave_speed_m_per_s=c0, wave_speed_source=source, dynamic_young_modulus_Pa=young,
               specimen_impedance_kg_per_s=rho * c0 * section,
               incident_stress_peak_Pa=float(np.max(h["incident_stress_Pa"])))
    pb = pull_back(t, v_rear, slope_window(t, v_rear))
    out.update(pb)
    out["specimen_stress_amplitude_Pa"] = 0.5 * rho * c0 * pb["peak_rear_velocity_m_per_s"]
    lp = deck.loading
    if not lp.incident_strain_file:
        out["nominal_strain_rate_per_s"] = (pb["peak_rear_velocity_m_per_s"]
                                            / (2.0 * c0 * fall_time(deck)))
    if pb["spall_signal"]:
        sp = 0.5 * rho * c0 * pb["pull_back_velocity_m_per_s"]
        out["spall_strength_Pa"] = sp
        if not lp.incident_strain_file:  # the tension overtakes the linear fall: 2 s x / C
            out["predicted_spall_depth_m"] = (sp * c0 * fall_time(deck)
                                              / (2.0 * out["specimen_stress_amplitude_Pa"]))
    else:
        out["spall_strength_note"] = ("no pull-back: the rear velocity never rose again after "
                                      "its fall (no spall seen at the rear face)")
    r_mean = float(sim.state.elements.radius[:sim.n_spec].mean())
    found = spall_planes(sim, height, r_mean)
    out["spall_planes"] = len(found)
    out["spall_plane_depths_m"] = [p["depth"] for p in found]
    out["spall_plane_broken_shares"] = [p["share"] for p in found]
    out["spall_plane_times_s"] = [p["time"] for p in found]
    depth, tension = planes.get("depth", np.zeros(0)), planes.get("tension")
    if len(depth) and tension is not None and len(tension):
        peak = tension.max(axis=0)
        k = int(np.argmax(peak))
        out["max_tension_Pa"] = float(peak[k])
        out["max_tension_depth_m"] = float(depth[k])
        if found:
            out["spall_plane_depth_m"] = found[0]["depth"]  # the first to form
            k = int(np.argmin(np.abs(depth - found[0]["depth"])))
            out.update(plane_rate(planes["time"], tension[:, k], young))
            rate = out.get("spall_plane_strain_rate_per_s", 0.0)
            if rate > 0:  # the tests' laws at the measured rate (f'_c = 50 MPa), for comparison
                out["malvar_ross_dif_at_rate"] = malvar_ross_dif(rate)
                out["mc2010_dif_at_rate"] = mc2010_dif(rate)
    shares, loose = fragments(sim)
    shares, loose = fragments(sim)
    out.update(fragments=len(shares), fragment_mass_shares=shares, loose_elements=loose)
    last = rows[-1]
    out["final_energy_error"] = float(last["energy_error"])
    out["max_abs_energy_error"] = float(np.max(np.abs(h["energy_error"][1:])))
    out["final_broken_fraction"] = float(last["broken_fraction"])
    out["stop_reason"] = stop_reason
    return out


def result_line(res: dict) -> str:
    """``spall strength 6.12 MPa (Novikov: pull-back 0.71 m/s, C_0 3450 m/s); 1 spall plane at
    8.2 mm from the rear face, 5.40 MPa measured there at 42.1 1/s; 2 fragments``."""
    c0 = res["wave_speed_m_per_s"]
    if "spall_strength_Pa" in res:
        head = (f"spall strength {three(res['spall_strength_Pa'] / 1e6)} MPa (Novikov: "
                f"pull-back {three(res['pull_back_velocity_m_per_s'])} m/s, C_0 {three(c0)} "
                "m/s)")
    else:
        head = (f"no spall seen at the rear face (peak rear velocity "
                f"{three(res['peak_rear_velocity_m_per_s'])} m/s, no pull-back)")
    n = res.get("spall_planes", 0)
    planes = f"{n} spall plane{'s' if n != 1 else ''}"
    if n:
        planes += " at " + ", ".join(f"{three(d * 1e3)}" for d in res["spall_plane_depths_m"])
        planes += " mm from the rear face"
    if "spall_plane_stress_Pa" in res:
        planes += (f", {three(res['spall_plane_stress_Pa'] / 1e6)} MPa measured at the first at "
                   f"{three(res['spall_plane_strain_rate_per_s'])} 1/s")
    k = res.get("fragments", 0)
    return f"{head}; {planes}; {k} fragment{'s' if k != 1 else ''}"


def draw_rear_velocity(plt, h: dict, run_dir, res: dict) -> str:
    """rear_velocity.png: the rear-face and bar-face velocities against time, the pull-back
    marked; below, the bar stresses and the largest tension in the specimen."""
    from sdec_cli.io import plot

    t = [x * 1e6 for x in h["time_s"]]
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.5, 6.5), sharex=True)
    ax.plot(t, h["rear_velocity_m_per_s"], label="rear face")
    ax.plot(t, h["v_input_m_per_s"], ls="--", label="input bar face")
    if "pull_back_velocity_m_per_s" in res and "peak_rear_velocity_time_s" in res:
        vp = res["peak_rear_velocity_m_per_s"]
        ax.plot([res["peak_rear_velocity_time_s"] * 1e6, res["pull_back_time_s"] * 1e6],
                [vp, vp - res["pull_back_velocity_m_per_s"]], "kv",
                label=f"pull-back {res['pull_back_velocity_m_per_s']:.3g} m/s")
    ax.set_ylabel("axial velocity [m/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    sp = res.get("spall_strength_Pa")
    ax.set_title(f"{run_dir.name} (spalling)" + (f": Novikov {sp / 1e6:.3g} MPa" if sp else ""))
    bx.plot(t, [s / 1e6 for s in h["incident_stress_Pa"]], c="gray", ls=":",
            label="incident (bar)")
    bx.plot(t, [s / 1e6 for s in h["bar_stress_Pa"]], label="bar face")
    bx.plot(t, [s / 1e6 for s in h["max_tension_Pa"]], label="largest tension in the specimen")
    bx.set_xlabel("time [us]")
    bx.set_ylabel("stress [MPa] (bar: compression > 0)")
    bx.grid(alpha=0.3)
    bx.legend(fontsize=8)
    return plot.save_figure(fig, run_dir / "rear_velocity.png")
