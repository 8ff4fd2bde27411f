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
4. **Identification** in the order of docs/model.md, each step a few secant iterations on
   the sample means: xi for nu (linear secant; the affine xi is the first guess) together with e
   for E (eq. 21 per sample, with the affine prediction of how E moves with xi); T for sigma_t
   (tension; secant in log-log, first slope 1); c for sigma_c (compression; first slope 0.6,
   docs/model.md); beta for G_f (tension; secant in log-log on ``beta + 1`` against
   ``G_f / T^2``, T held on sigma_t in the same rounds: a link dissipates
   ``(beta + 1) F_max^2 / (2 K_n)``).  A change of one parameter moves the other strengths a
   little, so the T, c, beta steps are repeated in up to ``passes`` passes until every target
   holds at once; the final parameters are always ones that were run, never an untested guess.

:class:`Calibration` holds the state of one calibration (rounds, parameters, the elastic and
strength rounds that the reports are made of) and hands each round of samples to an executor
(:mod:`sdec_cli.calibrate.executors`); it writes nothing.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from sdec_cli.calibrate.samples import ELASTIC_STRENGTH
from sdec_cli.deck import Deck, resolved_dict
from sdec_cli.errors import SdecError
from sdec_cli.links import paper_kappa

ELASTIC_STRAIN = 3e-4
# compression runs of the identification stop once the stress is back below this fraction of
# the peak (only sigma_c is needed; the deck's value is used if it stops earlier)
COMPRESSION_STOP_POST_PEAK = 0.8
# tension runs stop below 5 % of the peak: G_f counts dissipation down to there (uniaxial.py)
TENSION_STOP_POST_PEAK = 0.05
MAX_STEP_FACTOR = 4.0  # a secant step changes a parameter by at most this factor
FIRST_SLOPES = {"tensile_strength": 1.0, "cohesion": 0.6, "softening": 0.8}


# --------------------------------------------------------------------------------------------
# targets, statistics, the formulas

@dataclass(frozen=True)
class Targets:
    """What the sample means must reach.  ``None``: the deck's young_modulus / poisson_ratio."""

    young_modulus: float | None = None
    poisson_ratio: float | None = None
    compressive_strength: float = 50e6
    tensile_strength: float = 5e6
    fracture_energy: float = 60.0
    elastic_tolerance: float = 0.03
    strength_tolerance: float = 0.05
    fracture_energy_tolerance: float = 0.20
    require_softening: bool = True  # every tension sample must soften (no snap-back)

    def resolved(self, deck: Deck) -> "Targets":
        return replace(self,
                       young_modulus=self.young_modulus or deck.material.young_modulus,
                       poisson_ratio=(deck.material.poisson_ratio if self.poisson_ratio is None
                                      else self.poisson_ratio))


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
    return 0.5 * young_modulus * strain ** 2 * volume / stored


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
            est = (math.log(y1) - math.log(y0)) / (math.log(p1) - math.log(p0))
            if math.isfinite(est) and 0.05 < est < 5.0:
                k = est
    if not (y1 > 0 and math.isfinite(y1)):
        return p1 * max_factor, k
    factor = (target / y1) ** (1.0 / k)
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
    energy_factor: tuple  # ((seed, e), ...)

    def e(self, seed: int) -> float:
        return dict(self.energy_factor)[seed]

    def as_dict(self) -> dict:
        return {"stiffness_ratio": self.xi, "tensile_strength_Pa": self.tensile_strength,
                "cohesion_Pa": self.cohesion, "internal_friction_deg": self.internal_friction,
                "softening_factor": self.softening_factor,
                "energy_factor": [e for _, e in self.energy_factor]}


class _Stopped(SdecError):
    """A sample failed twice."""


class Calibration:
    """The procedure of the module docstring on one deck and a list of seeds."""

    def __init__(self, deck: Deck, deck_path: str, seeds: list[int], targets: Targets,
                 executor, log, iterations: int, passes: int, elastic_only: bool,
                 elastic_strain: float):
        self.deck, self.deck_path, self.seeds, self.t = deck, deck_path, seeds, targets
        self.ex, self.log = executor, log
        self.iterations, self.passes = iterations, passes
        self.elastic_only, self.elastic_strain = elastic_only, elastic_strain
        self.rounds: list[dict] = []
        self._cache: dict = {}
        self.slopes = dict(FIRST_SLOPES)
        self.affine: list[dict] = []
        self.jacobian = None
        self.stage_notes: list[str] = []
        m = deck.material
        self.params = Params(xi=m.stiffness_ratio, tensile_strength=m.tensile_strength,
                             cohesion=m.cohesion, internal_friction=m.internal_friction,
                             softening_factor=m.softening_factor,
                             energy_factor=tuple((s, m.energy_factor) for s in seeds))
        self.base = self._quasistatic_base()
        self.before = self.after = self.elastic_final = None
        self.tension_final = self.compression_final = None
        self.e_eq20: dict = {}
        self.t0 = time.perf_counter()

    # -- sample decks ------------------------------------------------------------------------
    def _quasistatic_base(self) -> dict:
        base = resolved_dict(self.deck)
        if self.deck.loading.programme == "hopkinson":  # quasistatic defaults for the tests
            base["loading"] = resolved_dict(Deck())["loading"]
        return base

    def sample_dict(self, kind: str, p: Params, seed: int) -> dict:
        d = copy.deepcopy(self.base)
        mat, ld = d["material"], d["loading"]
        t = self.t
        mat.update(stiffness_ratio=p.xi, energy_factor=p.e(seed),
                   tensile_strength=p.tensile_strength, cohesion=p.cohesion,
                   internal_friction=p.internal_friction, softening_factor=p.softening_factor)
        ld["hold_time"] = 0.0
        if kind == "elastic":
            mat.update(tensile_strength=ELASTIC_STRENGTH, cohesion=ELASTIC_STRENGTH)
            ld.update(programme="compression", stop_strain=self.elastic_strain,
                      stop_post_peak=0.0)
        elif kind == "tension":
            # until the stress is below 5 % of the peak: at least 15 elastic peak strains, and
            # 2.5 times the strain at which a link breaks, (beta + 1) T / kappa (eqs. 6, 10)
            kappa = paper_kappa(self.deck.material.young_modulus, p.xi)
            ld.update(programme="tension", stop_post_peak=TENSION_STOP_POST_PEAK,
                      stop_strain=min(0.05, max(15.0 * t.tensile_strength / t.young_modulus,
                                                2.5 * (p.softening_factor + 1.0)
                                                * p.tensile_strength / kappa)))
        else:
            ld.update(programme="compression",
                      stop_post_peak=max(COMPRESSION_STOP_POST_PEAK, ld["stop_post_peak"]),
                      stop_strain=max(ld["stop_strain"],
                                      4.0 * t.compressive_strength / t.young_modulus))
        d["run"]["seed"] = int(seed)
        d["run"]["threads"] = 1  # the samples are the parallelism; same numbers everywhere
        return d

    # -- rounds ------------------------------------------------------------------------------
    def _key(self, kind: str, p: Params) -> tuple:
        if kind == "elastic":  # strengths do not enter an elastic run
            return (kind, p.xi, p.energy_factor)
        return (kind, p.xi, p.energy_factor, p.tensile_strength, p.cohesion,
                p.internal_friction, p.softening_factor)

    def run_tasks(self, fn: str, label: str, tasks: list[tuple[int, dict]]) -> list[dict]:
        results: list = [None] * len(tasks)
        n = len(tasks)
        count = [0]

        def done(index, seed, res):
            count[0] += 1
            results[index] = res
            self.log(f"  [{label}] sample {count[0]}/{n} (seed {seed}) done in "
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

    def measure(self, kind: str, p: Params, label: str) -> dict:
        key = self._key(kind, p)
        if key in self._cache:
            return self._cache[key]
        self.log(f"{label}: {kind} runs of {len(self.seeds)} samples ({_params_text(p)})")
        t0 = time.perf_counter()
        tasks = [(s, self.sample_dict(kind, p, s)) for s in self.seeds]
        samples = self.run_tasks("run_sample", label, tasks)
        rnd = {"label": label, "kind": kind, "params": p, "samples": samples,
               "wall_s": time.perf_counter() - t0}
        rnd["stats"] = _round_stats(kind, samples)
        self.rounds.append(rnd)
        self._cache[key] = rnd
        self.log(f"{label}: {_stats_text(kind, rnd['stats'])} ({rnd['wall_s']:.1f} s)")
        return rnd

    # -- checks ------------------------------------------------------------------------------
    def _rel(self, value: float, target: float) -> float:
        return value / target - 1.0

    def elastic_ok(self, rnd: dict) -> bool:
        s = rnd["stats"]
        return (abs(self._rel(s["E"]["mean"], self.t.young_modulus)) <= self.t.elastic_tolerance
                and abs(self._rel(s["nu"]["mean"], self.t.poisson_ratio))
                <= self.t.elastic_tolerance)

    def tension_ok(self, rnd: dict) -> bool:
        return abs(self._rel(rnd["stats"]["peak"]["mean"], self.t.tensile_strength)) \
            <= self.t.strength_tolerance

    def softening_ok(self, rnd: dict) -> bool:
        s = rnd["stats"]
        ok = abs(self._rel(s["G_f"]["mean"], self.t.fracture_energy)) \
            <= self.t.fracture_energy_tolerance
        if self.t.require_softening:
            ok = ok and s["softening"] == len(self.seeds)
        return ok

    def compression_ok(self, rnd: dict) -> bool:
        return abs(self._rel(rnd["stats"]["peak"]["mean"], self.t.compressive_strength)) \
            <= self.t.strength_tolerance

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
            self.stage_notes.append("elastic phase only (elastic_only = true): T, c, beta "
                                    "are the deck's, not identified")
            return
        p_last = None
        for pass_no in range(1, self.passes + 1):
            self.stage_tensile_strength(pass_no)
            self.stage_cohesion(pass_no)
            self.stage_softening(pass_no)
            comp = self.measure("compression", self.params, f"compression: check (pass "
                                f"{pass_no})")
            tens = self.measure("tension", self.params, f"tension: check (pass {pass_no})")
            self.compression_final, self.tension_final = comp, tens
            if self.compression_ok(comp) and self.tension_ok(tens) and self.softening_ok(tens):
                break
            if self.params == p_last:  # nothing moved in a whole pass: stuck
                break
            p_last = self.params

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
                slope = -5.0 / (4 + p.xi) ** 2 * hist[-1][1] / nu_iso
                xi_next, _ = secant_linear(hist, t.poisson_ratio, slope, 1e-4, 10.0)
            else:
                xi_next = p.xi
        if not self.elastic_ok(rnd):
            self.stage_notes.append(f"elastic targets not reached within {self.iterations} "
                                    "xi/e steps")
        self.elastic_final = rnd
        self.params = p

    def _secant_stage(self, kind: str, name: str, attr: str, target: float, ok, label: str,
                      pass_no: int) -> None:
        hist = []
        for it in range(1, self.iterations + 1):
            rnd = self.measure(kind, self.params, f"{label}, step {it} (pass {pass_no})")
            if ok(rnd) or it == self.iterations:
                return
            hist.append((getattr(self.params, attr), rnd["stats"]["peak"]["mean"]))
            nxt, self.slopes[name] = secant_log(hist, target, self.slopes[name])
            self.params = replace(self.params, **{attr: nxt})

    def stage_tensile_strength(self, pass_no: int) -> None:
        self._secant_stage("tension", "tensile_strength", "tensile_strength",
                           self.t.tensile_strength, self.tension_ok, "tension: T for sigma_t",
                           pass_no)

    def stage_cohesion(self, pass_no: int) -> None:
        self._secant_stage("compression", "cohesion", "cohesion", self.t.compressive_strength,
                           self.compression_ok, "compression: c for sigma_c", pass_no)

    def stage_softening(self, pass_no: int) -> None:
        """beta for G_f, with T held on sigma_t in the same rounds: in this model beta raises
        the tensile peak as much as T does (long softening branches carry load), so the two
        move together.  Newton steps on (ln T, ln(beta + 1)) -> (ln sigma_t, ln G_f) with a
        Jacobian that starts from the T slope of the previous step and the link law's
        dissipation ``(beta + 1) F_max^2 / (2 K_n)`` (G_f ~ T^2 (beta + 1)), refined by Broyden
        updates from the rounds."""
        t = self.t
        if self.jacobian is None:
            k = self.slopes["tensile_strength"]
            self.jacobian = np.array([[k, 0.3], [2.0 * k, self.slopes["softening"]]])
        x_prev = f_prev = None
        for it in range(1, self.iterations + 1):
            p = self.params
            rnd = self.measure("tension", p, f"tension: beta for G_f (T held on sigma_t), step "
                               f"{it} (pass {pass_no})")
            ok_g, ok_t = self.softening_ok(rnd), self.tension_ok(rnd)
            if (ok_g and ok_t) or it == self.iterations:
                return
            st = rnd["stats"]
            x = np.array([math.log(p.tensile_strength), math.log(p.softening_factor + 1.0)])
            f = np.array([_safe_log(st["peak"]["mean"]), _safe_log(st["G_f"]["mean"])])
            if x_prev is not None and np.all(np.isfinite(f)) and np.all(np.isfinite(f_prev)):
                dx, df = x - x_prev, f - f_prev
                if dx @ dx > 1e-12:  # Broyden's rank-one update
                    self.jacobian = (self.jacobian
                                     + np.outer(df - self.jacobian @ dx, dx) / (dx @ dx))
            x_prev, f_prev = x, f
            goal = np.array([math.log(t.tensile_strength), math.log(t.fracture_energy)])
            g_in = abs(self._rel(st["G_f"]["mean"], t.fracture_energy)) \
                <= t.fracture_energy_tolerance
            jac = self.jacobian
            if not np.all(np.isfinite(f)) or abs(np.linalg.det(jac)) < 1e-3:
                jac = np.diag(np.diag(self.jacobian))  # fall back to decoupled steps
                if not np.all(np.isfinite(f)):
                    f = np.where(np.isfinite(f), f, goal - math.log(2.0))
            if g_in:  # G_f in range but a sample snaps back: more ductile links, T keeps sigma_t
                d_beta = math.log(1.3)
                d_t = (goal[0] - f[0] - jac[0, 1] * d_beta) / jac[0, 0]
                dx = np.array([d_t, d_beta])
            else:
                dx = np.linalg.solve(jac, goal - f)
            lim = math.log(MAX_STEP_FACTOR)  # a long step is shortened, keeping its direction
            if np.max(np.abs(dx)) > lim:
                dx = dx * (lim / np.max(np.abs(dx)))
            self.params = replace(p, tensile_strength=float(math.exp(x[0] + dx[0])),
                                  softening_factor=float(max(0.0, math.exp(x[1] + dx[1]) - 1.0)))

    # -- results -----------------------------------------------------------------------------
    def results(self) -> dict:
        """Per target: value, target, tolerance, relative error, reached."""
        t = self.t
        out = {}

        def put(name, value, target, tol, extra=None):
            rel = value / target - 1.0 if target else math.nan
            d = {"value": value, "target": target, "tolerance": tol, "relative_error": rel,
                 "reached": bool(abs(rel) <= tol)}
            if extra:
                d.update(extra)
                d["reached"] = d["reached"] and extra.get("softening_ok", True)
            out[name] = d

        es = self.elastic_final["stats"]
        put("young_modulus_Pa", es["E"]["mean"], t.young_modulus, t.elastic_tolerance)
        put("poisson_ratio", es["nu"]["mean"], t.poisson_ratio, t.elastic_tolerance)
        if self.tension_final is not None:
            ts = self.tension_final["stats"]
            put("tensile_strength_Pa", ts["peak"]["mean"], t.tensile_strength,
                t.strength_tolerance)
            n, soft = len(self.seeds), ts["softening"]
            put("fracture_energy_J_per_m2", ts["G_f"]["mean"], t.fracture_energy,
                t.fracture_energy_tolerance,
                {"samples_softening": soft, "samples": n,
                 "softening_ok": (soft == n) or not t.require_softening})
        if self.compression_final is not None:
            put("compressive_strength_Pa", self.compression_final["stats"]["peak"]["mean"],
                t.compressive_strength, t.strength_tolerance)
        return out


def _safe_log(v: float) -> float:
    return math.log(v) if v > 0 and math.isfinite(v) else math.nan


def _brief(res: dict) -> str:
    if "xi_affine" in res:
        return (f": xi_affine {res['xi_affine']:.4f}, e_affine "
                f"{res['energy_factor_affine']:.4f}, {res['elements']} elements "
                f"({res['packing']} packing)")
    if res.get("elastic"):
        return f": E {res['young_modulus_Pa'] / 1e9:.3f} GPa, nu {res['poisson_ratio']:.4f}"
    text = f": peak {res['peak_stress_Pa'] / 1e6:.3f} MPa"
    if res.get("programme") == "tension":
        text += f", G_f {res['fracture_energy_J_per_m2']:.1f} J/m2, {res['post_peak']}"
    return text


def _params_text(p: Params) -> str:
    es = [e for _, e in p.energy_factor]
    return (f"xi {p.xi:.4f}, e {min(es):.4f}..{max(es):.4f}, T {p.tensile_strength / 1e6:.3f} "
            f"MPa, c {p.cohesion / 1e6:.3f} MPa, phi_i {p.internal_friction:g} deg, beta "
            f"{p.softening_factor:.3f}")


def _round_stats(kind: str, samples: list[dict]) -> dict:
    if kind == "elastic":
        return {"E": set_statistics(r["young_modulus_Pa"] for r in samples),
                "nu": set_statistics(r["poisson_ratio"] for r in samples),
                "surface_sum": set_statistics(r["interaction_surface_sum_m2"] for r in samples)}
    out = {"peak": set_statistics(r["peak_stress_Pa"] for r in samples),
           "strain_at_peak": set_statistics(r["strain_at_peak"] for r in samples),
           "peak_passed": sum(bool(r["peak_passed"]) for r in samples)}
    if kind == "tension":
        out["G_f"] = set_statistics(r["fracture_energy_J_per_m2"] for r in samples)
        out["softening"] = sum(r["post_peak"] == "softening" for r in samples)
    return out


def _stats_text(kind: str, s: dict) -> str:
    if kind == "elastic":
        return (f"E_m {s['E']['mean'] / 1e9:.3f} GPa (dispersion {100 * s['E']['dispersion']:.1f}"
                f" %), nu_m {s['nu']['mean']:.4f} (dispersion {100 * s['nu']['dispersion']:.1f} "
                "%)")
    text = (f"peak_m {s['peak']['mean'] / 1e6:.3f} MPa (dispersion "
            f"{100 * s['peak']['dispersion']:.1f} %)")
    if kind == "tension":
        text += (f", G_f_m {s['G_f']['mean']:.2f} J/m2, softening in {s['softening']} "
                 "sample(s)")
    return text

