"""``sdec calibrate``: identify the local parameters over many packings (SPEC.md sections 6-7).

The paper's procedure (Hentz et al. 2004, "Results: Elasticity", "Energy Criterion", "Results:
Rupture"), automated:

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
4. **Identification** in the order of SPEC.md section 7, each step a few secant iterations on
   the sample means: xi for nu (linear secant; the affine xi is the first guess) together with e
   for E (eq. 21 per sample, with the affine prediction of how E moves with xi); T for sigma_t
   (tension; secant in log-log, first slope 1); c for sigma_c (compression; first slope 0.6,
   SPEC.md section 8); beta for G_f (tension; secant in log-log on ``beta + 1`` against
   ``G_f / T^2``, T held on sigma_t in the same rounds: a link dissipates
   ``(beta + 1) F_max^2 / (2 K_n)``).  A change of one parameter moves the other strengths a
   little, so the T, c, beta steps are repeated in up to ``passes`` passes until every target
   holds at once; the final parameters are always ones that were run, never an untested guess.

Each sample run is the pure function :func:`run_sample` of (resolved deck dict, seed) - the
dict carries that sample's energy factor - so a Dask cluster (a LocalCluster of single-threaded
processes, or ``--scheduler``) gives exactly the serial results.  A failing sample is retried
once; a second failure stops the calibration (exit 1) naming the seed.  Dask is optional
(``pip install 'sdec[cluster]'``); without it the samples run serially.

Output folder: ``calibration.toml`` (targets, per-seed energy factors, before/after tables,
strength statistics, every iteration, what was and was not reached), ``samples.csv`` (one row
per sample), ``calibrated.toml`` (a deck ``sdec run`` runs as it is, with the energy factor of
the deck's own seed), ``calibration.log``.  ``sdec plot`` on the folder draws the paper's
Figs. 5-7 (:func:`plot_calibration`).
"""

from __future__ import annotations

import copy
import csv
import io
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sdec_cli import __version__
from sdec_cli.deck import Deck, load_deck, parse_deck, resolved_dict
from sdec_cli.errors import DeckError, Problem, SdecError, UsageError

# strengths "set to very high values, so the material remains elastic" (paper)
ELASTIC_STRENGTH = 1e15
ELASTIC_STRAIN = 3e-4
# compression runs of the identification stop once the stress is back below this fraction of
# the peak (only sigma_c is needed; the deck's value is used if it stops earlier)
COMPRESSION_STOP_POST_PEAK = 0.8
# tension runs stop below 5 % of the peak: G_f counts dissipation down to there (uniaxial.py)
TENSION_STOP_POST_PEAK = 0.05
CONNECT_TIMEOUT = 10.0  # s, to reach a --scheduler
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
    ``kappa(xi) / E * (2 + 3 xi) / (3 (4 + xi))`` (eqs. 6-7 and SPEC.md section 3)."""
    return (2.5 + xi) / (0.825 + 2.65 * xi) * (2 + 3 * xi) / (3 * (4 + xi))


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
# one sample: pure functions of (resolved deck dict, seed), run locally or on a Dask worker

def _deck_of(resolved: dict, seed: int) -> Deck:
    raw = copy.deepcopy(resolved)
    raw.setdefault("run", {})["seed"] = int(seed)
    return parse_deck(raw, "<calibration sample>")


def run_sample(resolved: dict, seed: int) -> dict:
    """Run one sample in memory and return what the calibration needs (plain floats)."""
    from sdec_cli.packing import specimen_section, specimen_volume
    from sdec_cli.runner import simulate

    deck = _deck_of(resolved, seed)
    t0 = time.perf_counter()
    s = simulate(deck)
    res = s["result"]
    rows = s["history"]
    last = rows[-1] if rows else {}
    peak_row = int(np.argmax([abs(r["axial_stress_Pa"]) for r in rows])) if rows else 0
    return {
        "seed": int(seed),
        "programme": deck.loading.programme,
        "elastic": deck.material.tensile_strength >= ELASTIC_STRENGTH,
        "young_modulus_Pa": float(res.get("young_modulus_Pa", math.nan)),
        "poisson_ratio": float(res.get("poisson_ratio", math.nan)),
        "peak_stress_Pa": float(res.get("peak_stress_Pa", math.nan)),
        "strain_at_peak": float(res.get("strain_at_peak", math.nan)),
        "peak_passed": bool(rows) and peak_row < len(rows) - 1,
        "fracture_energy_J_per_m2": float(res.get("fracture_energy_J_per_m2", math.nan)),
        "post_peak": str(res.get("post_peak", "")),
        "stop_reason": str(res.get("stop_reason", "")),
        "fit_points": int(res.get("fit_points", 0)),
        "final_strain": abs(float(last.get("axial_strain", math.nan))),
        "final_elastic_J": float(last.get("elastic_J", math.nan)),
        "section_m2": specimen_section(deck.specimen),
        "volume_m3": specimen_volume(deck.specimen),
        "energy_factor": deck.material.energy_factor,
        "interaction_surface_sum_m2": float(s["links"]["interaction_surface_sum_m2"]),
        "links_per_element": float(s["links"]["links_per_element"]),
        "xi": float(s["links"]["xi_ks_over_kn"]),
        "voigt_young_modulus_Pa": float(s["elastic_estimate"]["voigt_young_modulus_Pa"]),
        "voigt_poisson_ratio": float(s["elastic_estimate"]["voigt_poisson_ratio"]),
        "steps": int(s["run"]["steps"]),
        "wall_s": time.perf_counter() - t0,
        "host": _host(),
    }


def affine_sample(resolved: dict, seed: int) -> dict:
    """The affine estimate on one packing, without a run: the xi whose Voigt Poisson ratio is
    the deck's, and the energy factor that makes the Voigt modulus of the paper law at that xi
    the deck's E.  Also builds (and caches) the packing for the runs that follow."""
    from sdec_cli import assembly
    from sdec_cli.links import build_links
    from sdec_cli.packing import specimen_volume

    deck = _deck_of(resolved, seed)
    t0 = time.perf_counter()
    packing, origin = assembly.get_packing(deck)
    m = deck.material
    out = {"seed": int(seed), "packing": origin, "host": _host()}
    volume = specimen_volume(deck.specimen)
    if m.poisson_ratio < 0.25:
        aff = replace(m, stiffness_law="affine", stiffness_ratio=0.0)
        _, law, rep = build_links(packing.pos, packing.radius, packing.group, aff, volume)
        xi = float(law.xi)
        kappa_paper = m.young_modulus * (2.5 + xi) / (0.825 + 2.65 * xi)
        # the affine kappa makes E_V = E with the deck's e; the paper kappa at the same xi gives
        # E_V = E kappa_paper / kappa_affine, so e_affine = e kappa_affine / kappa_paper
        out.update(xi_affine=xi, energy_factor_affine=m.energy_factor * law.kappa / kappa_paper,
                   voigt_poisson_ratio=float(rep.voigt_poisson_ratio))
    else:  # the affine law reaches at most 0.25: no inversion, the isotropic limit
        out.update(xi_affine=math.nan, energy_factor_affine=math.nan,
                   voigt_poisson_ratio=math.nan)
    _, law0, rep0 = build_links(packing.pos, packing.radius, packing.group, m, volume)
    out.update(xi_deck=float(law0.xi), voigt_young_modulus_Pa=float(rep0.voigt_young_modulus),
               voigt_poisson_ratio_deck=float(rep0.voigt_poisson_ratio),
               interaction_surface_sum_m2=float(rep0.interaction_surface_sum),
               links_per_element=float(rep0.links_per_element),
               elements=int(np.sum(packing.group == 0)), wall_s=time.perf_counter() - t0)
    return out


def _host() -> str:
    import socket

    return f"{socket.gethostname()}:{os.getpid()}"


def _call(name: str, resolved: dict, seed: int) -> dict:
    """Trampoline: the sample function looked up by name when the task runs (so a worker
    imports this module, and a test may replace the function)."""
    return globals()[name](resolved, seed)


# --------------------------------------------------------------------------------------------
# executors: serial, or Dask (LocalCluster or an existing scheduler)

class _Serial:
    description = "serial, in this process"

    def run(self, fn: str, tasks: list[tuple[int, dict]], done, failed) -> None:
        for index, (seed, resolved) in enumerate(tasks):
            for attempt in (1, 2):
                try:
                    result = _call(fn, resolved, seed)
                except Exception as exc:  # noqa: BLE001 - reported, retried once, then fatal
                    failed(index, seed, attempt, exc)
                    continue
                done(index, seed, result)
                break

    def close(self) -> None:
        pass


class _Dask:
    def __init__(self, client, cluster, description: str):
        self.client, self.cluster, self.description = client, cluster, description

    def run(self, fn: str, tasks: list[tuple[int, dict]], done, failed) -> None:
        import uuid

        from distributed import as_completed

        meta: dict = {}

        def submit(index, seed, resolved, attempt):
            fut = self.client.submit(_call, fn, resolved, seed, pure=False,
                                     key=f"sdec-{fn}-seed{seed}-try{attempt}-"
                                         f"{uuid.uuid4().hex[:8]}")
            meta[fut.key] = (fut, index, seed, resolved, attempt)
            return fut

        queue = as_completed([submit(i, s, r, 1) for i, (s, r) in enumerate(tasks)],
                             loop=self.client.loop)
        try:
            for fut in queue:
                _, index, seed, resolved, attempt = meta.pop(fut.key)
                if fut.status == "finished":
                    done(index, seed, fut.result())
                    continue
                try:
                    exc = fut.exception()
                except Exception as err:  # noqa: BLE001 - e.g. a cancelled future
                    exc = err
                failed(index, seed, attempt, exc)  # raises on the second attempt
                queue.add(submit(index, seed, resolved, attempt + 1))
        except BaseException:
            self.client.cancel([m[0] for m in meta.values()])
            raise

    def close(self) -> None:
        for what in (self.client, self.cluster):
            if what is not None:
                try:
                    what.close()
                except Exception:  # noqa: BLE001 - teardown must not hide the real outcome
                    pass


def _make_executor(workers: int | None, scheduler: str | None, samples: int, log):
    """Connect to ``scheduler``, start a LocalCluster of ``workers`` processes, or run
    serially (one worker, or Dask missing).  Raises UsageError on a bad address."""
    if scheduler is None and workers == 1:
        return _Serial()
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise UsageError("--scheduler needs Dask: pip install 'sdec[cluster]' (dask and "
                             "distributed)") from None
        log("Dask is not installed (pip install 'sdec[cluster]'): running the samples "
            "serially in this process")
        return _Serial()
    import logging

    from distributed import Client, LocalCluster

    env = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    if os.environ.get("SDEC_CACHE"):
        env["SDEC_CACHE"] = os.environ["SDEC_CACHE"]
    if scheduler is not None:
        if "://" not in scheduler:
            scheduler_addr = f"tcp://{scheduler}"
        else:
            scheduler_addr = scheduler
        import dask
        from dask.utils import parse_timedelta
        from distributed.comm.addressing import parse_address, parse_host_port

        try:  # a malformed address fails here, before a Client exists
            scheme, loc = parse_address(scheduler_addr)
            if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
                host, port = parse_host_port(loc)
                if not host or not port:
                    raise ValueError("expected HOST:PORT")
        except (ValueError, TypeError) as exc:
            raise UsageError(f"--scheduler {scheduler}: not a scheduler address like "
                             f"tcp://127.0.0.1:8786 ({exc})") from None

        # dask's connect timeout (distributed.comm.timeouts.connect), at most CONNECT_TIMEOUT
        timeout = min(CONNECT_TIMEOUT, parse_timedelta(
            dask.config.get("distributed.comm.timeouts.connect", CONNECT_TIMEOUT), "s"))
        try:
            client = Client(scheduler_addr, set_as_default=False, timeout=timeout)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise UsageError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                             f"({type(exc).__name__}: {exc})") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except (TimeoutError, OSError) as exc:
            client.close()
            raise UsageError(f"--scheduler {scheduler}: the scheduler has no workers after "
                             f"60 s ({exc}); start some with `dask worker {scheduler_addr} "
                             "--nthreads 1`") from None
        info = client.scheduler_info()
        nw = len(info.get("workers", {}))
        threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        return _Dask(client, None, f"Dask scheduler {scheduler_addr} ({nw} workers, "
                     f"{threads} threads)")
    n = max(1, min(workers or _cores(), samples))
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL, env=env)
        client = Client(cluster, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - e.g. no ports, no processes
        raise SdecError(f"cannot start a local Dask cluster of {n} workers: "
                        f"{type(exc).__name__}: {exc} (from a Python script, call "
                        "calibrate_job under `if __name__ == \"__main__\":`; or use "
                        "--workers 1)") from None
    return _Dask(client, cluster, f"Dask LocalCluster ({n} worker processes, 1 thread each)")


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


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
            kappa = self.deck.material.young_modulus * (2.5 + p.xi) / (0.825 + 2.65 * p.xi)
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
                      pass_no: int) -> dict:
        hist = []
        for it in range(1, self.iterations + 1):
            rnd = self.measure(kind, self.params, f"{label}, step {it} (pass {pass_no})")
            if ok(rnd) or it == self.iterations:
                return rnd
            hist.append((getattr(self.params, attr), rnd["stats"]["peak"]["mean"]))
            nxt, self.slopes[name] = secant_log(hist, target, self.slopes[name])
            self.params = replace(self.params, **{attr: nxt})
        return rnd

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


# --------------------------------------------------------------------------------------------
# outputs: calibration.toml, samples.csv, calibrated.toml, the printed report

def _per_seed(rnd: dict | None, key: str) -> list:
    return [] if rnd is None else [r[key] for r in rnd["samples"]]


def _elastic_table(rnd: dict, seeds: list[int]) -> dict:
    s = rnd["stats"]
    return {"label": rnd["label"], "stiffness_ratio": rnd["params"].xi,
            "energy_factor": _per_seed(rnd, "energy_factor"),
            "young_modulus_Pa": _per_seed(rnd, "young_modulus_Pa"),
            "poisson_ratio": _per_seed(rnd, "poisson_ratio"),
            "interaction_surface_sum_m2": _per_seed(rnd, "interaction_surface_sum_m2"),
            "voigt_young_modulus_Pa": _per_seed(rnd, "voigt_young_modulus_Pa"),
            "E_over_E_m": [v / s["E"]["mean"] for v in _per_seed(rnd, "young_modulus_Pa")],
            "nu_over_nu_m": [v / s["nu"]["mean"] for v in _per_seed(rnd, "poisson_ratio")],
            "young_modulus": s["E"], "poisson": s["nu"]}


def calibration_record(cal: Calibration, status: str, note: str, executor: str) -> dict:
    """Everything calibration.toml holds (also written, with status 'stopped', on failure)."""
    t = cal.t
    seeds = cal.seeds
    rec: dict = {
        "calibration": {
            "deck": str(cal.deck_path), "sdec_version": __version__, "samples": len(seeds),
            "seeds": seeds, "base_seed": seeds[0], "executor": executor,
            "wall_time_s": time.perf_counter() - cal.t0, "status": status, "note": note,
            "elastic_only": cal.elastic_only, "iterations_per_step": cal.iterations,
            "passes": cal.passes, "elastic_strain": cal.elastic_strain,
            "runs": sum(len(r["samples"]) for r in cal.rounds),
            "eq21_note": "e = (E/E_app)(S/S_app)(l_app/l); sdec's stress uses the nominal "
                         "section and its strain the nominal height, so S_app = S and "
                         "l_app = l: e = E/E_app (times the sample's previous factor)"},
        "targets": {"young_modulus_Pa": t.young_modulus, "poisson_ratio": t.poisson_ratio,
                    "compressive_strength_Pa": t.compressive_strength,
                    "tensile_strength_Pa": t.tensile_strength,
                    "fracture_energy_J_per_m2": t.fracture_energy,
                    "elastic_tolerance": t.elastic_tolerance,
                    "strength_tolerance": t.strength_tolerance,
                    "fracture_energy_tolerance": t.fracture_energy_tolerance,
                    "require_softening": t.require_softening},
    }
    if cal.affine:
        rec["affine_estimate"] = {
            "seeds": [a["seed"] for a in cal.affine],
            "stiffness_ratio": [a["xi_affine"] for a in cal.affine],
            "energy_factor": [a["energy_factor_affine"] for a in cal.affine],
            "stiffness_ratio_mean": float(np.nanmean([a["xi_affine"] for a in cal.affine])),
            "voigt_young_modulus_deck_Pa": [a["voigt_young_modulus_Pa"] for a in cal.affine],
            "links_per_element": [a["links_per_element"] for a in cal.affine],
            "elements": [a["elements"] for a in cal.affine]}
    if cal.before is not None:
        rec["elastic"] = {"before": _elastic_table(cal.before, seeds)}
    if cal.after is not None:
        rec["elastic"]["after"] = _elastic_table(cal.after, seeds)
        e21 = [r["energy_factor"] for r in cal.after["samples"]]
        e20 = [cal.e_eq20[s] for s in seeds]
        rec["energy_factor"] = {
            "note": "e belongs to a packing: each seed has its own; calibrated.toml carries "
                    f"the one of seed {seeds[0]} (the deck's run.seed)",
            "seeds": seeds, "before": _per_seed(cal.before, "energy_factor"),
            "after_eq21": e21, "check_eq20": e20,
            "eq20_over_eq21_minus_1": [a / b - 1.0 for a, b in zip(e20, e21)],
            "after": set_statistics(e21)}
    if cal.elastic_final is not None:
        rec["elastic"]["calibrated"] = _elastic_table(cal.elastic_final, seeds)
        rec["energy_factor"]["calibrated"] = [cal.params.e(s) for s in seeds]
    strength = {}
    if cal.tension_final is not None:
        ts = cal.tension_final
        strength["tension"] = {
            "label": ts["label"], "tensile_strength_Pa": _per_seed(ts, "peak_stress_Pa"),
            "strain_at_peak": _per_seed(ts, "strain_at_peak"),
            "fracture_energy_J_per_m2": _per_seed(ts, "fracture_energy_J_per_m2"),
            "post_peak": _per_seed(ts, "post_peak"), "strength": ts["stats"]["peak"],
            "fracture_energy": ts["stats"]["G_f"], "samples_softening": ts["stats"]["softening"]}
    if cal.compression_final is not None:
        cs = cal.compression_final
        strength["compression"] = {
            "label": cs["label"], "compressive_strength_Pa": _per_seed(cs, "peak_stress_Pa"),
            "strain_at_peak": _per_seed(cs, "strain_at_peak"),
            "peak_passed": _per_seed(cs, "peak_passed"), "strength": cs["stats"]["peak"]}
    if "tension" in strength and "compression" in strength:
        strength["ratio_compression_over_tension"] = (
            strength["compression"]["strength"]["mean"] / strength["tension"]["strength"]["mean"])
        strength["paper"] = ("20 samples: sigma_cm 36 MPa, sigma_tm 4.4 MPa, dispersions 19 % "
                             "and 31 %, std of sigma/sigma_m 0.047 and 0.083")
    if strength:
        rec["strength"] = strength
    if cal.elastic_final is not None and status != "stopped":
        p = cal.params
        rec["calibrated"] = {
            "stiffness_ratio": p.xi, "energy_factor": p.e(seeds[0]),
            "energy_factor_seed": seeds[0], "tensile_strength_Pa": p.tensile_strength,
            "cohesion_Pa": p.cohesion, "internal_friction_deg": p.internal_friction,
            "softening_factor": p.softening_factor,
            "identified": (["stiffness_ratio", "energy_factor"] if cal.elastic_only else
                           ["stiffness_ratio", "energy_factor", "tensile_strength", "cohesion",
                            "softening_factor"]),
            "held": ["internal_friction"] + ([] if not cal.elastic_only else
                                             ["tensile_strength", "cohesion",
                                              "softening_factor"])}
        rec["results"] = cal.results()
        rec["results"]["all_reached"] = all(v["reached"] for v in rec["results"].values()
                                            if isinstance(v, dict))
    rec["iterations"] = [
        {"label": r["label"], "kind": r["kind"], "wall_s": r["wall_s"],
         **{k: v for k, v in r["params"].as_dict().items() if k != "energy_factor"},
         "energy_factor_mean": float(np.mean([e for _, e in r["params"].energy_factor])),
         **_flat_means(r)} for r in cal.rounds]
    return rec


def _flat_means(rnd: dict) -> dict:
    s = rnd["stats"]
    if rnd["kind"] == "elastic":
        return {"young_modulus_mean_Pa": s["E"]["mean"], "poisson_ratio_mean": s["nu"]["mean"]}
    out = {"peak_stress_mean_Pa": s["peak"]["mean"], "peak_dispersion": s["peak"]["dispersion"]}
    if rnd["kind"] == "tension":
        out.update(fracture_energy_mean_J_per_m2=s["G_f"]["mean"],
                   samples_softening=s["softening"])
    return out


SAMPLE_COLUMNS = (
    "sample", "seed", "elements", "links_per_element", "xi_affine", "energy_factor_affine",
    "energy_factor_before", "young_modulus_before_Pa", "poisson_ratio_before",
    "interaction_surface_sum_before_m2", "voigt_young_modulus_before_Pa",
    "energy_factor_after", "energy_factor_eq20", "young_modulus_after_Pa",
    "poisson_ratio_after", "interaction_surface_sum_after_m2",
    "stiffness_ratio_calibrated", "energy_factor_calibrated", "young_modulus_calibrated_Pa",
    "poisson_ratio_calibrated", "interaction_surface_sum_calibrated_m2",
    "tensile_strength_Pa", "strain_at_tensile_peak", "fracture_energy_J_per_m2",
    "tension_post_peak", "compressive_strength_Pa", "strain_at_compressive_peak",
    "compressive_peak_passed")


def sample_rows(cal: Calibration) -> list[dict]:
    rows = []
    for k, seed in enumerate(cal.seeds):
        row = {c: "" for c in SAMPLE_COLUMNS}
        row.update(sample=k, seed=seed)
        if cal.affine:
            a = cal.affine[k]
            row.update(elements=a["elements"], links_per_element=a["links_per_element"],
                       xi_affine=a["xi_affine"], energy_factor_affine=a["energy_factor_affine"])
        for tag, rnd in (("before", cal.before), ("after", cal.after),
                         ("calibrated", cal.elastic_final)):
            if rnd is None:
                continue
            r = rnd["samples"][k]
            row.update({f"energy_factor_{tag}": r["energy_factor"],
                        f"young_modulus_{tag}_Pa": r["young_modulus_Pa"],
                        f"poisson_ratio_{tag}": r["poisson_ratio"],
                        f"interaction_surface_sum_{tag}_m2": r["interaction_surface_sum_m2"]})
        if cal.before is not None:
            row["voigt_young_modulus_before_Pa"] = cal.before["samples"][k][
                "voigt_young_modulus_Pa"]
        if cal.e_eq20:
            row["energy_factor_eq20"] = cal.e_eq20[seed]
        if cal.elastic_final is not None:
            row["stiffness_ratio_calibrated"] = cal.elastic_final["params"].xi
        if cal.tension_final is not None:
            r = cal.tension_final["samples"][k]
            row.update(tensile_strength_Pa=r["peak_stress_Pa"],
                       strain_at_tensile_peak=r["strain_at_peak"],
                       fracture_energy_J_per_m2=r["fracture_energy_J_per_m2"],
                       tension_post_peak=r["post_peak"])
        if cal.compression_final is not None:
            r = cal.compression_final["samples"][k]
            row.update(compressive_strength_Pa=r["peak_stress_Pa"],
                       strain_at_compressive_peak=r["strain_at_peak"],
                       compressive_peak_passed=r["peak_passed"])
        rows.append(row)
    return rows


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SAMPLE_COLUMNS)
    for row in rows:
        w.writerow([repr(v) if isinstance(v, float) else v for v in
                    (row[c] for c in SAMPLE_COLUMNS)])
    return buf.getvalue()


def calibrated_deck(cal: Calibration) -> dict:
    """The deck as given, with the identified parameters (and the base seed's e)."""
    d = resolved_dict(cal.deck)
    if cal.deck.loading.damping is None:  # keep "the programme's default" (0 for hopkinson)
        d["loading"].pop("damping", None)
    p = cal.params
    d["material"].update(stiffness_ratio=p.xi, energy_factor=p.e(cal.seeds[0]),
                         tensile_strength=p.tensile_strength, cohesion=p.cohesion,
                         internal_friction=p.internal_friction,
                         softening_factor=p.softening_factor)
    d["run"]["seed"] = cal.seeds[0]
    d["title"] = (cal.deck.title + " " if cal.deck.title else "") + "(calibrated)"
    return d


def _header(cal: Calibration, reached: bool) -> str:
    s = cal.seeds
    return (f"# calibrated by sdec {__version__} `sdec calibrate` from {cal.deck_path} over "
            f"{len(s)} packings (seeds {s[0]}..{s[-1]})\n"
            f"# material.energy_factor belongs to the packing of run.seed = {s[0]}: another "
            "seed or specimen\n# needs its own (per-seed values in calibration.toml). "
            f"material.stiffness_ratio is xi = K_s/K_n.\n"
            f"# targets {'all reached' if reached else 'NOT all reached'}: see "
            "calibration.toml [results]\n")


def report_text(rec: dict, rows: list[dict]) -> str:
    """The printed report: per-sample tables and the set statistics, before/after."""
    out = []
    c = rec["calibration"]
    out.append(f"sdec calibrate: {c['deck']}, {c['samples']} samples (seeds {c['seeds'][0]}.."
               f"{c['seeds'][-1]}), {c['runs']} runs, {c['wall_time_s']:.1f} s, "
               f"{c['executor']}")
    el = rec.get("elastic", {})
    if "before" in el:
        out.append("")
        out.append("elasticity, before and after the energy criterion (eq. 21; S_app = S, "
                   "l_app = l)")
        out.append(f"{'seed':>6} {'sum A[m2]':>10} {'E_b[GPa]':>9} {'E/E_m':>6} {'nu_b':>7} "
                   f"{'nu/nu_m':>7} {'e eq21':>7} {'e eq20':>7} {'E_a[GPa]':>9} {'E/E_m':>6} "
                   f"{'nu_a':>7} {'nu/nu_m':>7}")
        b, a = el["before"], el.get("after")
        for k, row in enumerate(rows):
            line = (f"{row['seed']:>6} {b['interaction_surface_sum_m2'][k]:>10.4e} "
                    f"{b['young_modulus_Pa'][k] / 1e9:>9.3f} {b['E_over_E_m'][k]:>6.3f} "
                    f"{b['poisson_ratio'][k]:>7.4f} {b['nu_over_nu_m'][k]:>7.3f}")
            if a:
                line += (f" {a['energy_factor'][k]:>7.4f} {row['energy_factor_eq20']:>7.4f} "
                         f"{a['young_modulus_Pa'][k] / 1e9:>9.3f} {a['E_over_E_m'][k]:>6.3f} "
                         f"{a['poisson_ratio'][k]:>7.4f} {a['nu_over_nu_m'][k]:>7.3f}")
            out.append(line)
        for tag in ("before", "after", "calibrated"):
            if tag in el:
                t = el[tag]
                out.append(
                    f"  {tag:<10} xi {t['stiffness_ratio']:.4f}: E_m "
                    f"{t['young_modulus']['mean'] / 1e9:.3f} GPa, dispersion "
                    f"{100 * t['young_modulus']['dispersion']:.1f} %, std(E/E_m) "
                    f"{t['young_modulus']['std_of_ratio_to_mean']:.4f}; nu_m "
                    f"{t['poisson']['mean']:.4f}, dispersion "
                    f"{100 * t['poisson']['dispersion']:.1f} %, std(nu/nu_m) "
                    f"{t['poisson']['std_of_ratio_to_mean']:.4f}")
        if "energy_factor" in rec:
            d = rec["energy_factor"]["eq20_over_eq21_minus_1"]
            out.append(f"  eq. 20 check: e from the strain energies differs from eq. 21 by "
                       f"{100 * min(d):+.2f} .. {100 * max(d):+.2f} %")
    st = rec.get("strength")
    if st:
        out.append("")
        out.append("strength of the calibrated samples")
        out.append(f"{'seed':>6} {'e':>7} {'E[GPa]':>8} {'nu':>7} {'sig_t[MPa]':>10} "
                   f"{'G_f[J/m2]':>9} {'tension post-peak':>24} {'sig_c[MPa]':>10}")
        for row in rows:
            def f(v, scale=1.0, fmt=".3f"):
                return format(v / scale, fmt) if isinstance(v, float) else "-"
            out.append(f"{row['seed']:>6} {f(row['energy_factor_calibrated'], 1, '.4f'):>7} "
                       f"{f(row['young_modulus_calibrated_Pa'], 1e9):>8} "
                       f"{f(row['poisson_ratio_calibrated'], 1, '.4f'):>7} "
                       f"{f(row['tensile_strength_Pa'], 1e6):>10} "
                       f"{f(row['fracture_energy_J_per_m2'], 1, '.2f'):>9} "
                       f"{str(row['tension_post_peak'] or '-'):>24} "
                       f"{f(row['compressive_strength_Pa'], 1e6):>10}")
        for name, key in (("tension", "tension"), ("compression", "compression")):
            if key in st:
                s = st[key]["strength"]
                out.append(f"  sigma_{name[0]}: mean {s['mean'] / 1e6:.3f} MPa, dispersion "
                           f"{100 * s['dispersion']:.1f} %, std(sigma/sigma_m) "
                           f"{s['std_of_ratio_to_mean']:.4f}")
        if "ratio_compression_over_tension" in st:
            out.append(f"  sigma_c/sigma_t = {st['ratio_compression_over_tension']:.2f}; paper: "
                       + st["paper"])
    if "calibrated" in rec:
        p = rec["calibrated"]
        out.append("")
        out.append(f"calibrated: xi = {p['stiffness_ratio']:.5f}, e = {p['energy_factor']:.5f} "
                   f"(seed {p['energy_factor_seed']}), T = {p['tensile_strength_Pa'] / 1e6:.4f}"
                   f" MPa, c = {p['cohesion_Pa'] / 1e6:.4f} MPa, phi_i = "
                   f"{p['internal_friction_deg']:g} deg (held), beta = "
                   f"{p['softening_factor']:.4f}")
    if "results" in rec:
        out.append("targets (sample means):")
        for name, r in rec["results"].items():
            if not isinstance(r, dict):
                continue
            extra = (f", softening in {r['samples_softening']}/{r['samples']}"
                     if "samples_softening" in r else "")
            out.append(f"  {name:<26} {r['value']:.6g} vs {r['target']:.6g} "
                       f"({100 * r['relative_error']:+.2f} %, tolerance "
                       f"{100 * r['tolerance']:.0f} %{extra}): "
                       f"{'reached' if r['reached'] else 'NOT REACHED'}")
    out.append(f"status: {c['status']}" + (f" - {c['note']}" if c["note"] else ""))
    return "\n".join(out)


def _write_outputs(cal: Calibration, out: Path, status: str, note: str,
                   executor: str) -> tuple[dict, list[dict]]:
    import tomli_w

    from sdec_cli.writers import write_text_atomic, write_toml_atomic

    rec = calibration_record(cal, status, note, executor)
    rows = sample_rows(cal)
    write_toml_atomic(out / "calibration.toml", rec)
    write_text_atomic(out / "samples.csv", _csv_text(rows))
    if "calibrated" in rec:
        reached = rec["results"]["all_reached"]
        write_text_atomic(out / "calibrated.toml",
                          _header(cal, reached) + tomli_w.dumps(calibrated_deck(cal)))
    return rec, rows


# --------------------------------------------------------------------------------------------
# the command

def _targets(targets, deck: Deck) -> Targets:
    if targets is None:
        t = Targets()
    elif isinstance(targets, Targets):
        t = targets
    elif isinstance(targets, dict):
        try:
            t = Targets(**targets)
        except TypeError as exc:
            raise UsageError(f"calibration targets: {exc}") from None
    else:
        raise UsageError("calibration targets must be a Targets or a dict")
    t = t.resolved(deck)
    for name in ("young_modulus", "compressive_strength", "tensile_strength",
                 "fracture_energy", "elastic_tolerance", "strength_tolerance",
                 "fracture_energy_tolerance"):
        v = getattr(t, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise UsageError(f"calibration target {name} must be a positive number, got {v!r}")
    if not (-1 < t.poisson_ratio < 0.4):
        raise UsageError(f"calibration target poisson_ratio must be in (-1, 0.4), got "
                         f"{t.poisson_ratio!r}")
    return t


def _check_deck(deck: Deck, deck_path: str) -> None:
    from sdec_cli.programmes import check_available, validate_inputs

    check_available(deck.loading.programme)
    validate_inputs(deck)
    m = deck.material
    if m.stiffness_law != "paper":
        raise DeckError(Problem("material.stiffness_law", 'calibrate identifies the energy '
                                'factor of the paper law (eqs. 6-7, 21); "affine" already '
                                "scales each packing's stiffness to the deck's E, so there is "
                                'no e to identify: use stiffness_law = "paper"', deck_path))
    if deck.specimen.packing_file:
        raise DeckError(Problem("specimen.packing_file", "calibrate makes its own packings "
                                "from the seeds run.seed + k; remove packing_file", deck_path))


def calibrate_job(deck_path: str, samples: int = 20, workers: int | None = None,
                  scheduler: str | None = None, outdir: str | None = None,
                  overrides: list[str] | tuple = (), force: bool = False, quiet: bool = False,
                  *, targets: Targets | dict | None = None, iterations: int = 4,
                  passes: int = 3, elastic_only: bool = False,
                  elastic_strain: float = ELASTIC_STRAIN) -> Path:
    """``sdec calibrate``: validate, prepare the folder, run the calibration, write it.

    ``targets``: :class:`Targets` or a dict of its fields (defaults: the deck's E and nu within
    3 %, sigma_c 50 MPa and sigma_t 5 MPa within 5 %, G_f 60 J/m2 within 20 % with every tension
    sample softening).  ``iterations``: runs per identification step and pass; ``passes``: how
    often the T, c, beta steps are repeated until all hold at once.  ``elastic_only``: stop
    after the energy criterion and xi/e (tests, quick looks).  Returns the output folder.
    """
    from sdec_cli.runlog import RunLog
    from sdec_cli.folders import fresh_folder

    if samples < 1 or iterations < 1 or passes < 1:
        raise UsageError("samples, iterations and passes must be >= 1")
    if workers is not None and workers < 1:
        raise UsageError("--workers must be >= 1")
    if not (0 < elastic_strain < 0.01):
        raise UsageError(f"elastic_strain must be in (0, 0.01), got {elastic_strain!r}")
    deck = load_deck(deck_path, list(overrides))
    _check_deck(deck, deck_path)
    t = _targets(targets, deck)
    out = Path(outdir or Path("runs") / f"{Path(deck_path).stem}-calibration")
    if out.exists():
        if not out.is_dir():
            raise UsageError(f"{out} exists and is not a folder")
        if not force:
            raise UsageError(f"output folder {out} exists; use --force to replace it")
    seeds = [deck.run.seed + k for k in range(samples)]
    log = RunLog(None, quiet)
    executor = _make_executor(workers, scheduler, samples, log)
    try:
        fresh_folder(out, "calibration", deck_path)
        log.attach(out / "calibration.log")
        log(f"sdec {__version__} calibrate {deck_path} -> {out}: {samples} samples (seeds "
            f"{seeds[0]}..{seeds[-1]}), {executor.description}")
        log(f"targets: E {t.young_modulus / 1e9:g} GPa and nu {t.poisson_ratio:g} within "
            f"{100 * t.elastic_tolerance:g} %" + ("" if elastic_only else
            f"; sigma_c {t.compressive_strength / 1e6:g} MPa and sigma_t "
            f"{t.tensile_strength / 1e6:g} MPa within {100 * t.strength_tolerance:g} %; G_f "
            f"{t.fracture_energy:g} J/m2 within {100 * t.fracture_energy_tolerance:g} %"
            + (" with every tension sample softening" if t.require_softening else "")))
        cal = Calibration(deck, deck_path, seeds, t, executor, log, iterations, passes,
                          elastic_only, elastic_strain)
        try:
            cal.run()
        except SdecError as exc:
            _write_outputs(cal, out, "stopped", str(exc), executor.description)
            log(f"error: {exc}")
            raise
        res = cal.results()
        missed = [k for k, v in res.items() if not v["reached"]]
        notes = list(cal.stage_notes)
        if missed:
            notes.insert(0, "not reached within the iteration budget (iterations "
                         f"{iterations} per step, {passes} passes): {', '.join(missed)}")
        status = "all targets reached" if not missed else "targets NOT all reached"
        if elastic_only:
            status = ("elastic targets reached" if not missed else
                      "elastic targets NOT reached") + " (elastic phase only)"
            notes = [n for n in notes if not n.startswith("elastic phase only")] + [
                "T, c, beta are the deck's, not identified"]
        rec, rows = _write_outputs(cal, out, status, "; ".join(notes), executor.description)
        text = report_text(rec, rows)
        log.file.write(text + "\n")
        log.file.flush()
        log.clear_bar()
        print(text, flush=True)
        print(f"wrote {out}/calibration.toml, samples.csv, calibrated.toml, calibration.log",
              flush=True)
    finally:
        executor.close()
        log.close()
    return out


# --------------------------------------------------------------------------------------------
# figures (sdec plot on a calibration folder)

def plot_calibration(folder: Path) -> list[str]:
    """PNGs of a calibration folder: E/E_m and nu/nu_m per sample before and after (the paper's
    Figs. 5-6), E against the sum of the interaction surfaces (Fig. 7), and the strengths per
    sample.  Needs matplotlib (``pip install 'sdec[plot]'``)."""
    import tomllib

    folder = Path(folder)
    try:
        rec = tomllib.loads((folder / "calibration.toml").read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"cannot read {folder / 'calibration.toml'}: {exc}") from None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import MaxNLocator
    except ImportError:
        raise UsageError("sdec plot needs matplotlib: pip install 'sdec[plot]' "
                         "(or pip install matplotlib)") from None
    el = rec.get("elastic", {})
    if "before" not in el:
        raise UsageError(f"{folder / 'calibration.toml'} holds no elastic results (the "
                         "calibration stopped before them)")
    seeds = rec["calibration"]["seeds"]
    k = np.arange(1, len(seeds) + 1)
    series = [(tag, el[tag]) for tag in ("before", "after", "calibrated") if tag in el]
    names = {"before": "before (deck's e)", "after": "after the energy criterion",
             "calibrated": "calibrated (xi and e identified)"}
    marks = {"before": "o", "after": "s", "calibrated": "^"}
    written = []
    for fig_no, (key, stat, ylabel, fname) in enumerate((
            ("E_over_E_m", "young_modulus", "E / E_m", "calibration_E.png"),
            ("nu_over_nu_m", "poisson", "nu / nu_m", "calibration_nu.png")), start=5):
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for tag, t in series:
            s = t[stat]
            ax.plot(k, t[key], marks[tag], label=f"{names[tag]}: dispersion "
                    f"{100 * s['dispersion']:.1f} %, std {s['std_of_ratio_to_mean']:.3f}")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xlabel("sample")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{ylabel} per sample (paper Fig. {fig_no})")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / fname
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))
    # Fig. 7: the relation within the deck's packings (left), and what the criterion makes of
    # it (right: the surfaces are rescaled, E no longer follows them)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, group in ((axes[0], series[:1]), (axes[1], series[1:])):
        for tag, t in group:
            a = np.array(t["interaction_surface_sum_m2"]) * 1e6
            e = np.array(t["young_modulus_Pa"]) / 1e9
            label = names[tag]
            if len(a) >= 3 and np.ptp(a) > 0 and np.ptp(e) > 0:
                r = float(np.corrcoef(a, e)[0, 1])
                fit = np.polyfit(a, e, 1)
                xs = np.array([a.min(), a.max()])
                ax.plot(xs, np.polyval(fit, xs), "-", color="0.6", lw=0.8)
                label += f" (r = {r:.2f})"
            ax.plot(a, e, marks[tag], label=label)
        ax.set_xlabel("sum of the interaction surfaces [mm$^2$]")
        ax.set_ylabel("E [GPa]")
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.legend(fontsize=7)
    axes[0].set_title("E against the sum of interaction surfaces (paper Fig. 7)", fontsize=9)
    axes[1].set_title("with the energy criterion", fontsize=9)
    fig.tight_layout()
    path = folder / "calibration_E_vs_surface.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    written.append(str(path))
    st = rec.get("strength", {})
    if "tension" in st or "compression" in st:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for key, col, label in (("tension", "tensile_strength_Pa", "sigma_t / sigma_tm"),
                                ("compression", "compressive_strength_Pa",
                                 "sigma_c / sigma_cm")):
            if key in st:
                v = np.array(st[key][col])
                s = st[key]["strength"]
                ax.plot(k, v / v.mean(), "o" if key == "tension" else "s",
                        label=f"{label}: mean {s['mean'] / 1e6:.2f} MPa, dispersion "
                        f"{100 * s['dispersion']:.1f} %")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xlabel("sample")
        ax.set_ylabel("strength / mean")
        ax.set_title("strengths of the calibrated samples")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / "calibration_strength.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(str(path))
    return written
