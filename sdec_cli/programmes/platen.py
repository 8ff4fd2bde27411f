"""Quasistatic platen programmes: the bottom platen fixed, the top one moved at a rate slow
against the elastic wave (uniaxial, triaxial, Brazilian).

:class:`PlatenProgramme` holds what every such programme checks of its deck: the platen speed
against the elastic wave speed (of the scaled masses too), the loading time against the
transit of a wave, the ramp against the loading time, the servo's rate and time constant
(:mod:`sdec_cli.programmes.servo`) and, after the build, the history rows over the loading.
"""

from __future__ import annotations

import math

from sdec_cli.errors import Problem, g3
from sdec_cli.programmes import servo
from sdec_cli.programmes.base import (DAMPING, HOLD_TIME, RAMP_TIME, STOP_POST_PEAK,
                                      STOP_STRAIN, STRAIN_RATE, Programme, wave_speed)

QUASISTATIC_SPEED = 0.01  # a quasistatic platen moves at most this fraction of sqrt(E/rho)
MIN_TRANSITS = 10  # a quasistatic loading lasts at least this many elastic transits
MIN_ROWS = 10  # a quasistatic loading spans at least this many history rows
MAX_RAMP = 10.0  # ramp_time at most this many loading times

PLATEN_KEYS = {"strain_rate": STRAIN_RATE, "ramp_time": RAMP_TIME, "hold_time": HOLD_TIME,
               "stop_strain": STOP_STRAIN, "stop_post_peak": STOP_POST_PEAK,
               "damping": DAMPING}


class PlatenProgramme(Programme):
    """A quasistatic programme loading the specimen through its platens."""

    keys = PLATEN_KEYS
    quasistatic = True
    servo_always = False   # its servo runs whatever loading.control says (triaxial)
    servo_transits = 4.0   # the derived servo time constant, in elastic transits
    rules_doc = (
        "- Quasistatic programmes: the platen speed `loading.strain_rate x specimen.height` "
        "must not exceed 1 % of the elastic wave speed `sqrt(young_modulus / density)`, "
        "nor of the slower wave `sqrt(e E / (density x run.mass_scaling))` of scaled "
        "masses and of an `energy_factor` e below 1. The loading time (`stop_strain` at "
        "its rate: `strain_rate`, or under a servo `control_rate` of the gauge strain or "
        f"of the radial strain / nu) lasts at least {MIN_TRANSITS} transits of that wave "
        f"over the height; `loading.ramp_time` is at most {MAX_RAMP:g} loading times; "
        f"`loading.control_rate` at most {servo.CONTROL_RATE_FACTOR:g} times its derived value "
        "(`strain_rate`, `poisson_ratio x strain_rate`: the servo moves the platen at "
        "most 40 times its nominal speed).",
        "- Servo (`control = \"gauge\"` or `\"lateral\"`, triaxial force control): a "
        "`loading.control_time` given lies between one elastic transit over the height "
        "(`height / sqrt(E / rho)`) and the loading time; after the build, the servo must "
        f"set the platen at least {servo.SERVO_STEPS} times per time constant "
        f"(`control_every x time step <= control_time / {servo.SERVO_STEPS}`, the derived "
        "time constant included).",
        f"- After the build: the loading time of a quasistatic programme spans at least "
        f"{MIN_ROWS} rows of `history.csv` (`output.history_every` steps each).",
        f"- `loading.cycle_strain`: 0, or from `stop_strain / {servo.MAX_CYCLES}` to below "
        f"`stop_strain`, and at least {servo.CYCLE_STEPS} settings of the servo "
        "(`strain_rate x control_every x time step`) once the time step is known.",
        "- Servo keys without effect: `gauge_length` needs `control = \"gauge\"`, "
        "`control_rate` a servo (`control = \"gauge\"` or `\"lateral\"`), `control_time` a "
        "servo or the triaxial programme, `control_every` those or cycles, `cycle_unload_to` "
        "`cycle_strain > 0`; `\"gauge\"` is for tension, `\"lateral\"` and cycles for "
        "compression.")

    @classmethod
    def loading_time(cls, deck) -> float:
        """Seconds until the controlled measure reaches loading.stop_strain at its full rate."""
        return servo.loading_time(deck)

    @classmethod
    def servo_time(cls, deck) -> float | None:
        """The servo's time constant of ``control_time = 0``, s; None: ``servo_transits``
        elastic transits over the height."""
        return None

    @classmethod
    def physical_duration(cls, deck) -> float:
        ld = deck.loading
        return ld.stop_strain / ld.strain_rate + ld.ramp_time + ld.hold_time

    @classmethod
    def physics(cls, deck) -> list[Problem]:
        """Rates against the wave speed, times against the loading and the transit of a
        wave (and the servo's: :mod:`sdec_cli.programmes.servo`)."""
        out: list[Problem] = []
        s, m, ld, r = deck.specimen, deck.material, deck.loading, deck.run

        def bad(dotted: str, msg: str) -> None:
            out.append(Problem(dotted, msg))

        h = s.height
        wave = wave_speed(deck)
        transit = h / wave  # one elastic transit over the height, s
        speed = ld.strain_rate * h
        # the wave of the scaled masses and of the surfaces times e (the stiffness scales
        # with e; above 1 the deck's wave is the slower one)
        slow = wave * math.sqrt(min(m.energy_factor, 1.0) / r.mass_scaling)
        limit = QUASISTATIC_SPEED * slow
        slower = "run.mass_scaling" if r.mass_scaling > 1 else "material.energy_factor"
        if speed > QUASISTATIC_SPEED * wave:
            bad("loading.strain_rate", f"{g3(ld.strain_rate)} 1/s moves the platen at "
                f"{g3(speed)} m/s (strain_rate x height), above {QUASISTATIC_SPEED:.0%} of the "
                f"elastic wave speed sqrt(E/rho) = {g3(wave)} m/s (limit "
                f"{g3(QUASISTATIC_SPEED * wave)} m/s): not quasistatic; expected at most "
                f"{g3(QUASISTATIC_SPEED * wave / h)} 1/s")
        elif speed > limit:
            bad(slower, f"mass_scaling {g3(r.mass_scaling)} and energy_factor "
                f"{g3(m.energy_factor)} slow the elastic wave to sqrt(e E / (rho x "
                f"mass_scaling)) = {g3(slow)} m/s, and the platen at {g3(speed)} m/s "
                f"(loading.strain_rate x height) is above {QUASISTATIC_SPEED:.0%} of it: not "
                "quasistatic; expected a lower strain_rate, less mass scaling or a larger "
                "energy_factor")
        loading = cls.loading_time(deck)  # s at the full rate
        slow_transit = h / slow
        if loading < MIN_TRANSITS * slow_transit and not out:
            why = (f"the loading (stop_strain at its rate: {g3(loading)} s) lasts fewer than "
                   f"{MIN_TRANSITS} elastic transits over the height ({g3(slow_transit)} s "
                   f"each at sqrt(e E / (rho x mass_scaling)) = {g3(slow)} m/s): not "
                   "quasistatic")
            if loading >= MIN_TRANSITS * transit:  # the scaling makes it too short
                value = r.mass_scaling if slower == "run.mass_scaling" else m.energy_factor
                room = loading / (MIN_TRANSITS * transit)
                bad(slower, f"{g3(value)}: {why}; expected mass_scaling / energy_factor at "
                    f"most {g3(room * room)}")
            else:
                bad("loading.stop_strain", f"{g3(ld.stop_strain)}: {why}; expected "
                    f"stop_strain at least {g3(MIN_TRANSITS * slow_transit * ld.strain_rate)} "
                    "or a lower strain_rate")
        out += servo.rate_problems(deck, limit)
        if ld.ramp_time > MAX_RAMP * loading:
            bad("loading.ramp_time", f"{g3(ld.ramp_time)} s is more than {MAX_RAMP:g} times "
                f"the loading (stop_strain at its rate: {g3(loading)} s): the platen would "
                f"crawl to the stop strain far below its speed; expected 0 to "
                f"{g3(MAX_RAMP * loading)} s")
        out += servo.time_problems(deck, cls.servo_always, transit, loading)
        return out

    @classmethod
    def check_built(cls, deck, dt: float) -> list[Problem]:
        """The servo's settings per time constant and per cycle, the history rows over the
        loading."""
        out = servo.built_problems(deck, dt, cls.servo_always, cls.servo_transits,
                                   cls.servo_time(deck))
        span = cls.loading_time(deck) / dt
        rows = span / deck.output.history_every
        if rows < MIN_ROWS:
            out.append(Problem("output.history_every", f"{deck.output.history_every} steps "
                               f"of {g3(dt)} s give {g3(rows)} history rows over the "
                               f"loading ({g3(span)} steps): "
                               f"too few to measure it; expected at most "
                               f"{max(1, int(span / MIN_ROWS))}"))
        return out

    @classmethod
    def needs(cls, deck) -> dict[str, tuple[bool, str]]:
        return servo.needs(deck, cls.servo_always)

    def peak_counts(self, row: dict) -> bool:
        """Whether ``row`` may be the peak of the post-peak stop (every row; a programme with
        a start-up transient says which rows are past it)."""
        return True

    def post_peak_stop(self, row: dict) -> str:
        """Track the peak of ``row["load_N"]`` (``self.peak``, ``self.peak_row``, set by the
        programme) over the rows that :meth:`peak_counts`; the stop reason once the load is
        below loading.stop_post_peak of the peak after it, else ''."""
        load = row["load_N"]
        if load > self.peak and self.peak_counts(row):
            self.peak = load
            self.peak_row = row
        lp = self.deck.loading
        if (lp.stop_post_peak > 0 and self.peak_row is not None
                and row["step"] > self.peak_row["step"] and load < lp.stop_post_peak * self.peak):
            return f"load fell below {lp.stop_post_peak:g} of the peak"
        return ""
