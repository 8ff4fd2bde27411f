"""The input deck: TOML -> frozen dataclasses, with one schema for validation, templates and docs.

Every key is declared once below with its default, SI unit, allowed range and a one-line doc.
That declaration drives:

* validation (:func:`load_deck`, :func:`parse_deck`): *all* problems of a deck are gathered into
  one :class:`~sdec_cli.errors.DeckError`, each naming the file, the dotted key, the value given
  and what is expected; unknown keys get a did-you-mean;
* ``--set key=value`` overrides (:func:`apply_overrides`), parsed as TOML values, never evaluated;
* the commented templates of ``sdec new`` (:func:`template`);
* the reference page ``docs/deck.md`` (:func:`reference_markdown`; a test fails when it is stale);
* the resolved deck written into every run folder (:func:`resolved_dict`).

Imports no numba, click, h5py or meshio.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import tomllib
import types
import typing
from dataclasses import asdict, dataclass, field, fields, make_dataclass, replace
from pathlib import Path
from typing import Any

from sdec_cli import __version__
from sdec_cli.errors import DeckError, Problem, g3
from sdec_cli.programmes import loading_keys, programme_class
from sdec_cli.programmes.base import with_file
from sdec_cli.programmes.registry import NAMES as PROGRAMMES

MAX_DECK_BYTES = 1 << 20  # a deck is a small text file; anything larger is refused unread
MAX_SEED = 2**32 - 1  # numpy's seed range
MAX_RADIUS_SPREAD = 1000  # radius_max / radius_min at most (element volumes stay representable)
MAX_ELEMENTS = 20_000_000  # specimen elements at most (packing.MAX_ELEMENTS, which imports numba)


def key(default: Any, doc: str, unit: str = "", *, ge=None, gt=None, le=None, lt=None,
        choices: tuple | None = None, file: bool = False, note: str = ""):
    """Declare one deck key: default, documentation, SI unit and allowed values."""
    meta = dict(doc=doc, unit=unit, ge=ge, gt=gt, le=le, lt=lt, choices=choices, file=file,
                note=note)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Specimen:
    """Specimen geometry and the packing of its elements (docs/model.md)."""

    shape: str = key("cylinder", "specimen shape", choices=("cylinder", "box"))
    diameter: float | None = key(0.016, "cylinder diameter (shape = \"cylinder\")", "m", gt=0,
                                  le=10)
    width: float | None = key(None, "box size along x (shape = \"box\")", "m", gt=0, le=10)
    depth: float | None = key(None, "box size along y (shape = \"box\")", "m", gt=0, le=10)
    height: float = key(0.032, "specimen height along z, between the platens", "m", gt=0,
                        le=10)
    radius_min: float = key(0.45e-3, "smallest element radius of the size law", "m", ge=1e-6,
                              le=1)
    radius_max: float = key(1.1e-3, "largest element radius of the size law", "m", gt=0,
                              le=1)
    size_law: str = key("uniform", "element size law (number-weighted): uniform in radius, or "
                        "Fuller grading (many small, few large)", choices=("uniform", "fuller"))
    elements: int = key(2000, "number of specimen elements; 0 derives it from the radii and "
                        "the compacity", ge=0, le=MAX_ELEMENTS)
    compacity: float = key(0.605, "target global solid fraction of the growing technique",
                           gt=0, le=0.74)
    packing_file: str = key("", "read the packing from this HDF5 file (written by `sdec pack`) "
                            "instead of generating it; empty: generate", file=True)


@dataclass(frozen=True)
class Material:
    """Local parameters of the paper's Table 1 and the macroscopic targets."""

    young_modulus: float = key(30e9, "Young's modulus E (eq. 6)", "Pa", ge=1e6, le=1e13)
    poisson_ratio: float = key(0.2, "Poisson's ratio nu (eq. 7 needs -1 < nu < 0.4)", gt=-1, lt=0.4)
    density: float = key(2500.0, "macroscopic density rho of the specimen", "kg/m^3", ge=1,
                          le=1e5)
    interaction_range: float = key(1.4, "interaction range gamma: pairs with "
                                   "gamma (R_a + R_b) >= D are linked (eq. 1)", ge=1, le=3)
    unloading_factor: float = key(1.0, "alpha: unloading slope alpha K_n after compression "
                                  "(Fig. 3); 1 is elastic", ge=1, le=100)
    softening_factor: float = key(1.0, "beta: softening factor (eqs. 10-11); 0 is brittle", ge=0,
                                  le=1000)
    tensile_strength: float = key(7e6, "T: local tensile strength (eq. 9)", "Pa", gt=0,
                                  le=1e16)
    cohesion: float = key(3.5e6, "c: local cohesion (eq. 13)", "Pa", gt=0, le=1e16)
    internal_friction: float = key(4.0, "phi_i: internal friction angle of links (eq. 13)", "deg",
                                   ge=0, lt=90)
    contact_friction: float = key(40.0, "phi_c: friction angle of contacts (eq. 16)", "deg",
                                  ge=0, lt=90)
    stiffness_law: str = key("paper", "macro-micro relation: eqs. 6-7, or the affine (Voigt) "
                             "inversion of docs/model.md", choices=("paper", "affine"))
    stiffness_ratio: float = key(0.0, "xi = K_s / K_n set directly (identification of nu); 0 "
                                 "derives it from poisson_ratio by the stiffness law", ge=0,
                                 le=10)
    energy_factor: float = key(1.0, "e: every interaction surface is multiplied by it "
                               "(energy criterion, eq. 21)", ge=0.01, le=100)
    platen_links: str = key("glued", "links to platen elements: glued (unbreakable), "
                            "breakable, or none (the platens touch the specimen by frictional "
                            "contact only, with contact_friction)",
                            choices=("glued", "breakable", "none"))
    strength_distribution: str = key("none", "scatter of the link strengths T and c (drawn "
                                     "independently per link from run.seed, mean the deck's "
                                     "value): none (the paper: every link alike), weibull or "
                                     "lognormal", choices=("none", "weibull", "lognormal"))
    strength_spread: float = key(0.0, "coefficient of variation (std / mean) of the link "
                                 "strengths when strength_distribution is not none", ge=0, le=2)
    softening_law: str = key("paper", "tensile softening of a link: paper (extension to "
                             "rupture (beta + 1) T / K_n, eq. 10), fracture_energy (each link "
                             "dissipates link_fracture_energy per unit surface: extension to "
                             "rupture 2 G_l / T, whatever its length) or bilinear (the tail "
                             "law: a steep first branch to a knee, a long low tail, the "
                             "cohesion falling with the damage; its link energy by "
                             "link_ductility)", choices=("paper", "fracture_energy", "bilinear"))
    link_ductility: str = key("energy", "softening_law = \"bilinear\": how the link energy "
                              "follows the link's strength T and length D; every link "
                              "dissipates G_l (energy), softens over the same opening past "
                              "its peak (opening: energy about G_l T / T_deck) or has the same "
                              "beta (beta: about G_l (T / T_deck)^2 D / D_mean); G_l is the "
                              "energy of a link of the deck's T and the mean length",
                              choices=("energy", "opening", "beta"))
    knee_stress: float = key(1.0 / 3.0, "softening_law = \"bilinear\": force at the knee over "
                             "the peak force T A (Petersson: 1/3)", gt=0, lt=1)
    knee_opening: float = key(2.0 / 9.0, "softening_law = \"bilinear\": opening past the peak "
                              "at the knee over the whole softening opening (Petersson: "
                              "0.8/3.6)", gt=0, lt=1)
    shear_fracture_energy: float = key(0.0, "G_II: a cohesive link also breaks (in shear) once its "
                                       "sliding has dissipated this much per unit interaction "
                                       "surface; 0 never (the paper: sliding does not break a "
                                       "link)", "J/m^2", ge=0,
                                       le=1e5)
    link_fracture_energy: float = key(20.0, "G_l: energy to break a link per unit interaction "
                                      "surface (softening_law = \"fracture_energy\")", "J/m^2",
                                      gt=0, le=1e5)
    rotations: str = key("blocked", "rotational degrees of freedom of the elements: blocked "
                         "(the paper: translations only) or free (angular velocities, torques "
                         "and the moment transfer law of docs/model.md)",
                         choices=("blocked", "free"))
    rolling_stiffness: float = key(1.0, "beta_r: rolling stiffness of a link K_r = beta_r K_s "
                                   "R_a R_b (rotations = \"free\"); 0: no rolling resistance",
                                   ge=0, le=100)
    rolling_strength: float = key(1.0, "eta_r: rolling moment limit eta_r R_min (T A + F_n) of "
                                  "an intact link, eta_r R_min F_n once damaged or broken "
                                  "(rotations = \"free\")", ge=0, le=100)
    twisting_stiffness: float = key(1.0, "beta_t: twisting stiffness of a link K_t = beta_t "
                                    "K_s R_a R_b (rotations = \"free\"); 0: no twisting "
                                    "resistance", ge=0, le=100)
    twisting_strength: float = key(1.0, "eta_t: twisting moment limit eta_t R_min F_s_max (its "
                                   "shear strength, eq. 13 or 16; rotations = \"free\")",
                                   ge=0, le=100)
    rate_law: str = key("none", "strain-rate dependence of the link strength: none (the paper) "
                        "or power (T and c times max(1, (r / rate_reference)^rate_exponent), r "
                        "the link's filtered extension rate; the factor only grows, and only "
                        "while the link is elastic: docs/model.md, \"Strain-rate law\")",
                        choices=("none", "power"))
    rate_reference: float = key(1.0, "rate_law = \"power\": the extension rate above which the "
                                "strength rises (Malvar & Ross 1998 for f'c 50 MPa: 0.365 with "
                                "exponent 1/3)", "1/s", gt=0, le=1e6)
    rate_exponent: float = key(1.0 / 3.0, "rate_law = \"power\": exponent of the dynamic "
                               "increase factor", gt=0, le=2)
    rate_filter_time: float = key(0.0, "rate_law = \"power\": time constant of the first-order "
                                  "filter of each link's extension rate (0: unfiltered)", "s",
                                  ge=0, le=1)
    rate_energy_exponent: float = key(1.0, "rate_law = \"power\": a raised link's energy to "
                                      "rupture is its own times DIF^this: 2 (its softening "
                                      "factor kept: peak force and extensions both raised; "
                                      "no spall plane separates, docs/spalling.md), 1, 0 (its "
                                      "energy kept: a more brittle link)", ge=0, le=2)


def _loading_class():
    """The ``[loading]`` section: ``programme``, then every programme's keys (declared by the
    programmes, :func:`sdec_cli.programmes.loading_keys`), one flat table."""
    specs = [("programme", str, key(PROGRAMMES[0], "what is done to the specimen",
                                    choices=PROGRAMMES))]
    for name, k in loading_keys().items():
        specs.append((name, k.type, field(default=k.default, metadata=k.metadata())))
    cls = make_dataclass("Loading", specs, frozen=True)
    cls.__module__, cls.__qualname__ = __name__, "Loading"
    cls.__doc__ = "The loading programme (docs/model.md)."
    return cls


Loading = _loading_class()


@dataclass(frozen=True)
class Run:
    """Time stepping and run control."""

    seed: int = key(1, "seed of every random choice (packing); same seed, same result", ge=0,
                    le=MAX_SEED)
    max_steps: int = key(2_000_000, "hard limit on the number of time steps", ge=1,
                         le=10**12)
    timestep_safety: float = key(0.5, "time step as a fraction of the critical step 2/omega_max",
                                 gt=0, le=1)
    timestep: float = key(0.0, "explicit time step; 0 derives it from timestep_safety; above "
                          "the critical step it is refused", "s", ge=0, le=1)
    mass_scaling: float = key(1.0, "quasistatic runs only: every mass times this factor, so the "
                              "critical step grows by its square root (fewer steps; inertia "
                              "grows too: check force_imbalance); 1 is none", ge=1,
                              le=1e6)
    checkpoint_every: int = key(20000, "write state.h5 every this many steps; 0 only at the end",
                                ge=0, le=10**12)
    checkpoint_minutes: float = key(10.0, "also write state.h5 when this much wall time has "
                                    "passed since the last one; 0 never", "min", ge=0,
                                    le=1e5)
    threads: int = key(0, "numba threads for the step; 0 uses every core (NUMBA_NUM_THREADS) "
                       "while they are faster than one, measured during the run (one thread "
                       "on a busy machine); N > 0 always N; the results are the same bits for "
                       "any count; for several runs side by side set 1", ge=0,
                       le=4096)


@dataclass(frozen=True)
class Output:
    """What the run writes."""

    history_every: int = key(100, "write a history.csv row every this many steps", ge=1,
                              le=10**12)
    snapshot_every: int = key(5000, "write a VTU snapshot every this many steps; 0 only the "
                              "first and last", ge=0, le=10**12)
    snapshot_links: bool = key(False, "add the links as line cells (state, normal force) to "
                               "the snapshots")
    cracks: bool = key(True, "write the broken links as cracks with each snapshot "
                       "(snapshots/cracks_*.vtp, cracks.pvd) and all of them in cracks.csv")
    axial_cut: float = key(0.0, "also write the elements within this distance of the plane "
                           "y = 0 through the axis as snapshots/cut_*.vtu with cut.pvd (the paper's axial "
                           "cuts); 0 none", "m", ge=0, le=10)


@dataclass(frozen=True)
class Deck:
    """A whole deck."""

    title: str = key("", "free text shown in logs and summaries")
    sdec_version: str = key("", "informational: the sdec version that wrote a resolved deck")
    specimen: Specimen = field(default_factory=Specimen)
    material: Material = field(default_factory=Material)
    loading: Loading = field(default_factory=Loading)
    run: Run = field(default_factory=Run)
    output: Output = field(default_factory=Output)

    @property
    def damping(self) -> float:
        """The damping coefficient in force: the deck's, or the programme's default."""
        if self.loading.damping is not None:
            return self.loading.damping
        return programme_class(self.loading.programme).default_damping()


_SECTION_TYPES = {"specimen": Specimen, "material": Material, "loading": Loading, "run": Run,
                  "output": Output}


# --------------------------------------------------------------------------------------------
# schema introspection

def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _base_type(tp) -> tuple[type, bool]:
    """(python type, None allowed) of an annotation like ``float | None``."""
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


def _type_word(tp: type) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}[tp]


def _range_text(meta: dict) -> str:
    parts = []
    for op, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(op) is not None:
            v = meta[op]
            parts.append(f"{sym} {v}" if isinstance(v, int) and abs(v) < 10**10
                         else f"{sym} {v:g}")
    return " and ".join(parts)


def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return _g3(value)
    if isinstance(value, (dict, list)):
        return "a table" if isinstance(value, dict) else "an array"
    return str(value)


_g3 = g3


def _check_value(dotted: str, value: Any, tp: type, nullable: bool, meta: dict,
                 base_dir: Path | None) -> tuple[Any, list[str]]:
    """Return (coerced value, problems) for one key."""
    if value is None and nullable:
        return None, []
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    ok = isinstance(value, tp) and not (tp is not bool and isinstance(value, bool))
    if not ok:
        return value, [f"{_fmt(value)} is not {_type_word(tp)}; expected {_type_word(tp)}"
                       + (f" [{meta['unit']}]" if meta.get("unit") else "")]
    problems = []
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    if tp is float and not math.isfinite(value):
        problems.append(f"{_fmt(value)} is not a finite number")
    elif tp in (float, int):
        bad = ((meta["gt"] is not None and not value > meta["gt"])
               or (meta["ge"] is not None and not value >= meta["ge"])
               or (meta["lt"] is not None and not value < meta["lt"])
               or (meta["le"] is not None and not value <= meta["le"]))
        if bad:
            problems.append(f"must be {_range_text(meta)}{unit}, got {_fmt(value)}")
    if meta.get("choices") and value not in meta["choices"]:
        opts = ", ".join(f'"{c}"' for c in meta["choices"])
        close = difflib.get_close_matches(str(value), meta["choices"], n=1)
        hint = f' (did you mean "{close[0]}"?)' if close else ""
        problems.append(f"must be one of {opts}, got {_fmt(value)}{hint}")
    if meta.get("file") and value:
        p = Path(value)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if p.is_dir():
            problems.append(f"file {_fmt(value)} is a folder, expected a file (looked for {p})")
        elif p.exists() and not p.is_file():
            problems.append(f"file {_fmt(value)} is not a regular file (a pipe or a device?), "
                            f"expected a file (looked for {p})")
        elif not p.is_file():
            problems.append(f"file {_fmt(value)} does not exist (looked for {p})")
        else:
            value = str(p.resolve())
    return value, problems


def _unknown(dotted_prefix: str, name: str, known: list[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    hint = f' (did you mean "{close[0]}"?)' if close else ""
    where = f"in [{dotted_prefix}]" if dotted_prefix else "at the top level"
    return f"unknown key {where}{hint}; known keys: {', '.join(known)}"


def _build(cls, raw: dict, prefix: str, file: str, base_dir: Path | None,
           problems: list[Problem]):
    hints = _hints(cls)
    known = [f.name for f in fields(cls)]
    for name in raw:
        if name not in known:
            dotted = f"{prefix}.{name}" if prefix else name
            problems.append(Problem(dotted, _unknown(prefix, name, known), file))
    values = {}
    for f in fields(cls):
        dotted = f"{prefix}.{f.name}" if prefix else f.name
        tp = hints[f.name]
        if isinstance(tp, type) and tp in _SECTION_TYPES.values():
            sub = raw.get(f.name, {})
            if not isinstance(sub, dict):
                problems.append(Problem(dotted, f"must be a table [{dotted}], got {_fmt(sub)}",
                                        file))
                sub = {}
            values[f.name] = _build(tp, sub, dotted, file, base_dir, problems)
            continue
        if f.name not in raw:
            continue
        base, nullable = _base_type(tp)
        value, errs = _check_value(dotted, raw[f.name], base, nullable, f.metadata, base_dir)
        for e in errs:
            problems.append(Problem(dotted, e, file))
        values[f.name] = value
    try:
        return cls(**values)
    except TypeError:  # a wrong type already reported; fall back to defaults
        return cls()


def _cross_checks(deck: Deck, file: str) -> list[Problem]:
    """Rules that involve more than one key."""
    out = []
    s = deck.specimen
    if s.shape == "cylinder":
        if s.diameter is None:
            out.append(Problem("specimen.diameter", 'is required for shape = "cylinder"', file))
        for k in ("width", "depth"):
            if getattr(s, k) is not None:
                out.append(Problem(f"specimen.{k}", 'applies only to shape = "box"; remove it '
                                   'or set specimen.shape = "box"', file))
    else:
        for k in ("width", "depth"):
            if getattr(s, k) is None:
                out.append(Problem(f"specimen.{k}", 'is required for shape = "box"', file))
    m = deck.material
    programme = programme_class(deck.loading.programme)
    out += with_file(programme.check(deck), file)
    if m.strength_spread > 0 and m.strength_distribution == "none":
        out.append(Problem("material.strength_spread", f"{_g3(m.strength_spread)} has no "
                           "effect with material.strength_distribution = \"none\": set "
                           "strength_distribution = \"weibull\" or \"lognormal\", or remove "
                           "strength_spread", file))
    if m.rotations == "blocked":
        for f in fields(Material):
            value = getattr(m, f.name)
            if f.name.startswith(("rolling_", "twisting_")) and value != f.default:
                out.append(Problem(f"material.{f.name}", f"{_g3(value)} has no effect with "
                                   "material.rotations = \"blocked\": set rotations = "
                                   f"\"free\", or remove {f.name}", file))
    if m.rate_law == "none":
        for name in ("rate_reference", "rate_exponent", "rate_filter_time",
                     "rate_energy_exponent"):
            value, default = getattr(m, name), Material.__dataclass_fields__[name].default
            if value != default:
                out.append(Problem(f"material.{name}", f"{_g3(value)} has no effect with "
                                   "material.rate_law = \"none\": set rate_law = \"power\", or "
                                   f"remove {name}", file))
    if m.softening_law != "bilinear":
        for name in ("link_ductility", "knee_stress", "knee_opening"):
            value, default = getattr(m, name), Material.__dataclass_fields__[name].default
            if value != default:
                shown = f'"{value}"' if isinstance(value, str) else _g3(value)
                out.append(Problem(f"material.{name}", f"{shown} has no effect with "
                                   f"material.softening_law = \"{m.softening_law}\": set "
                                   f"softening_law = \"bilinear\", or remove {name}", file))
    out += with_file(programme.keys_without_effect(deck), file)
    if m.stiffness_law == "affine" and m.stiffness_ratio == 0 and m.poisson_ratio >= 0.25:
        out.append(Problem("material.poisson_ratio", f"the affine stiffness law reaches at most "
                           f"0.25, got {m.poisson_ratio:g}; use stiffness_law = \"paper\" or "
                           "set material.stiffness_ratio", file))
    if s.radius_min > s.radius_max:
        out.append(Problem("specimen.radius_min", f"must be <= specimen.radius_max "
                           f"({s.radius_max:g} m), got {s.radius_min:g}", file))
    elif s.radius_min * MAX_RADIUS_SPREAD < s.radius_max:
        out.append(Problem("specimen.radius_min", f"must be >= specimen.radius_max / "
                           f"{MAX_RADIUS_SPREAD} ({s.radius_max / MAX_RADIUS_SPREAD:g} m), got "
                           f"{s.radius_min:g}", file))
    sizes = [v for v in ((s.diameter if s.shape == "cylinder" else None), s.width, s.depth,
                         s.height) if v is not None]
    if sizes and 2 * s.radius_max >= min(sizes):
        out.append(Problem("specimen.radius_max", f"an element of diameter {2 * s.radius_max:g} m "
                           f"does not fit in the specimen (smallest size {min(sizes):g} m)", file))
    return out


MIN_TIMESTEP = 1e-3  # run.timestep at least this fraction of the critical step


def check_built(deck: Deck, dt: float, dt_crit: float) -> None:
    """The checks that need the built specimen's time step (before anything is written):
    the explicit step against the critical one, then the programme's
    (``Programme.check_built``: a servo's settings, the history rows over the loading).
    Raises DeckError with every problem."""
    out = []
    ld, g = deck.loading, _g3
    if 0 < deck.run.timestep < MIN_TIMESTEP * dt_crit:
        out.append(Problem("run.timestep", f"{g(deck.run.timestep)} s is below "
                           f"{MIN_TIMESTEP:g} of the critical time step {g(dt_crit)} s; expected "
                           f"0 (derived) or {g(MIN_TIMESTEP * dt_crit)} to {g(dt_crit)} s"))
    out += programme_class(ld.programme).check_built(deck, dt)
    if out:
        raise DeckError(out)


# --------------------------------------------------------------------------------------------
# public API

def read_toml(path: str | os.PathLike) -> dict:
    """Parse a TOML file, turning every failure into a DeckError that names the file."""
    p = Path(path)
    name = str(path)
    if not p.exists():
        raise DeckError(Problem("", f"deck file does not exist", name))
    if p.is_dir():
        raise DeckError(Problem("", "is a folder, expected a TOML deck file", name))
    if not p.is_file():  # a FIFO, a device, a socket: reading could wait forever or never end
        raise DeckError(Problem("", "is not a regular file (a pipe or a device?), expected a "
                                "TOML deck file", name))
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_DECK_BYTES + 1)
    except OSError as exc:
        raise DeckError(Problem("", f"cannot read the deck: {exc.strerror or exc}", name)) from None
    if len(data) > MAX_DECK_BYTES:
        raise DeckError(Problem("", f"is larger than {MAX_DECK_BYTES >> 20} MiB; expected a "
                                "TOML deck (a small text file)", name))
    if not data.strip():
        raise DeckError(Problem("", f"the deck is empty; `sdec new {PROGRAMMES[0]}` prints "
                                "a template", name))
    if b"\x00" in data:
        raise DeckError(Problem("", "is a binary file, not a TOML deck", name))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DeckError(Problem("", f"is not UTF-8 text (byte {exc.start}); a TOML deck must "
                                "be UTF-8", name)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DeckError(Problem("", f"TOML syntax error: {exc}", name)) from None
    except RecursionError:
        raise DeckError(Problem("", _TOO_DEEP, name)) from None


_TOO_DEEP = ("arrays or tables are nested too deeply (hundreds of levels); expected sections "
             "of plain values")


def parse_deck(raw: dict, file: str = "", base_dir: Path | None = None) -> Deck:
    """Validate a parsed TOML mapping into a Deck, or raise DeckError with every problem."""
    problems: list[Problem] = []
    deck = _build(Deck, raw, "", file, base_dir, problems)
    if not problems:
        problems.extend(_cross_checks(deck, file))
    if problems:
        raise DeckError(problems)
    return deck


def parse_override(item: str) -> tuple[str, Any]:
    """``key.path=value`` -> (key path, value parsed as a TOML value; bare words are strings)."""
    if "=" not in item:
        raise DeckError(Problem("--set", f"expected KEY=VALUE, got {item!r}"))
    dotted, text = item.split("=", 1)
    dotted = dotted.strip()
    text = text.strip()
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", dotted):
        raise DeckError(Problem("--set", f"{dotted!r} is not a dotted deck key like "
                                "material.tensile_strength"))
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except RecursionError:
        raise DeckError(Problem(dotted, f"--set value: {_TOO_DEEP}")) from None
    except tomllib.TOMLDecodeError:
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_./-]*", text):
            value = text  # a bare word: a string, e.g. loading.programme=tension
        else:
            raise DeckError(Problem(dotted, f"--set value {text!r} is not a TOML value "
                                    "(number, true/false, or quoted string)")) from None
    return dotted, value


def apply_overrides(raw: dict, overrides: list[str]) -> dict:
    """Return a copy of ``raw`` with ``--set`` overrides applied (validated later, with the rest).

    A whole section given as a table (``--set 'material={young_modulus=3e10}'``) is merged
    into the deck's section: the keys it names change, the others keep the deck's values."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    problems = []
    for item in overrides:
        try:
            dotted, value = parse_override(item)
        except DeckError as exc:
            problems.extend(exc.problems)
            continue
        parts = dotted.split(".")
        if len(parts) == 1:
            old = out.get(dotted)
            if dotted in _SECTION_TYPES and isinstance(value, dict) and isinstance(old, dict):
                value = {**old, **value}  # a whole table merges: the keys it gives change
            out[dotted] = value
            continue
        section, name = parts[0], ".".join(parts[1:])
        if section not in _SECTION_TYPES:
            problems.append(Problem(dotted, "--set: " + _unknown("", section,
                                                                 list(_SECTION_TYPES))))
            continue
        if len(parts) != 2:
            problems.append(Problem(dotted, f"--set: [{section}] has no sub-tables"))
            continue
        sub = out.setdefault(section, {})
        if not isinstance(sub, dict):
            problems.append(Problem(section, "must be a table"))
            continue
        sub[name] = value
    if problems:
        raise DeckError(problems)
    return out


def load_deck(path: str | os.PathLike, overrides: list[str] | tuple = ()) -> Deck:
    """Read, override and validate a deck file."""
    raw = read_toml(path)
    raw = apply_overrides(raw, list(overrides))
    try:
        return parse_deck(raw, str(path), Path(path).resolve().parent)
    except DeckError as exc:
        # a bad value given on the command line is blamed on --set, not on the file
        given = {parse_override(o)[0] for o in overrides}

        def from_set(p: Problem) -> bool:  # the key, or a key of a table given whole
            return p.key in given or p.key.split(".")[0] in given

        if not any(from_set(p) for p in exc.problems):
            raise
        raise type(exc)([replace(p, file="--set") if from_set(p) else p
                         for p in exc.problems]) from None


def _drop_none(d: dict) -> dict:
    return {k: (_drop_none(v) if isinstance(v, dict) else v) for k, v in d.items()
            if v is not None}


def resolved_dict(deck: Deck) -> dict:
    """The deck with every default filled, as a TOML-able dict (None values left out)."""
    d = asdict(replace(deck, sdec_version=__version__))
    d["loading"]["damping"] = deck.damping
    return _drop_none(d)


def section_dict(deck: Deck, name: str) -> dict:
    return _drop_none(asdict(getattr(deck, name)))


# --------------------------------------------------------------------------------------------
# templates and documentation, generated from the schema

_SKIP_IN_TEMPLATE = {"sdec_version"}


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        r = repr(v)
        if v != 0 and math.isfinite(v) and (abs(v) >= 1e5 or abs(v) < 1e-3):
            mant, exp = f"{v:.15e}".split("e")
            mant = mant.rstrip("0").rstrip(".")
            short = f"{mant}e{int(exp)}"
            if float(short) == v:
                return short
        return r if ("e" in r or "." in r or "inf" in r or "nan" in r) else r + ".0"
    return str(v)


def _key_comment(f, tp) -> str:
    meta = f.metadata
    bits = [meta["doc"]]
    if meta.get("unit"):
        bits.append(f"[{meta['unit']}]")
    rng = _range_text(meta)
    if rng:
        bits.append(f"({rng})")
    if meta.get("choices"):
        bits.append("(" + " | ".join(meta["choices"]) + ")")
    return " ".join(bits)


def template(programme: str) -> str:
    """A commented deck for a programme that passes ``sdec check``."""
    from sdec_cli.programmes.registry import REGISTRY

    entry = REGISTRY[programme]
    reads = programme_class(programme).keys
    values = {sec: dict(v) for sec, v in entry.template.items()}
    values.setdefault("loading", {})["programme"] = programme
    lines = [f"# sdec deck: {programme} (generated by `sdec new {programme}`)",
             "# Units are SI; angles in degrees. Every key is optional: defaults are shown.",
             "# Reference: docs/deck.md", "",
             f'title = "{programme} test, Table 1 of Hentz et al. (2004)"', ""]
    for section, cls in _SECTION_TYPES.items():
        lines.append(f"[{section}]  # {cls.__doc__.strip()}")
        hints = _hints(cls)
        for f in fields(cls):
            value = values.get(section, {}).get(f.name, f.default)
            if section == "loading" and f.name != "programme" and f.name not in reads:
                continue  # a key of another programme
            comment = _key_comment(f, hints[f.name])
            if value is None:
                lines.append(f"# {f.name} =   # {comment}")
            else:
                lines.append(f"{f.name} = {_toml_value(value)}  # {comment}")
        lines.append("")
    return "\n".join(lines)


def reference_markdown() -> str:
    """docs/deck.md, generated from the schema."""
    from sdec_cli.programmes import programme_classes

    out = ["# Deck reference", "",
           "<!-- generated by `python -m sdec_cli.deck` from sdec_cli/deck.py: do not edit -->",
           "", "A deck is a TOML file with the sections below; every key is optional and SI "
           "units are used throughout (angles in degrees). Unknown keys are errors. Any key can "
           "be overridden from the command line with `--set section.key=value` (the value is "
           "read as a TOML value; bare words are strings).", "",
           "Top-level keys: `title` (free text) and `sdec_version` (written into resolved "
           "decks, informational).", ""]
    for section, cls in _SECTION_TYPES.items():
        out += [f"## [{section}]", "", cls.__doc__.strip(), "",
                "| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
        hints = _hints(cls)
        for f in fields(cls):
            meta = f.metadata
            base, _ = _base_type(hints[f.name])
            allowed = _range_text(meta) or ("one of " + ", ".join(f"`{c}`" for c in
                                                                   meta["choices"])
                                            if meta.get("choices") else _type_word(base))
            default = "(none)" if f.default is None else f"`{_toml_value(f.default)}`"
            doc = meta["doc"]
            if section == "loading" and f.name != "programme":
                users = [c.name for c in programme_classes() if f.name in c.keys]
                doc += " *(read by: " + ", ".join(users) + ")*"
            out.append(f"| `{f.name}` | {default} | {meta.get('unit') or ''} | {allowed} | "
                       f"{doc} |")
        out.append("")
    out += ["## Rules across keys", "",
            '- `specimen.shape = "cylinder"` needs `diameter` and forbids `width`, `depth`; '
            '`"box"` needs `width` and `depth`.',
            "- `specimen.radius_max / 1000 <= specimen.radius_min <= specimen.radius_max`, and "
            "the largest element must fit in the specimen (which holds at most 20 000 000 "
            "elements)."]
    rules = [line for c in programme_classes() for line in c.rules_doc]
    out += list(dict.fromkeys(rules))  # a line several programmes inherit, once
    files = [f"`{f.name}`" for cls in (Specimen, Loading) for f in fields(cls)
             if f.metadata.get("file")]
    dynamic = [f"`{c.name}`" for c in programme_classes() if not c.quasistatic]
    out += [f"- `run.timestep`, when given, at least {MIN_TIMESTEP:g} of the critical step "
            "(checked after the build) and at most the critical step.",
            "- A key given another value than its default must have an effect: "
            "`material.strength_spread > 0` needs `strength_distribution = \"weibull\"` or "
            "`\"lognormal\"`; `rolling_*` and `twisting_*` need `rotations = \"free\"`; "
            "`link_ductility`, `knee_stress` and `knee_opening` need "
            "`softening_law = \"bilinear\"`; "
            "of the `[loading]` keys a programme reads (*read by* above; the "
            "keys of other programmes are allowed, so that one deck runs several), a key "
            "that needs another one (*needs* in the rules above) is refused without it.",
            "- `--set section={key=value, ...}` (a whole table) changes the keys it names and "
            "keeps the others of the deck.",
            f"- Files ({', '.join(files)}) are relative to the deck's folder and must exist.",
            "- `loading.damping` defaults to 0.4 for quasistatic programmes and 0 for "
            f"dynamic ones ({', '.join(dynamic)}); the resolved deck states the value used.", ""]
    return "\n".join(out)


if __name__ == "__main__":  # regenerate docs/deck.md
    target = Path(__file__).resolve().parent.parent / "docs" / "deck.md"
    target.write_text(reference_markdown())
    print(f"wrote {target}")
