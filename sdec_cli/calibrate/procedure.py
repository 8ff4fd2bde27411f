"""The identification procedure (Hentz et al. 2004, "Results: Elasticity", "Energy Criterion",
"Results: Rupture"; docs/model.md) and the formulas it rests on.

1. **Samples.**  N packings that differ only in their seed: ``run.seed + k``, k = 0..N-1.
2. **Affine estimate** (builds only, no run): on each packing the stiffness ratio xi whose Voigt
   Poisson ratio is the target, and the energy factor that makes its Voigt modulus the target.
3. **Elasticity before / after the energy criterion.**  Compression with strengths set out of
   reach (T = c = 1e15 Pa), a short strain (3e-4), no post-peak stop; per sample E_app and nu.
   Per sample ``e = (E / E_app)(S / S_app)(l_app / l)`` (eq. 21).  Our stress divides the platen
   force by the nominal section and our strain the gap change by the nominal height, so
   ``S_app = S`` and ``l_app = l`` and eq. 21 reduces to ``e = E / E_app`` (times the factor the
   sample already had).  It is checked against eq. 20: the continuum strain energy
   ``E_sc = E eps^2 V / 2`` at the run's final strain over the stored elastic energy of its last
   history row.  Every A_int of the sample is multiplied by its e (``material.energy_factor``)
   and the runs are repeated ("after").
4. **Identification** in the order of docs/model.md: xi for nu (linear secant; the affine xi is
   the first guess) together with e for E (eq. 21 per sample, with the affine prediction of how
   E moves with xi); then the strengths and the energy **jointly**: Newton steps on
   ``(ln T, ln c, ln P) -> (ln sigma_t, ln sigma_c, ln G)`` from the same tension and compression
   rounds, ``P`` the link fracture energy G_l and ``G`` the crack fracture energy (gauge-controlled
   tension followed to 5 % of the peak) when ``softening_law = "fracture_energy"``, ``P = beta + 1``
   and ``G`` the total G_f with the paper's law.  The Jacobian starts from the scaling of the
   link law (:data:`PRIOR_JACOBIAN`) and is refined by Broyden updates from the rounds already
   run.  The rounds first run on the first ``subset`` samples until the next Newton step would
   change no parameter by more than :data:`SOLVE_STEP`, then on all samples (reusing the
   subset's runs at the same parameters), with a Newton correction if a target is still missed.  The peak strain
   in units of sigma_t/E is checked, not identified: no parameter of the deck moves it apart
   from the others.  The final parameters are always ones that were run, never an untested guess.

:class:`Calibration` holds the state of one calibration (rounds, parameters, the elastic and
strength rounds that the reports are made of) and hands each round of samples to an executor
(:class:`sdec_cli.calibrate.samples.SampleRunner`); it writes nothing.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from sdec_cli import portable
from sdec_cli.calibrate.samples import ELASTIC_STRENGTH, FOLLOWED_TO
from sdec_cli.deck import Deck, resolved_dict
from sdec_cli.errors import SdecError
from sdec_cli.specimen.links import paper_kappa
from sdec_cli.programmes import programme_class
from sdec_cli.programmes.registry import COMPRESSION, TENSION

ELASTIC_STRAIN = 3e-4
# compression runs of the identification stop once the stress is back below this fraction of
# the peak (only sigma_c is needed; the deck's value is used if it stops earlier)
COMPRESSION_STOP_POST_PEAK = 0.8
# tension runs stop below 5 % of the peak: G_f counts dissipation down to there (uniaxial.py)
TENSION_STOP_POST_PEAK = FOLLOWED_TO
MAX_STEP_FACTOR = 4.0  # a secant step changes a parameter by at most this factor
NEWTON_STEP_FACTOR = 2.0  # a Newton step of the strengths: at most a factor 2 per parameter
# the gauge-controlled tension runs stop below 5 % of the peak or at this gauge strain
TENSION_GAUGE_STRAIN = 0.01
# the strength rounds on the subset stop once the next Newton step would change no parameter
# by more than this (and every target holds): two calibrations from different first guesses
# then end within about this of each other
SOLVE_STEP = 0.01
SUBSET = 2  # samples of the first strength rounds (the first seeds)
# First Jacobians d ln(sigma_t, sigma_c, G) / d ln(T, c, P), refined by Broyden updates.
# fracture_energy (P = G_l, G the crack energy): T, c x s with G_l x s^2 scales stresses by s and
# energies by s^2 (every link keeps its beta), so each row r satisfies r . (1, 1, 2) = (1, 1, 2);
# a higher G_l raises sigma_t (docs/fracture.md: G_l 3.4 -> 10, sigma_t x 1.6) and moves the
# crack energy about in proportion.  paper (P = beta + 1, G the total G_f): T, c x s at fixed
# beta scales stresses by s and energies by s^2, r . (1, 1, 0) = (1, 1, 2); sigma_t grows as
# (beta + 1)^0.3-0.4 at fixed T (beta 1 -> 40: 2.7 -> 10.3 MPa), the link energy as (beta + 1).
PRIOR_JACOBIAN = {
    "fracture_energy": ((0.3, 0.0, 0.35), (0.1, 0.6, 0.15), (0.1, 0.0, 0.95)),
    "paper": ((1.0, 0.0, 0.3), (0.4, 0.6, 0.1), (2.0, 0.0, 1.0)),
}
# the parameter P and the energy measure of each softening law
ENERGY_PARAMETER = {"fracture_energy": "link_fracture_energy", "paper": "softening_factor"}
ENERGY_MEASURE = {"fracture_energy": "crack_fracture_energy_J_per_m2",
                  "paper": "fracture_energy_J_per_m2"}
ENERGY_TOLERANCE = {"fracture_energy": 0.30, "paper": 0.20}  # issue 13: crack G_f within 30 %
# the energy measures a calibration may aim at (Targets.fracture_energy_measure); the work of
# fracture is the laboratory's G_F (issue 23: within 20 %)
ENERGY_MEASURES = ("crack_fracture_energy_J_per_m2", "fracture_energy_J_per_m2",
                   "work_of_fracture_J_per_m2")
WORK_OF_FRACTURE_TOLERANCE = 0.20


# --------------------------------------------------------------------------------------------
# targets, statistics, the formulas

@dataclass(frozen=True)
class Targets:
    """What the sample means must reach.  ``None``: the deck's young_modulus / poisson_ratio,
    the energy measure of the deck's softening law (the crack energy, or the paper's total
    G_f) and its tolerance (30 % for the crack energy, 20 % for the paper's total G_f and for
    the work of fracture).  ``fracture_energy_measure`` may name another of
    :data:`ENERGY_MEASURES`.  ``peak_strain_over_elastic`` is an upper bound on the tensile
    strain at the peak in units of sigma_t / E (checked and reported, not identified)."""

    young_modulus: float | None = None
    poisson_ratio: float | None = None
    compressive_strength: float = 50e6
    tensile_strength: float = 5e6
    fracture_energy: float = 60.0
    elastic_tolerance: float = 0.03
    strength_tolerance: float = 0.05
    fracture_energy_tolerance: float | None = None
    fracture_energy_measure: str | None = None
    peak_strain_over_elastic: float = 1.3
    # every tension sample followed past its peak down to 5 % of it (gauge control), so that
    # its energy is complete
    require_post_peak: bool = True

    def resolved(self, deck: Deck) -> "Targets":
        law = deck.material.softening_law
        measure = self.fracture_energy_measure or ENERGY_MEASURE[law]
        tol = (WORK_OF_FRACTURE_TOLERANCE if measure == "work_of_fracture_J_per_m2"
               else ENERGY_TOLERANCE[law])
        return replace(self, fracture_energy_measure=measure,
                       young_modulus=self.young_modulus or deck.material.young_modulus,
                       poisson_ratio=(deck.material.poisson_ratio if self.poisson_ratio is None
                                      else self.poisson_ratio),
                       fracture_energy_tolerance=(tol if self.fracture_energy_tolerance is None
                                                  else self.fracture_energy_tolerance))


def energy_factor(e_target_modulus: float, e_app: float, section: float = 1.0,
                  section_app: float | None = None, length: float = 1.0,
                  length_app: float | None = None, current: float = 1.0) -> float:
    """Eq. 21: ``e = (E / E_app)(S / S_app)(l_app / l)``, times the factor the sample had.

    ``S_app`` and ``l_app`` default to S and l: sdec's stress and strain use the nominal section
    and height, so the apparent section and length of the discrete sample are the nominal ones.
    """
    section_app = section if section_app is None else section_app
    length_app = length if length_app is None else length_app
    return current * (e_target_modulus / e_app) * (section / section_app) * (length_app / length)


def energy_ratio(young_modulus: float, strain: float, volume: float, stored: float) -> float:
    """Eq. 20 check: continuum strain energy ``E eps^2 V / 2`` over the stored discrete one."""
    return 0.5 * young_modulus * strain * strain * volume / stored


def set_statistics(values) -> dict:
    """Mean, min, max, dispersion ``(max - min) / mean`` and the (population, ddof = 0)
    standard deviation of ``value / mean`` - the paper's two measures of scatter."""
    v = np.asarray(list(values), dtype=float)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        return {"mean": math.nan, "min": math.nan, "max": math.nan, "dispersion": math.nan,
                "std_of_ratio_to_mean": math.nan}
    m = float(v.mean())
    return {"mean": m, "min": float(v.min()), "max": float(v.max()),
            "dispersion": float((v.max() - v.min()) / m) if m else math.nan,
            "std_of_ratio_to_mean": float(np.std(v / m)) if m else math.nan}


def affine_modulus_shape(xi: float) -> float:
    """How the affine (isotropic Voigt) modulus of the paper law varies with xi at fixed E, e:
    ``kappa(xi) / E * (2 + 3 xi) / (3 (4 + xi))`` (eqs. 6-7 and docs/model.md)."""
    return paper_kappa(1.0, xi) * (2 + 3 * xi) / (3 * (4 + xi))


def secant_log(history: list[tuple[float, float]], target: float, slope: float,
               max_factor: float = MAX_STEP_FACTOR) -> tuple[float, float]:
    """Next parameter for a response ``y(p) ~ p^k`` (p, y > 0): a secant step in log-log.

    ``k`` comes from the last two points when they give a usable slope (0.05..5), else
    ``slope``; the step is clamped to a factor ``max_factor``.  Returns (next p, k used)."""
    p1, y1 = history[-1]
    k = slope
    if len(history) >= 2:
        p0, y0 = history[-2]
        if p0 > 0 and p1 > 0 and y0 > 0 and y1 > 0 and p0 != p1:
            est = ((portable.log_(y1) - portable.log_(y0))
                   / (portable.log_(p1) - portable.log_(p0)))
            if math.isfinite(est) and 0.05 < est < 5.0:
                k = est
    if not (y1 > 0 and math.isfinite(y1)):
        return p1 * max_factor, k
    factor = portable.pow_(target / y1, 1.0 / k)
    return p1 * min(max(factor, 1.0 / max_factor), max_factor), k


def secant_linear(history: list[tuple[float, float]], target: float, slope: float,
                  lo: float, hi: float) -> tuple[float, float]:
    """Next parameter by a linear secant (the last two points, else ``slope``), within
    [lo, hi].  Returns (next p, slope used)."""
    p1, y1 = history[-1]
    s = slope
    if len(history) >= 2:
        p0, y0 = history[-2]
        if p0 != p1 and y0 != y1 and math.isfinite(y0):
            est = (y1 - y0) / (p1 - p0)
            if math.isfinite(est) and est * slope > 0:  # same sign as expected
                s = est
    return min(max(p1 + (target - y1) / s, lo), hi), s


def broyden_update(jac: np.ndarray, dx: np.ndarray, df: np.ndarray) -> np.ndarray:
    """Broyden's rank-one update: the Jacobian that maps the last step ``dx`` onto the change
    ``df`` it caused, unchanged across ``dx``.  Kept only if its diagonal stays positive
    (each parameter raises its own measure) and it stays well conditioned; else ``jac``."""
    if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(df))) or portable.dot(dx, dx) < 1e-12:
        return jac
    new = jac + np.outer(df - portable.matvec(jac, dx), dx) / portable.dot(dx, dx)
    if np.min(np.diag(new)) < 0.05 or portable.cond(new) > 1e3:
        return jac
    return new


def newton_step(jac: np.ndarray, f: np.ndarray, goal: np.ndarray,
                max_factor: float = NEWTON_STEP_FACTOR) -> np.ndarray:
    """The Newton step ``dx = J^-1 (goal - f)`` in log space, shortened (keeping its direction)
    so that no parameter changes by more than ``max_factor``."""
    try:
        dx = portable.solve(jac, goal - f)
    except np.linalg.LinAlgError:  # singular: each parameter for its own measure
        dx = (goal - f) / np.diag(jac)
    lim = portable.log_(max_factor)
    if np.max(np.abs(dx)) > lim:
        dx = dx * (lim / np.max(np.abs(dx)))
    return dx


# --------------------------------------------------------------------------------------------
# the calibration

@dataclass(frozen=True)
class Params:
    """The local parameters being identified; ``energy_factor`` is per seed."""

    xi: float
    tensile_strength: float
    cohesion: float
    internal_friction: float
    softening_factor: float
    link_fracture_energy: float
    energy_factor: tuple  # ((seed, e), ...)

    def e(self, seed: int) -> float:
        return dict(self.energy_factor)[seed]

    def as_dict(self) -> dict:
        return {"stiffness_ratio": self.xi, "tensile_strength_Pa": self.tensile_strength,
                "cohesion_Pa": self.cohesion, "internal_friction_deg": self.internal_friction,
                "softening_factor": self.softening_factor,
                "link_fracture_energy_J_per_m2": self.link_fracture_energy,
                "energy_factor": [e for _, e in self.energy_factor]}


class _Stopped(SdecError):
    """A sample failed twice."""


class Calibration:
    """The procedure of the module docstring on one deck and a list of seeds.

    ``iterations``: strength rounds on the subset at most; ``passes``: strength rounds on all
    samples at most (the first at the subset's result, then Newton corrections)."""

    def __init__(self, deck: Deck, deck_path: str, seeds: list[int], targets: Targets,
                 executor, log, iterations: int, passes: int, elastic_only: bool,
                 elastic_strain: float, subset: int = SUBSET):
        self.deck, self.deck_path, self.seeds, self.t = deck, deck_path, seeds, targets
        self.ex, self.log = executor, log
        self.iterations, self.passes = iterations, passes
        self.elastic_only, self.elastic_strain = elastic_only, elastic_strain
        self.subset = max(1, min(int(subset), len(seeds)))
        self.rounds: list[dict] = []
        self._cache: dict = {}  # one run per (kind, parameters, seed): rounds share runs
        self.affine: list[dict] = []
        m = deck.material
        self.law = m.softening_law  # "paper" or "fracture_energy" (checked by the deck)
        self.energy_key = targets.fracture_energy_measure or ENERGY_MEASURE[self.law]
        self.jacobian = np.array(PRIOR_JACOBIAN[self.law], dtype=float)
        self.stage_notes: list[str] = []
        self.params = Params(xi=m.stiffness_ratio, tensile_strength=m.tensile_strength,
                             cohesion=m.cohesion, internal_friction=m.internal_friction,
                             softening_factor=m.softening_factor,
                             link_fracture_energy=m.link_fracture_energy,
                             energy_factor=tuple((s, m.energy_factor) for s in seeds))
        self.first_guess = self.params
        self.base = self._quasistatic_base()
        self.before = self.after = self.elastic_final = None
        self.tension_final = self.compression_final = None
        self.e_eq20: dict = {}
        self.t0 = time.perf_counter()

    # -- sample decks ------------------------------------------------------------------------
    def _quasistatic_base(self) -> dict:
        base = resolved_dict(self.deck)
        # a dynamic programme's deck: quasistatic defaults for the tests
        if not programme_class(self.deck.loading.programme).quasistatic:
            base["loading"] = resolved_dict(Deck())["loading"]
        return base

    def sample_dict(self, kind: str, p: Params, seed: int) -> dict:
        d = copy.deepcopy(self.base)
        mat, ld = d["material"], d["loading"]
        t = self.t
        mat.update(stiffness_ratio=p.xi, energy_factor=p.e(seed),
                   tensile_strength=p.tensile_strength, cohesion=p.cohesion,
                   internal_friction=p.internal_friction, softening_factor=p.softening_factor,
                   link_fracture_energy=p.link_fracture_energy)
        ld["hold_time"] = 0.0
        if kind == "elastic":
            mat.update(tensile_strength=ELASTIC_STRENGTH, cohesion=ELASTIC_STRENGTH)
            ld.update(programme=COMPRESSION, control="platen", stop_strain=self.elastic_strain,
                      stop_post_peak=0.0)
        elif kind == TENSION:
            # crack-opening control (a snap-back is followed, not avoided), down to 5 % of the
            # peak; the limit on the gauge strain is a safety net: at least 0.01, 15 elastic
            # peak strains and 2.5 times the strain at which a paper link breaks (eqs. 6, 10)
            kappa = paper_kappa(self.deck.material.young_modulus, p.xi)
            limit = max(TENSION_GAUGE_STRAIN, 15.0 * t.tensile_strength / t.young_modulus)
            if self.law == "paper":
                limit = max(limit, 2.5 * (p.softening_factor + 1.0) * p.tensile_strength / kappa)
            ld.update(programme=TENSION, control="gauge",
                      stop_post_peak=TENSION_STOP_POST_PEAK, stop_strain=min(0.05, limit))
        else:  # compression: the peak only, so the run stops soon after it
            ld.update(programme=COMPRESSION, control="platen",
                      stop_post_peak=max(COMPRESSION_STOP_POST_PEAK, ld["stop_post_peak"]),
                      stop_strain=max(ld["stop_strain"],
                                      4.0 * t.compressive_strength / t.young_modulus))
        d["run"]["seed"] = int(seed)
        d["run"]["threads"] = 1  # the samples are the parallelism; same numbers everywhere
        return d

    # -- rounds ------------------------------------------------------------------------------
    def _key(self, kind: str, p: Params, seed: int) -> tuple:
        if kind == "elastic":  # strengths do not enter an elastic run
            return (kind, seed, p.xi, p.e(seed))
        return (kind, seed, p.xi, p.e(seed), p.tensile_strength, p.cohesion,
                p.internal_friction, p.softening_factor, p.link_fracture_energy)

    def run_tasks(self, fn: str, label: str, tasks: list[tuple[int, dict]]) -> list[dict]:
        results: list = [None] * len(tasks)
        n = len(tasks)
        count = [0]

        def done(index, seed, res):
            count[0] += 1
            results[index] = res
            self.log(f"  [{label}] run {count[0]}/{n} (seed {seed}) done in "
                     f"{res.get('wall_s', 0):.1f} s{_brief(res)}")

        def failed(index, seed, attempt, exc):
            what = f"{type(exc).__name__}: {exc}".strip()
            if attempt >= 2:
                self.log(f"  [{label}] sample seed {seed} failed again ({what}); stopping")
                raise _Stopped(f"calibration stopped: the sample with seed {seed} failed twice "
                               f"in '{label}': {what}")
            self.log(f"  [{label}] sample seed {seed} failed ({what}); retrying once")

        self.ex.run(fn, tasks, done, failed)
        return results

    def measure_many(self, wanted: list[tuple[str, Params]], label: str,
                     seeds: list[int] | None = None) -> list[dict]:
        """One round per (kind, parameters) over ``seeds`` (default: all), the runs not made
        yet submitted together (the workers stay busy), the longest kinds first."""
        seeds = list(self.seeds if seeds is None else seeds)
        order = {COMPRESSION: 0, TENSION: 1, "elastic": 2}
        todo = []
        for kind, p in sorted(wanted, key=lambda w: order[w[0]]):
            for s in seeds:
                key = self._key(kind, p, s)
                if key not in self._cache and key not in [k for k, _ in todo]:
                    todo.append((key, (s, self.sample_dict(kind, p, s))))
        kinds = ", ".join(f"{k}" for k, _ in wanted)
        self.log(f"{label}: {kinds} on {len(seeds)} sample(s), {len(todo)} new run(s) "
                 f"({_params_text(wanted[0][1], self.law)})")
        t0 = time.perf_counter()
        if todo:
            runs = self.run_tasks("run_sample", label, [task for _, task in todo])
            for (key, _), res in zip(todo, runs):
                self._cache[key] = res
        wall = time.perf_counter() - t0
        out = []
        for kind, p in wanted:
            samples = [self._cache[self._key(kind, p, s)] for s in seeds]
            rnd = {"label": label, "kind": kind, "params": p, "samples": samples,
                   "seeds": seeds, "wall_s": wall, "new_runs": len(todo),
                   "stats": _round_stats(kind, samples, self.energy_key)}
            self.rounds.append(rnd)
            self.log(f"{label}: {_stats_text(kind, rnd['stats'])} ({wall:.1f} s)")
            out.append(rnd)
        return out

    def measure(self, kind: str, p: Params, label: str) -> dict:
        return self.measure_many([(kind, p)], label)[0]

    # -- checks ------------------------------------------------------------------------------
    def _rel(self, value: float, target: float) -> float:
        return value / target - 1.0

    def elastic_ok(self, rnd: dict) -> bool:
        s = rnd["stats"]
        return (abs(self._rel(s["E"]["mean"], self.t.young_modulus)) <= self.t.elastic_tolerance
                and abs(self._rel(s["nu"]["mean"], self.t.poisson_ratio))
                <= self.t.elastic_tolerance)

    def strength_errors(self, tens: dict, comp: dict) -> np.ndarray:
        """Relative errors of (sigma_t, sigma_c, G) against their targets."""
        t = self.t
        return np.array([self._rel(tens["stats"]["peak"]["mean"], t.tensile_strength),
                         self._rel(comp["stats"]["peak"]["mean"], t.compressive_strength),
                         self._rel(tens["stats"]["G"]["mean"], t.fracture_energy)])

    def _within(self, tens: dict, comp: dict, tol: np.ndarray, post_peak: bool = True) -> bool:
        err = self.strength_errors(tens, comp)
        ok = bool(np.all(np.isfinite(err)) and np.all(np.abs(err) <= tol))
        if post_peak and self.t.require_post_peak:
            ok = ok and tens["stats"]["followed"] == len(tens["samples"])
        return ok

    def _tolerances(self) -> np.ndarray:
        t = self.t
        return np.array([t.strength_tolerance, t.strength_tolerance,
                         t.fracture_energy_tolerance])

    def _rank(self, tens: dict, comp: dict) -> tuple[bool, float]:
        """How good a candidate is: (rejected, badness); a rejected one (a tension sample
        not followed down to 5 % of its peak: a dynamic drop, K/U above 1 %, or a gauge that
        went back) comes after every candidate that is not, whatever its errors."""
        reason = rejection(tens) if self.t.require_post_peak else ""
        if reason:
            tens["rejected"] = reason
            self.log(f"  candidate rejected: {reason}")
        return bool(reason), self._badness(tens, comp)

    def _badness(self, tens: dict, comp: dict) -> float:
        err = self.strength_errors(tens, comp)
        return float(np.max(np.abs(err) / self._tolerances())) if np.all(
            np.isfinite(err)) else math.inf

    def _check_moduli(self, rnd: dict) -> None:
        bad = [r["seed"] for r in rnd["samples"]
               if not (r["young_modulus_Pa"] > 0 and math.isfinite(r["poisson_ratio"]))]
        if bad:
            raise SdecError(f"{rnd['label']}: no Young's modulus for seed(s) "
                            f"{', '.join(map(str, bad))} (fewer than 3 history rows in the fit "
                            "range); lower output.history_every or raise the elastic strain")

    # -- stages ------------------------------------------------------------------------------
    def run(self) -> None:
        self.stage_affine()
        self.stage_elastic()
        if self.elastic_only:
            self.stage_notes.append("elastic phase only (elastic_only = true): T, c and the "
                                    "softening are the deck's, not identified")
            return
        self.stage_strengths()

    def stage_affine(self) -> None:
        self.log("affine estimate (builds only, no run): xi for nu, e for E on each packing")
        tasks = [(s, self.sample_dict("elastic", self.params, s)) for s in self.seeds]
        self.affine = self.run_tasks("affine_sample", "affine estimate", tasks)
        xi0 = self.affine[0]["xi_deck"]
        if self.params.xi <= 0:  # the deck derives xi from poisson_ratio: make it explicit
            self.params = replace(self.params, xi=xi0)

    def stage_elastic(self) -> None:
        t = self.t
        p = self.params
        before = self.measure("elastic", p, "elastic: before (the deck's xi and e)")
        self._check_moduli(before)
        e_after, self.e_eq20 = {}, {}
        for r in before["samples"]:
            e_after[r["seed"]] = energy_factor(t.young_modulus, r["young_modulus_Pa"],
                                               current=r["energy_factor"])
            self.e_eq20[r["seed"]] = r["energy_factor"] * energy_ratio(
                t.young_modulus, r["final_strain"], r["volume_m3"], r["final_elastic_J"])
        p = replace(p, energy_factor=tuple((s, e_after[s]) for s in self.seeds))
        after = self.measure("elastic", p, "elastic: after the energy criterion (eq. 21)")
        self._check_moduli(after)
        self.before, self.after = before, after
        rnd = after
        hist = [(p.xi, after["stats"]["nu"]["mean"])]
        xi_next = p.xi
        if abs(self._rel(hist[-1][1], t.poisson_ratio)) > t.elastic_tolerance:
            xi_aff = float(np.nanmean([a["xi_affine"] for a in self.affine]))
            if math.isfinite(xi_aff):
                xi_next = xi_aff
            else:  # nu >= 0.25: beyond the affine law; go towards xi -> 0
                xi_next = max(1e-3, 0.25 * p.xi)
        for it in range(1, self.iterations + 1):
            if self.elastic_ok(rnd):
                break
            g = affine_modulus_shape(p.xi) / affine_modulus_shape(xi_next)
            e_new = tuple((r["seed"], p.e(r["seed"]) * t.young_modulus / r["young_modulus_Pa"]
                           * g) for r in rnd["samples"])
            p = replace(p, xi=xi_next, energy_factor=e_new)
            rnd = self.measure("elastic", p, f"elastic: xi and e, step {it}")
            self._check_moduli(rnd)
            hist.append((p.xi, rnd["stats"]["nu"]["mean"]))
            if abs(self._rel(hist[-1][1], t.poisson_ratio)) > t.elastic_tolerance:
                nu_iso = (1 - p.xi) / (4 + p.xi)
                slope = -5.0 / ((4 + p.xi) * (4 + p.xi)) * hist[-1][1] / nu_iso
                xi_next, _ = secant_linear(hist, t.poisson_ratio, slope, 1e-4, 10.0)
            else:
                xi_next = p.xi
        if not self.elastic_ok(rnd):
            self.stage_notes.append(f"elastic targets not reached within {self.iterations} "
                                    "xi/e steps")
        self.elastic_final = rnd
        self.params = p

    # the strengths and the energy, jointly
    def _x(self, p: Params) -> np.ndarray:
        energy = (p.link_fracture_energy if self.law == "fracture_energy"
                  else p.softening_factor + 1.0)
        return np.array([portable.log_(v) for v in (p.tensile_strength, p.cohesion, energy)])

    def _with_x(self, p: Params, x: np.ndarray) -> Params:
        t, c, energy = (portable.exp_(float(v)) for v in x)
        if self.law == "fracture_energy":
            return replace(p, tensile_strength=t, cohesion=c, link_fracture_energy=energy)
        return replace(p, tensile_strength=t, cohesion=c,
                       softening_factor=max(0.0, energy - 1.0))

    def _goal(self) -> np.ndarray:
        t = self.t
        return np.array([portable.log_(v) for v in
                         (t.tensile_strength, t.compressive_strength, t.fracture_energy)])

    @staticmethod
    def _f(tens: dict, comp: dict) -> np.ndarray:
        return np.array([_safe_log(tens["stats"]["peak"]["mean"]),
                         _safe_log(comp["stats"]["peak"]["mean"]),
                         _safe_log(tens["stats"]["G"]["mean"])])

    def _strength_round(self, p: Params, label: str, seeds: list[int]) -> tuple[dict, dict]:
        tens, comp = self.measure_many([(TENSION, p), (COMPRESSION, p)], label, seeds)
        return tens, comp

    def _newton(self, p: Params, tens: dict, comp: dict, prev) -> tuple[Params, tuple, float]:
        """Broyden-update the Jacobian from the previous point of the same sample set, then
        the Newton step from this one.  Returns the next parameters, this point and the largest
        relative change the step makes to a parameter."""
        x, f = self._x(p), self._f(tens, comp)
        if not np.all(np.isfinite(f)):  # no peak or no energy: a cautious step up
            return self._with_x(p, x + portable.log_(1.5) * ~np.isfinite(f)), (x, f), 0.5
        if prev is not None:
            self.jacobian = broyden_update(self.jacobian, x - prev[0], f - prev[1])
        dx = newton_step(self.jacobian, f, self._goal())
        return self._with_x(p, x + dx), (x, f), portable.expm1_(float(np.max(np.abs(dx))))

    def stage_strengths(self) -> None:
        """Newton rounds on the first ``subset`` seeds until the next step would change no
        parameter by more than :data:`SOLVE_STEP` (the targets are ill-conditioned in T: a small
        error in sigma_t is a large one in T, so convergence is judged on the parameters), then
        rounds on every seed - the first at the subset's result, reusing its runs - with
        Newton corrections until the targets hold."""
        n_all = len(self.seeds)
        sub = self.seeds[:self.subset]
        tol = self._tolerances()
        p, prev, best = self.params, None, None
        if self.subset < n_all:
            for it in range(1, self.iterations + 1):
                tens, comp = self._strength_round(
                    p, f"strengths on {len(sub)} samples, round {it}", sub)
                rank = self._rank(tens, comp)
                if best is None or rank < best[0]:
                    best = (rank, p)
                p_next, prev, step = self._newton(p, tens, comp, prev)
                self.log(f"  next step: at most {100 * step:.2f} % on a parameter")
                if step <= SOLVE_STEP and self._within(tens, comp, tol, post_peak=False):
                    if not rank[0] or best[0][0]:  # converged: this point, unless rejected
                        best = (rank, p)
                    break
                if it < self.iterations:
                    p = p_next
            p, prev = best[1], None  # the subset's mean and the whole set's differ: no update
            rounds_all = self.passes
        else:  # the subset is the whole set: every round counts
            rounds_all = self.iterations + self.passes - 1
        best = None
        for it in range(1, rounds_all + 1):
            tens, comp = self._strength_round(
                p, f"strengths on all {n_all} samples, round {it}", self.seeds)
            rank = self._rank(tens, comp)
            if best is None or rank < best[0]:
                best = (rank, p, tens, comp)
            p_next, prev, step = self._newton(p, tens, comp, prev)
            done = self._within(tens, comp, tol)
            if self.subset >= n_all:
                done = done and step <= SOLVE_STEP
            if done:
                best = (rank, p, tens, comp)
                break
            p = p_next
        rank, self.params, self.tension_final, self.compression_final = best
        if rank[0]:
            self.stage_notes.append("every candidate run was rejected (a tension sample not "
                                    "followed quasistatically to 5 % of its peak); the "
                                    f"least bad is reported: {self.tension_final['rejected']}")

    # -- results -----------------------------------------------------------------------------
    def results(self) -> dict:
        """Per target: value, target, tolerance, relative error, reached (the peak strain is an
        upper bound: reached when at most its target)."""
        t = self.t
        out = {}

        def put(name, value, target, tol, extra=None):
            rel = value / target - 1.0 if target else math.nan
            d = {"value": value, "target": target, "tolerance": tol, "relative_error": rel,
                 "reached": bool(abs(rel) <= tol)}
            if extra:
                d.update(extra)
                d["reached"] = d["reached"] and extra.get("post_peak_ok", True)
            out[name] = d

        es = self.elastic_final["stats"]
        put("young_modulus_Pa", es["E"]["mean"], t.young_modulus, t.elastic_tolerance)
        put("poisson_ratio", es["nu"]["mean"], t.poisson_ratio, t.elastic_tolerance)
        if self.tension_final is not None:
            ts = self.tension_final["stats"]
            put("tensile_strength_Pa", ts["peak"]["mean"], t.tensile_strength,
                t.strength_tolerance)
            n = len(self.tension_final["samples"])
            put(self.energy_key, ts["G"]["mean"], t.fracture_energy,
                t.fracture_energy_tolerance,
                {"samples_followed_to_5_percent": ts["followed"], "samples": n,
                 "post_peak_ok": ts["followed"] == n or not t.require_post_peak,
                 "samples_without_dynamic_drop": ts["no_dynamic_drop"],
                 "rejected": self.tension_final.get("rejected", "")})
            v = ts["peak_strain_over_elastic"]["mean"]
            out["peak_strain_over_elastic"] = {
                "value": v, "target": t.peak_strain_over_elastic, "bound": "at most",
                "relative_error": v / t.peak_strain_over_elastic - 1.0,
                "reached": bool(v <= t.peak_strain_over_elastic),
                "identified": False,
                "note": "checked, not identified: no parameter of the deck moves it apart "
                        "from sigma_t and the energy (docs/fracture.md, section 2: the peak "
                        "strain and the crack energy rise together)"}
        if self.compression_final is not None:
            put("compressive_strength_Pa", self.compression_final["stats"]["peak"]["mean"],
                t.compressive_strength, t.strength_tolerance)
        return out


def rejection(tens: dict) -> str:
    """Why a candidate's tension round rejects it ('' when every sample was followed down to
    5 % of its peak): each sample not followed with its reason."""
    out = []
    for r in tens["samples"]:
        if r["followed_to_5_percent"]:
            continue
        why = r.get("not_followed_reason") or (
            f"followed only to {r.get('followed_down_to_over_peak', math.nan):.2f} of the peak")
        out.append(f"seed {r['seed']}: {why}")
    return "; ".join(out)


def _safe_log(v: float) -> float:
    return portable.log_(v) if v > 0 and math.isfinite(v) else math.nan


def _brief(res: dict) -> str:
    if "xi_affine" in res:
        return (f": xi_affine {res['xi_affine']:.4f}, e_affine "
                f"{res['energy_factor_affine']:.4f}, {res['elements']} elements "
                f"({res['packing']} packing)")
    if res.get("elastic"):
        return f": E {res['young_modulus_Pa'] / 1e9:.3f} GPa, nu {res['poisson_ratio']:.4f}"
    text = f" ({res.get('programme')}): peak {res['peak_stress_Pa'] / 1e6:.3f} MPa"
    if res.get("programme") == TENSION:
        text += (f", G_f {res['fracture_energy_J_per_m2']:.1f} J/m2, crack "
                 f"{res['crack_fracture_energy_J_per_m2']:.1f} J/m2, peak strain "
                 f"{res['peak_strain_over_elastic']:.2f} sigma/E")
    return text


def _params_text(p: Params, law: str = "paper") -> str:
    es = [e for _, e in p.energy_factor]
    soft = (f"G_l {p.link_fracture_energy:.3f} J/m2" if law == "fracture_energy"
            else f"beta {p.softening_factor:.3f}")
    return (f"xi {p.xi:.4f}, e {min(es):.4f}..{max(es):.4f}, T {p.tensile_strength / 1e6:.3f} "
            f"MPa, c {p.cohesion / 1e6:.3f} MPa, phi_i {p.internal_friction:g} deg, {soft}")


def _round_stats(kind: str, samples: list[dict], energy_key: str) -> dict:
    if kind == "elastic":
        return {"E": set_statistics(r["young_modulus_Pa"] for r in samples),
                "nu": set_statistics(r["poisson_ratio"] for r in samples),
                "surface_sum": set_statistics(r["interaction_surface_sum_m2"] for r in samples)}
    out = {"peak": set_statistics(r["peak_stress_Pa"] for r in samples),
           "strain_at_peak": set_statistics(r["strain_at_peak"] for r in samples),
           "peak_passed": sum(bool(r["peak_passed"]) for r in samples),
           "E": set_statistics(r["young_modulus_Pa"] for r in samples),
           "nu": set_statistics(r["poisson_ratio"] for r in samples),
           # the same runs on 2-10 % of their peak: the elastic modulus in tension and in
           # compression (the 10-40 % fit of a tension run is already damaged)
           "E_elastic": set_statistics(r.get("young_modulus_elastic_Pa", math.nan)
                                       for r in samples),
           "nu_elastic": set_statistics(r.get("poisson_ratio_elastic", math.nan)
                                        for r in samples)}
    if kind == TENSION:
        out["work_of_fracture"] = set_statistics(r.get("work_of_fracture_J_per_m2", math.nan)
                                                 for r in samples)
        out["G"] = set_statistics(r[energy_key] for r in samples)
        out["G_f"] = set_statistics(r["fracture_energy_J_per_m2"] for r in samples)
        out["G_crack"] = set_statistics(r["crack_fracture_energy_J_per_m2"] for r in samples)
        out["peak_strain_over_elastic"] = set_statistics(r["peak_strain_over_elastic"]
                                                         for r in samples)
        out["followed"] = sum(bool(r["followed_to_5_percent"]) for r in samples)
        out["no_dynamic_drop"] = sum(bool(r["no_dynamic_drop"]) for r in samples)
    return out


def _stats_text(kind: str, s: dict) -> str:
    if kind == "elastic":
        return (f"E_m {s['E']['mean'] / 1e9:.3f} GPa (dispersion {100 * s['E']['dispersion']:.1f}"
                f" %), nu_m {s['nu']['mean']:.4f} (dispersion {100 * s['nu']['dispersion']:.1f} "
                "%)")
    text = (f"{kind} peak_m {s['peak']['mean'] / 1e6:.3f} MPa (std/mean "
            f"{100 * s['peak']['std_of_ratio_to_mean']:.1f} %)")
    if kind == TENSION:
        text += (f", G_f_m {s['G_f']['mean']:.2f} J/m2, crack {s['G_crack']['mean']:.2f} J/m2, "
                 f"peak strain {s['peak_strain_over_elastic']['mean']:.2f} sigma_t/E, followed "
                 f"to 5 % in {s['followed']}, no dynamic drop in {s['no_dynamic_drop']} "
                 "sample(s)")
    return text
