"""The programme contract: what a loading programme is to the rest of sdec.

A programme is a subclass of :class:`Programme` listed in :mod:`sdec_cli.programmes.registry`
(one ``Entry`` line).  Nothing outside ``sdec_cli/programmes/`` knows a programme by its name:
the deck, the size estimate, the run's result line and the figures ask the class.

**Deck side** (class attributes and class methods, called with the validated deck, before
anything is built; no numba is imported for them, so that ``sdec new``, ``sdec check`` and
``sdec plot`` stay light):

* ``name``: the registry name (``loading.programme``); ``quasistatic`` (default damping 0.4,
  mass scaling allowed) or dynamic (damping 0);
* ``keys``: the ``[loading]`` keys it reads, each a :class:`Key` (default, unit, range, doc).
  The deck's ``[loading]`` table stays flat: :mod:`sdec_cli.deck` builds its schema from the
  union of every programme's keys (a key read by several programmes is one shared
  :class:`Key`), the templates of ``sdec new`` show only ``keys``;
* ``check(deck)`` -> problems: its rules and the physics its numbers drive (rates against the
  wave speed, servo times, pressures...); ``needs(deck)``: for its keys that take effect only
  with another key, whether they do and what to set (``keys_without_effect`` tells a key given
  in vain); ``check_built(deck, dt)``: what needs the time step (after the build, before
  anything is written); ``validate_inputs(deck)``: its input files (raises ``DeckError``);
  a :class:`Key` may carry a ``rule`` checked whatever programme runs (a key of this
  programme given to another one, e.g. a servo mode);
* ``physical_duration(deck)``: the simulated time, s (the estimate of ``sdec check``);
* ``prepare_packing(deck, packing)``: the specimen as the test sees it, made from the deck's
  (cached, checked) packing before the build, data only (positions, radii, groups; e.g. the
  Brazilian disc turned on its side with its own loading strips).  The specimen elements stay
  first and in their order, then the bottom platen, then the top platen; the specimen volume
  (for the masses) stays the deck's; ``platens`` names the platens the result must have
  (``("bottom",)``: the spalling test's rear face is free);
* ``result_lines(summary)``: the lines ``sdec run`` ends with (``strength_name`` names the
  peak stress);
* ``figures``, ``figures_for(summary, control, history)``, ``figure_columns``,
  ``draw_figure(...)`` and ``plot_sign``: what ``sdec plot`` draws (the figures of
  :mod:`sdec_cli.io.plot`, or the programme's own), the sign that makes its loading positive,
  and ``from_history(history)``: whether a history without summary and deck is this
  programme's;
* ``rules_doc``: its lines of the "Rules across keys" of docs/deck.md.

**Run side** (an object ``cls(deck, sim, spec)`` on a built
:class:`~sdec_cli.simulation.Simulation`): the constructor sets the groups' motions through the
Simulation's named methods (``fix``, ``ramp_to``, ``set_speed``, ``hold``, ``follow_table``,
``bar_input``, ``bar_output``, ``dashpot``, ``set_table``, ``state.elements.ext_force`` then
``applied_forces_changed``), never through the kernel or its constants; then

* ``columns``: the history.csv column names (units in the names);
* ``observe() -> dict``: one history row of the current state;
* ``update(row) -> str``: track the run, return a stop reason or ``""``;
* ``progress(row) -> float`` (0..1) and ``status(row) -> str``: the progress bar;
* ``summary(rows) -> dict``: the ``[result]`` table of summary.toml;
* ``control_every`` (steps, 0 none) and ``control()``: a servo called between kernel calls;
* ``snapshot_extra()``: arrays added to the snapshots; ``get_state()`` / ``set_state()``: what
  a checkpoint holds of it (JSON-able); ``load_axis``: the axis crack normals are measured
  against.

The step loop lives in :mod:`sdec_cli.loop`.  Run-side helpers that import numba
(``sdec_cli.observables``, ``sdec_cli.specimen``) are imported inside the methods that use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Callable

from sdec_cli.errors import Problem, g3

Z_AXIS = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Key:
    """One ``[loading]`` key: its type, default, documentation, SI unit and allowed values;
    ``rule(deck) -> [Problem]``, if any, is checked whatever programme runs."""

    type: Any
    default: Any
    doc: str
    unit: str = ""
    ge: Any = None
    gt: Any = None
    le: Any = None
    lt: Any = None
    choices: tuple | None = None
    file: bool = False
    note: str = ""
    rule: Callable | None = None

    def metadata(self) -> dict:
        """The schema metadata of :func:`sdec_cli.deck.key`."""
        return dict(doc=self.doc, unit=self.unit, ge=self.ge, gt=self.gt, le=self.le,
                    lt=self.lt, choices=self.choices, file=self.file, note=self.note)


# keys several programmes read (one declaration each)
STRAIN_RATE = Key(float, 1.0, "axial strain rate magnitude of the top platen (quasistatic; "
                  "a beam: the nose at strain_rate x height) or target of the synthetic pulse "
                  "(hopkinson)", "1/s", gt=0, le=1e6)
RAMP_TIME = Key(float, 1e-4, "duration of the constant-acceleration phase", "s", ge=0, le=10)
HOLD_TIME = Key(float, 0.0, "duration of the final hold at constant position after the stop "
                "strain is reached", "s", ge=0, le=10)
STOP_STRAIN = Key(float, 0.01, "stop when the axial strain magnitude reaches this (a beam: "
                  "the deflection, or the CMOD under cmod control, over the height)", gt=0,
                  le=1)
STOP_POST_PEAK = Key(float, 0.5, "stop when the stress falls below this fraction of the peak "
                     "after the peak; 0 never", ge=0, lt=1)
DAMPING = Key(float | None, None, "local non-viscous damping coefficient lambda; default 0.4 "
              "quasistatic, 0 for hopkinson", ge=0, lt=1)


def wave_speed(deck) -> float:
    """The elastic wave speed sqrt(E / rho) of the deck's material, m/s."""
    return math.sqrt(deck.material.young_modulus / deck.material.density)


class Programme:
    """The base of every programme: the default hooks (see the module docstring)."""

    name = ""
    keys: dict[str, Key] = {"strain_rate": STRAIN_RATE, "damping": DAMPING}
    controls: tuple[str, ...] = ("platen",)  # the servo modes (loading.control) it runs
    platens: tuple[str, ...] = ("bottom", "top")  # the platens its specimen must have
    cycles = False  # whether it runs unloading-reloading cycles (loading.cycle_strain)
    quasistatic = True
    columns: tuple[str, ...] = ()
    load_axis = Z_AXIS
    control_every = 0
    strength_name = "magnitude"
    figures: tuple[str, ...] = ("energy",)
    figure_columns: dict[str, tuple[str, ...]] = {}  # its own figures: the columns they read
    plot_sign = 1.0
    rules_doc: tuple[str, ...] = ()

    # ---- deck side ---------------------------------------------------------------------------
    @classmethod
    def default_damping(cls) -> float:
        return 0.4 if cls.quasistatic else 0.0

    @classmethod
    def check(cls, deck) -> list[Problem]:
        """The checks of a deck whose keys are each valid: the true inertia of a dynamic
        test, the rules the keys carry (whatever programme runs), then :meth:`physics`."""
        from sdec_cli.programmes import loading_keys

        out = []
        if deck.run.mass_scaling != 1.0 and not cls.quasistatic:
            out.append(Problem("run.mass_scaling", f"must be 1 for {cls.name}: the dynamic "
                               "test needs the true inertia"))
        for k in loading_keys().values():
            if k.rule is not None:
                out += k.rule(deck)
        return out + cls.physics(deck)

    @classmethod
    def physics(cls, deck) -> list[Problem]:
        """The numbers against the physics they drive (rates, times, pressures)."""
        return []

    @classmethod
    def needs(cls, deck) -> dict[str, tuple[bool, str]]:
        """For each of its keys that takes effect only with another: (in effect, what to set)."""
        return {}

    @classmethod
    def keys_without_effect(cls, deck) -> list[Problem]:
        """Its keys given another value than their default where they have no effect."""
        ld = deck.loading
        needs = cls.needs(deck)
        out = []
        for f in fields(ld):
            value = getattr(ld, f.name)
            if f.name not in cls.keys or f.name not in needs or value == f.default:
                continue  # the keys of other programmes stay allowed: one deck runs several
            if not needs[f.name][0]:
                shown = g3(value) if isinstance(value, float) else _shown(value)
                out.append(Problem(f"loading.{f.name}", f"{shown} has no effect here: it "
                                   f"needs {needs[f.name][1]}; set that or remove it"))
        return out

    @classmethod
    def check_built(cls, deck, dt: float) -> list[Problem]:
        """The checks that need the built specimen's time step."""
        return []

    @classmethod
    def validate_inputs(cls, deck) -> None:
        """Checks of its input files and key combinations the schema cannot make (raise
        ``DeckError``); cheap, called before the run folder is made."""

    @classmethod
    def prepare_packing(cls, deck, packing):
        return packing

    @classmethod
    def physical_duration(cls, deck) -> float:
        """The simulated time of the run, s."""
        raise NotImplementedError

    @classmethod
    def result_lines(cls, res: dict) -> list[str]:
        """The result line, then the lines of the measures the summary has (elastic moduli,
        work of fracture: :func:`sdec_cli.programmes.measures.result_lines`)."""
        from sdec_cli.programmes import measures

        return (([result_line(res, cls.strength_name)] if "peak_stress_Pa" in res else [])
                + measures.result_lines(res))

    @classmethod
    def figures_for(cls, res: dict, control: str | None, history: dict) -> list[str]:
        """The figures of a run: ``figures``, and more the run's summary or history allow."""
        return list(cls.figures) + (["sigma_w"] if control == "gauge" else [])

    @classmethod
    def draw_figure(cls, name: str, plt, history: dict, run_dir, res: dict) -> list[str]:
        """Draw one of its own figures (``figure_columns``); the files written."""
        raise KeyError(name)

    @classmethod
    def from_history(cls, history: dict) -> bool:
        """Whether a history.csv (read as columns) without summary and deck is this
        programme's."""
        return False

    # ---- run side ----------------------------------------------------------------------------
    def __init__(self, deck, sim, spec):
        self.deck = deck
        self.sim = sim
        self.stop_reason = ""

    def control(self) -> None:
        """The servo, every ``control_every`` steps (between kernel calls)."""

    def observe(self) -> dict:
        raise NotImplementedError

    def update(self, row: dict) -> str:
        return ""

    def progress(self, row: dict) -> float:
        return 0.0

    def status(self, row: dict) -> str:
        return ""

    def summary(self, rows: list[dict]) -> dict:
        raise NotImplementedError

    def snapshot_extra(self) -> dict:
        return {}

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass


def with_file(problems: list[Problem], file: str) -> list[Problem]:
    """The problems, each naming ``file``."""
    return [replace(p, file=file) for p in problems]


def _shown(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def result_line(res: dict, strength_name: str = "magnitude") -> str:
    """The run's final result line, each number said what it is: ``E = 29.6 GPa (Young's
    modulus, fit over 10-40 % of the peak), nu = 0.270 (Poisson's ratio, same fit); peak stress
    50.9 MPa (compressive strength) at strain 2.27e-03; post-peak: ...``."""
    parts = []
    if "young_modulus_Pa" in res:
        lo, hi = (100 * f for f in res.get("fit_range_of_peak", (0.1, 0.4)))
        parts.append(f"E = {three(res['young_modulus_Pa'] / 1e9)} GPa (Young's modulus, fit "
                     f"over {lo:.0f}-{hi:.0f} % of the peak)"
                     + (f", nu = {res['poisson_ratio']:.3f} (Poisson's ratio, same fit)"
                        if "poisson_ratio" in res else ""))
    elif "fit_points" in res:  # a fitting programme that had too few rows: say so, not nothing
        lo, hi = (100 * f for f in res.get("fit_range_of_peak", (0.1, 0.4)))
        parts.append(f"E and nu not measured ({res['fit_points']} history rows within "
                     f"{lo:.0f}-{hi:.0f} % of the peak, 3 needed: lower output.history_every)")
    parts.append(f"peak stress {three(res['peak_stress_Pa'] / 1e6)} MPa ({strength_name}) at "
                 f"strain {res['strain_at_peak']:.2e}")
    if "post_peak" in res:
        parts.append(f"post-peak: {res['post_peak']}")
    return "; ".join(parts)


def three(x: float) -> str:
    """Three significant digits, trailing zeros kept (30.0, 8.24), whole above 100 (1234)."""
    x = float(f"{x:.3g}")
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:#.3g}"
