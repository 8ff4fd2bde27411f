"""The servo of the uniaxial programmes: its deck keys, their rules and checks, and one small
control class per mode (``loading.control``):

* :class:`PlatenCycles` (``platen``): the platen at its nominal speed; with
  ``loading.cycle_strain`` it reverses at each strain level and reloads once the stress has
  dropped to ``cycle_unload_to`` of the stress at the reversal;
* :class:`GaugeServo` (``gauge``, tension): the axial opening over a gauge length at a
  constant rate, wherever the crack forms (crack-opening control);
* :class:`LateralServo` (``lateral``, compression): the radial strain at mid-height at a
  constant rate;
* :class:`CmodServo` (``cmod``, the notched beam): the crack-mouth opening at a constant rate,
  the feed-forward through the programme's own CMOD per load-point displacement.

The two feedback modes set the top platen's speed every ``control_every`` steps: feed-forward
from the elastic ratio of the measure to the platen displacement, plus the error over the
servo time constant, capped at ``SERVO_SPEED_LIMIT`` times the nominal speed.  A control class
also tells how far the run is towards its stop (``reached``, ``progress``).
"""

from __future__ import annotations

from sdec_cli.errors import Problem, g3
from sdec_cli.programmes.base import Key, wave_speed
from sdec_cli.state import TOP

SERVO_SPEED_LIMIT = 40.0  # |platen speed| <= this times the nominal speed under a servo
# control_rate at most this times its derived value (the servo caps the platen at
# SERVO_SPEED_LIMIT times the nominal speed)
CONTROL_RATE_FACTOR = 10.0
SERVO_STEPS = 4  # the servo sets the platen at least this many times per time constant
MAX_CYCLES = 1000  # cycle_strain at least stop_strain / MAX_CYCLES
CYCLE_STEPS = 10  # a cycle spans at least this many settings of the servo
NU_FLOOR = 0.05  # the lateral servo's Poisson's ratio at least this

# mode -> (the programme it is for, the advice for another programme)
MODES = {"gauge": "tension", "lateral": "compression", "cmod": "bending"}


def ramped(t: float, tr: float) -> float:
    """Time integral of the ramp factor min(t / tr, 1): how far a servo target moving at its
    rate after a ramp of ``tr`` seconds has gone at time t (in units of the rate)."""
    if tr > 0 and t < tr:
        return 0.5 * t * t / tr
    return t - 0.5 * tr if tr > 0 else t


def rules(deck) -> list[Problem]:
    """The servo keys' rules, whatever programme runs: a mode for another programme, cycles
    outside platen-controlled compression, a gauge longer than the specimen."""
    from sdec_cli.programmes import programme_class

    ld = deck.loading
    cls = programme_class(ld.programme)
    out = []
    if ld.control != "platen" and ld.control not in cls.controls:
        out.append(Problem("loading.control", f"\"{ld.control}\" is a {MODES[ld.control]} "
                           f"control, got programme {ld.programme!r}; expected one of "
                           + ", ".join(f'"{c}"' for c in cls.controls)))
    if ld.cycle_strain > 0 and (ld.control != "platen" or not cls.cycles):
        out.append(Problem("loading.cycle_strain", "cycles are for compression under platen "
                           f"control, got programme {ld.programme!r}, control {ld.control!r}"))
    if ld.gauge_length > deck.specimen.height:
        out.append(Problem("loading.gauge_length", f"{ld.gauge_length:g} m is longer than the "
                           f"specimen ({deck.specimen.height:g} m)"))
    return out


CONTROL = Key(str, "platen", "what the servo holds to a constant rate: platen (the platen "
              "moves at strain_rate: the first version), gauge (tension: the axial opening "
              "over gauge_length, wherever the crack forms), lateral (compression: the "
              "radial strain at mid-height) or cmod (a notched beam: the crack-mouth opening "
              "across the notch), as laboratories run post-peak tests",
              choices=("platen", "gauge", "lateral", "cmod"), rule=rules)
GAUGE_LENGTH = Key(float, 0.0, "control = gauge: length of the gauge; the opening is the "
                   "largest elongation over any window of this length along the axis; 0 is a "
                   "quarter of the height", "m", ge=0, le=10)
CONTROL_RATE = Key(float, 0.0, "control = gauge, lateral or cmod: rate of the controlled "
                   "strain (gauge opening / gauge_length, radial strain, or CMOD / "
                   "specimen.height); 0 derives it: strain_rate (gauge, cmod), poisson_ratio x "
                   "strain_rate (lateral)", "1/s", ge=0, le=1e6)
CONTROL_EVERY = Key(int, 5, "control = gauge, lateral or cmod: steps between two settings of "
                    "the platen velocity by the servo", ge=1, le=10000)
CONTROL_TIME = Key(float, 0.0, "control = gauge, lateral or cmod: time constant of the servo; "
                   "0 is four transit times of an elastic wave over the height (triaxial "
                   "force control: two; a beam: half its first flexural period)", "s", ge=0,
                   le=10)
CYCLE_STRAIN = Key(float, 0.0, "cyclic loading: unload every time the axial strain magnitude "
                   "has grown by this much, then reload; 0 monotonic", ge=0, le=1)
CYCLE_UNLOAD_TO = Key(float, 0.1, "cyclic loading: unload until the stress is this fraction "
                      "of the stress at the reversal", ge=0, lt=1)

POST_PEAK_DAMPING = Key(float | None, None, "damping coefficient lambda from the first history "
                        "row after the peak whose stress is below 0.9 of the peak, on the "
                        "loading envelope (compression, tension: the crack runs under less "
                        "damping, docs/fracture.md); none: loading.damping throughout",
                        ge=0, lt=1)
SERVO_KEYS = {"control": CONTROL, "gauge_length": GAUGE_LENGTH, "control_rate": CONTROL_RATE,
              "control_every": CONTROL_EVERY, "control_time": CONTROL_TIME,
              "post_peak_damping": POST_PEAK_DAMPING}
CYCLE_KEYS = {"cycle_strain": CYCLE_STRAIN, "cycle_unload_to": CYCLE_UNLOAD_TO}


SERVOS = '"gauge", "lateral" or "cmod"'  # the feedback modes, as said in messages


def _nu(deck) -> float:
    return max(float(deck.material.poisson_ratio), NU_FLOOR)


def loading_time(deck) -> float:
    """Seconds until the controlled measure reaches loading.stop_strain at its full rate
    (platen: the axial strain at strain_rate; gauge: the opening strain at control_rate;
    lateral: the radial strain / nu at control_rate / nu)."""
    ld = deck.loading
    if ld.control == "platen" or not ld.control_rate:
        return ld.stop_strain / ld.strain_rate
    nu = max(deck.material.poisson_ratio, NU_FLOOR) if ld.control == "lateral" else 1.0
    return ld.stop_strain * nu / ld.control_rate


def rate_problems(deck, limit: float) -> list[Problem]:
    """``control_rate`` against its derived value and the quasistatic ``limit`` (m/s)."""
    m, ld, h = deck.material, deck.loading, deck.specimen.height
    derived = ld.strain_rate * (max(m.poisson_ratio, NU_FLOOR) if ld.control == "lateral"
                                else 1.0)  # the control_rate of 0
    most = min(CONTROL_RATE_FACTOR * derived, limit / h)
    if ld.control != "platen" and ld.control_rate > most:
        return [Problem("loading.control_rate", f"{g3(ld.control_rate)} 1/s is above "
                        f"{CONTROL_RATE_FACTOR:g} times the rate derived from strain_rate "
                        f"({g3(derived)} 1/s; the servo cannot drive the platen faster than 40 "
                        f"times its nominal speed) or 1% of the elastic wave speed over the "
                        f"height ({g3(limit / h)} 1/s); expected 0 (derived) to {g3(most)} 1/s")]
    return []


def time_problems(deck, servo_always: bool, transit: float, loading: float) -> list[Problem]:
    """A ``control_time`` given against a transit and the loading time; the cycle strain
    against the stop strain."""
    ld = deck.loading
    out = []
    servo = ld.control != "platen" or servo_always
    if servo and ld.control_time > 0 and not transit <= ld.control_time <= loading:
        out.append(Problem("loading.control_time", f"{g3(ld.control_time)} s is outside one "
                           f"elastic transit over the height (height / sqrt(E/rho) = "
                           f"{g3(transit)} s: a faster servo acts before the specimen can "
                           f"answer) to the loading time (stop_strain at its rate: "
                           f"{g3(loading)} s: a slower one never catches up); expected 0 "
                           f"(derived) or {g3(transit)} to {g3(loading)} s"))
    if ld.cycle_strain > 0 and not (ld.stop_strain / MAX_CYCLES <= ld.cycle_strain
                                    < ld.stop_strain):
        out.append(Problem("loading.cycle_strain", f"{g3(ld.cycle_strain)} makes "
                           + ("no cycle" if ld.cycle_strain >= ld.stop_strain else
                              f"more than {MAX_CYCLES} cycles")
                           + f" before loading.stop_strain = {g3(ld.stop_strain)}; expected 0 "
                           f"(monotonic) or {g3(ld.stop_strain / MAX_CYCLES)} to below "
                           f"{g3(ld.stop_strain)}"))
    return out


def built_problems(deck, dt: float, servo_always: bool, transits: float,
                   derived: float | None = None) -> list[Problem]:
    """The servo's settings per time constant and per cycle, once the time step is known
    (the time constant of ``control_time = 0``: ``derived`` s, else ``transits`` elastic
    transits over the height)."""
    ld = deck.loading
    out = []
    interval = ld.control_every * dt  # s between two settings of the servo
    if ld.control != "platen" or servo_always:
        tau = ld.control_time or derived or transits * deck.specimen.height / wave_speed(deck)
        if interval * SERVO_STEPS > tau:
            which = "loading.control_time" if ld.control_time else "loading.control_every"
            out.append(Problem(which, f"the servo sets the platen every control_every x "
                               f"time step = {ld.control_every} x {g3(dt)} s = {g3(interval)} "
                               f"s, more than 1/{SERVO_STEPS} of its time constant {g3(tau)} "
                               f"s: it would overshoot; expected control_every at most "
                               f"{max(1, int(tau / (SERVO_STEPS * dt)))} or control_time at "
                               f"least {g3(SERVO_STEPS * interval)} s"))
    if ld.cycle_strain > 0 and ld.strain_rate * interval * CYCLE_STEPS > ld.cycle_strain:
        out.append(Problem("loading.cycle_strain", f"{g3(ld.cycle_strain)} is less than "
                           f"{CYCLE_STEPS} settings of the servo (strain_rate x control_every "
                           f"x time step = {g3(ld.strain_rate * interval)} each): the cycles "
                           f"cannot be followed; expected at least "
                           f"{g3(CYCLE_STEPS * ld.strain_rate * interval)}"))
    return out


def needs(deck, servo_always: bool) -> dict[str, tuple[bool, str]]:
    """The servo keys that take effect only with another key: (in effect, what to set)."""
    ld = deck.loading
    return {
        "gauge_length": (ld.control == "gauge", 'loading.control = "gauge"'),
        "control_rate": (ld.control != "platen", f"loading.control = {SERVOS}"),
        "control_time": (ld.control != "platen" or servo_always, f"loading.control = {SERVOS}"),
        "control_every": (ld.control != "platen" or ld.cycle_strain > 0 or servo_always,
                          f"loading.control = {SERVOS}, or loading.cycle_strain"),
        "cycle_unload_to": (ld.cycle_strain > 0, "loading.cycle_strain > 0"),
    }


# --------------------------------------------------------------------------------------------
# the control classes: each drives the top platen of a uniaxial programme ``prog``

def make_control(prog, deck, spec):
    """The control object of ``loading.control``."""
    return {"platen": PlatenCycles, "gauge": GaugeServo, "lateral": LateralServo,
            "cmod": CmodServo}[deck.loading.control](prog, deck, spec)


class PlatenCycles:
    """Platen control: the programme's ramp alone, or with ``cycle_strain`` the reversals
    (the cycle state is the programme's ``cycle`` dict, checkpointed with it)."""

    def __init__(self, prog, deck, spec):
        self.prog = prog
        ld = deck.loading
        self.every = int(ld.control_every) if ld.cycle_strain > 0 else 0

    def control(self) -> None:
        """Reverse the platen at each strain level, reload once the stress has dropped to
        cycle_unload_to of the stress at the reversal."""
        prog = self.prog
        ld = prog.deck.loading
        c = prog.cycle
        strain, load = prog.axial_now()
        if c["phase"] == "loading" and strain >= c["next"] and prog.hold_from is None:
            c.update(phase="unloading", reversal_load=load, reversal_strain=strain)
            prog.sim.set_speed(TOP, -prog.sign * prog.speed)
        elif c["phase"] == "unloading" and load <= ld.cycle_unload_to * c["reversal_load"]:
            c.update(phase="loading", next=c["next"] + ld.cycle_strain)
            prog.sim.set_speed(TOP, prog.sign * prog.speed)

    def reached(self, row: dict) -> float:
        """The stop's measure, to compare with loading.stop_strain."""
        return self.prog.sign * row["axial_strain"]

    def progress(self, row: dict) -> float:
        return min(1.0, abs(row["axial_strain"]) / self.prog.deck.loading.stop_strain)


class _Feedback:
    """A servo holding a measure of the specimen to a ramp at a constant rate."""

    rate = 0.0    # rate of the controlled strain, 1/s
    ratio = 1.0   # elastic d(measure) / d(platen displacement), 1/m
    scale = 1.0   # the measure per unit of the controlled strain

    def __init__(self, prog, deck, spec):
        self.prog = prog
        ld = deck.loading
        self.every = int(ld.control_every)
        # four elastic transits: two gave a servo that chattered after the peak (the gauge
        # closing and reopening by 22 um in all, inflating the crack energy: docs/fracture.md)
        self.time = ld.control_time or 4.0 * spec.height / wave_speed(deck)

    def measure(self) -> float:
        raise NotImplementedError

    def feed_forward(self, measure: float) -> float:
        """d(measure) / d(platen displacement) the feed-forward divides by (the elastic
        ``ratio``)."""
        return self.ratio

    def control(self) -> None:
        """Set the top platen's speed so that the measure follows its ramp: feed-forward from
        the elastic ratio plus the error over the servo time constant."""
        prog = self.prog
        sim = prog.sim
        t = sim.time
        tr = prog.deck.loading.ramp_time
        ramp = min(t / tr, 1.0) if tr > 0 else 1.0
        rate = self.rate * self.scale  # m/s of gauge, or 1/s of radial strain
        measure = self.measure()
        err = rate * ramped(t, tr) - measure
        v = (rate * ramp + err / self.time) / self.feed_forward(measure)
        limit = SERVO_SPEED_LIMIT * prog.speed
        v = min(max(v, -limit), limit)
        if prog.hold_from is not None:
            v = 0.0
        sim.set_speed(TOP, prog.sign * v)


class GaugeServo(_Feedback):
    """Crack-opening control: the gauge opening at ``control_rate`` x gauge length."""

    def __init__(self, prog, deck, spec):
        super().__init__(prog, deck, spec)
        ld = deck.loading
        gauge = prog.gauge.length
        self.rate = ld.control_rate or ld.strain_rate
        # elastic: the gauge opens by gauge_length / height of the platen displacement
        self.ratio = gauge / spec.height
        self.scale = gauge

    def measure(self) -> float:
        return self.prog.gauge.opening()

    def reached(self, row: dict) -> float:
        return row["gauge_opening_m"] / self.prog.gauge.length

    def progress(self, row: dict) -> float:
        return min(1.0, row["gauge_opening_m"] / self.prog.gauge.length
                   / self.prog.deck.loading.stop_strain)


class LateralServo(_Feedback):
    """Lateral-strain control: the radial strain at ``control_rate``."""

    def __init__(self, prog, deck, spec):
        super().__init__(prog, deck, spec)
        ld = deck.loading
        nu = _nu(deck)
        self.rate = ld.control_rate or nu * ld.strain_rate
        # elastic: the radial strain is nu times the axial strain
        self.ratio = nu / spec.height
        self.scale = 1.0

    def measure(self) -> float:
        return self.prog.ring.strain()

    def reached(self, row: dict) -> float:
        return row["radial_strain"] / _nu(self.prog.deck)

    def progress(self, row: dict) -> float:  # the stop's measure: radial strain / nu
        return min(1.0, max(0.0, row["radial_strain"] / _nu(self.prog.deck))
                   / self.prog.deck.loading.stop_strain)


class CmodServo(_Feedback):
    """Crack-mouth opening control of a notched beam: the CMOD at ``control_rate`` x height.
    The programme ``prog`` gives the measure (``cmod()``), the time constant
    (``servo_time(deck)``) and the feed-forward (``cmod_ratio(cmod)``: the CMOD per load-point
    displacement); the stop is the programme's."""

    def __init__(self, prog, deck, spec):
        super().__init__(prog, deck, spec)
        ld = deck.loading
        self.rate = ld.control_rate or ld.strain_rate
        self.scale = spec.height
        self.time = prog.servo_time(deck)

    def measure(self) -> float:
        return self.prog.cmod()

    def feed_forward(self, measure: float) -> float:
        return self.prog.cmod_ratio(measure)
