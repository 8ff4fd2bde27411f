"""What each CLI command does: deck -> packing -> simulation -> programme -> run folder.

The run folder contract (README): ``deck.resolved.toml``, ``run.log``, ``history.csv``,
``snapshots/*.vtu`` with ``snapshots.pvd``, ``summary.toml``, ``state.h5``.  A bad deck is
rejected before anything is written.  The step loop (:func:`_step_loop`) is one page:
advance to the next event, record, snapshot, checkpoint, stop criteria.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import tomli_w

from sdec_cli import __version__
from sdec_cli.deck import Deck, load_deck, resolved_dict, section_dict
from sdec_cli.errors import SdecError, UsageError
from sdec_cli.programmes import check_available, make_programme

PACKING_ALGORITHM = "fcc-forcebiased-1"  # part of the cache key: bump when packing.py changes


class RunLog:
    """Lines to run.log (always) and to the terminal (unless quiet)."""

    def __init__(self, path: Path | None, quiet: bool):
        self.quiet = quiet
        self.file = open(path, "a", encoding="utf-8") if path else None
        self.tty = sys.stderr.isatty() and not quiet
        self._bar = False

    def __call__(self, text: str) -> None:
        if self.file:
            self.file.write(text + "\n")
            self.file.flush()
        if not self.quiet:
            self.clear_bar()
            print(text, file=sys.stderr)

    def bar(self, text: str) -> None:
        if self.tty:
            print("\r" + text[:110].ljust(110), end="", file=sys.stderr, flush=True)
            self._bar = True

    def clear_bar(self) -> None:
        if self._bar:
            print("\r" + " " * 110 + "\r", end="", file=sys.stderr, flush=True)
            self._bar = False

    def close(self) -> None:
        self.clear_bar()
        if self.file:
            self.file.close()


# --------------------------------------------------------------------------------------------
# packing: generated from the seed (cached by a hash of the specimen section) or read

def cache_dir() -> Path:
    base = os.environ.get("SDEC_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "sdec")
    return Path(base) / "packings"


def packing_key(deck: Deck) -> str:
    spec = section_dict(deck, "specimen")
    spec.pop("packing_file", None)
    blob = json.dumps({"specimen": spec, "seed": deck.run.seed, "algorithm": PACKING_ALGORITHM},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def get_packing(deck: Deck, log=None):
    """The deck's packing: from specimen.packing_file, the cache, or built and cached."""
    from sdec_cli import packing as pk
    from sdec_cli.writers import atomic_path

    gamma = deck.material.interaction_range
    if deck.specimen.packing_file:
        return pk.read_packing_h5(deck.specimen.packing_file), "file"
    path = cache_dir() / f"{packing_key(deck)}.h5"
    if path.is_file():
        try:
            return pk.read_packing_h5(path), "cache"
        except SdecError:
            pass  # unreadable cache entry: rebuild it
    t0 = time.perf_counter()
    packing = pk.build_packing(deck.specimen, deck.run.seed, gamma=gamma)
    if log:
        log(f"packing built in {time.perf_counter() - t0:.2f} s")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            pk.write_packing_h5(tmp, packing)
    except OSError:
        pass  # a read-only cache is not an error
    return packing, "built"


def _interior_mask(deck: Deck, packing) -> np.ndarray:
    """Elements farther than two largest radii from every face (for 'links inside')."""
    s = deck.specimen
    p, r = packing.pos, packing.radius
    margin = 2.0 * float(r.max())
    inside = (p[:, 2] > margin) & (p[:, 2] < s.height - margin)
    if s.shape == "cylinder":
        inside &= np.hypot(p[:, 0], p[:, 1]) < s.diameter / 2 - margin
    else:
        inside &= (np.abs(p[:, 0]) < s.width / 2 - margin) & (np.abs(p[:, 1]) < s.depth / 2 - margin)
    return inside


def build_simulation(deck: Deck, log=None):
    from sdec_cli import packing as pk
    from sdec_cli.simulation import build

    packing, origin = get_packing(deck, log)
    sim = build(deck, packing, pk.specimen_volume(deck.specimen), _interior_mask(deck, packing))
    return packing, origin, sim


def describe_build(deck: Deck, packing, origin: str, sim) -> dict:
    """The derived quantities of a built specimen (printed by check and run, in the summary)."""
    rep = sim.report
    q = {k: v for k, v in packing.quality.items() if isinstance(v, (int, float, str))}
    return {
        "packing": dict(q, origin=origin),
        "links": {
            "links": rep.links, "platen_links": rep.platen_links,
            "links_per_element": rep.links_per_element,
            "links_per_element_interior": rep.links_per_element_interior,
            "xi_ks_over_kn": rep.xi, "kappa_Pa": rep.kappa,
            "interaction_surface_sum_m2": rep.interaction_surface_sum},
        "elastic_estimate": {
            "voigt_young_modulus_Pa": rep.voigt_young_modulus,
            "voigt_poisson_ratio": rep.voigt_poisson_ratio,
            "voigt_isotropic_young_modulus_Pa": rep.voigt_isotropic_young_modulus,
            "voigt_isotropic_poisson_ratio": rep.voigt_isotropic_poisson_ratio,
            "deck_young_modulus_Pa": deck.material.young_modulus,
            "deck_poisson_ratio": deck.material.poisson_ratio},
        "time_step": {"critical_s": sim.dt_crit, "critical_lower_bound_s": sim.dt_crit_bound,
                      "used_s": sim.dt, "fraction_of_critical": sim.dt / sim.dt_crit},
        "elements": {"specimen": sim.n_spec, "platen": int(len(packing.radius) - sim.n_spec),
                     "global_solid_fraction": sim.phi_g},
    }


def _format_block(title: str, d: dict) -> str:
    return tomli_w.dumps({title: d})


# --------------------------------------------------------------------------------------------
# commands

def check_job(deck_path: str, overrides: list[str], build: bool = True) -> str:
    deck = load_deck(deck_path, overrides)
    out = ["# resolved deck", tomli_w.dumps(resolved_dict(deck))]
    if not check_available(deck.loading.programme, strict=False):
        out.append(f"# note: the {deck.loading.programme} programme is not implemented yet; "
                   "`sdec run` will stop with exit code 1")
    if build:
        packing, origin, sim = build_simulation(deck)
        out += ["# derived quantities", tomli_w.dumps(describe_build(deck, packing, origin, sim))]
        e_v = sim.report.voigt_young_modulus
        nu_v = sim.report.voigt_poisson_ratio
        out.append(f"# affine (Voigt) estimate of the built specimen: E_V = {e_v / 1e9:.2f} GPa "
                   f"(deck {deck.material.young_modulus / 1e9:.2f}), nu_V = {nu_v:.3f} "
                   f"(deck {deck.material.poisson_ratio:.3f})")
    return "\n".join(out)


def _prepare_dir(outdir: Path, force: bool) -> None:
    if outdir.exists():
        if not force:
            raise UsageError(f"output folder {outdir} exists; use --force to replace it")
        if outdir.is_dir():
            shutil.rmtree(outdir)
        else:
            raise UsageError(f"{outdir} exists and is not a folder")
    outdir.mkdir(parents=True)


def pack_job(deck_path: str, outdir: str | None, overrides: list[str], force: bool) -> str:
    from sdec_cli import packing as pk

    deck = load_deck(deck_path, overrides)
    out = Path(outdir or Path("runs") / f"{Path(deck_path).stem}-packing")
    if out.exists() and not force:
        raise UsageError(f"output folder {out} exists; use --force to replace it")
    t0 = time.perf_counter()
    packing = pk.build_packing(deck.specimen, deck.run.seed, gamma=deck.material.interaction_range)
    elapsed = time.perf_counter() - t0
    _prepare_dir(out, force)
    pk.write_packing_h5(out / "packing.h5", packing)
    pk.write_packing_vtu(out / "packing.vtu", packing)
    pk.write_histogram_csv(out / "size_histogram.csv", packing)
    q = {k: v for k, v in packing.quality.items() if isinstance(v, (int, float, str))}
    q["build_time_s"] = elapsed
    from sdec_cli.writers import write_toml_atomic

    write_toml_atomic(out / "quality.toml", {"quality": q})
    return tomli_w.dumps({"quality": q}) + f"\nwrote {out}/packing.h5, packing.vtu, " \
        "size_histogram.csv, quality.toml"


def run_job(deck_path: str, outdir: str | None, overrides: list[str], force: bool = False,
            resume: bool = False, quiet: bool = False) -> Path:
    from sdec_cli.errors import MissingFeatureError

    deck = load_deck(deck_path, overrides)
    check_available(deck.loading.programme)
    if resume:
        raise MissingFeatureError("--resume is not implemented yet (issue: reliability); "
                                  "nothing was changed")
    out = Path(outdir or Path("runs") / Path(deck_path).stem)
    if out.exists() and not force:
        raise UsageError(f"output folder {out} exists; use --force to replace it "
                         "(or --resume to continue it)")
    _prepare_dir(out, force)
    from sdec_cli.writers import write_toml_atomic

    resolved = resolved_dict(deck)
    write_toml_atomic(out / "deck.resolved.toml", resolved)
    log = RunLog(out / "run.log", quiet)
    try:
        log(f"sdec {__version__}: {deck_path} -> {out} (programme {deck.loading.programme}, "
            f"seed {deck.run.seed})")
        _run(deck, out, log)
    except SdecError as exc:
        log(f"error: {exc}")
        raise
    finally:
        log.close()
    return out


def _run(deck: Deck, out: Path, log: RunLog) -> None:
    from sdec_cli.writers import write_toml_atomic

    t0 = time.perf_counter()
    packing, origin, sim = build_simulation(deck, log)
    info = describe_build(deck, packing, origin, sim)
    rep = sim.report
    log(f"specimen: {sim.n_spec} elements ({origin} packing), phi_g {sim.phi_g:.4f}, "
        f"{rep.links} links ({rep.links_per_element:.2f} per element, "
        f"{rep.links_per_element_interior:.2f} inside)")
    log(f"affine estimate: E_V = {rep.voigt_young_modulus / 1e9:.2f} GPa, "
        f"nu_V = {rep.voigt_poisson_ratio:.3f} (deck: {deck.material.young_modulus / 1e9:.2f} GPa, "
        f"{deck.material.poisson_ratio:.3f}); xi = {rep.xi:.4f}")
    log(f"time step {sim.dt:.4g} s = {sim.dt / sim.dt_crit:.3f} of the critical "
        f"{sim.dt_crit:.4g} s (rigorous lower bound {sim.dt_crit_bound:.4g} s)")
    programme = make_programme(deck, sim, deck.specimen)
    build_time = time.perf_counter() - t0
    rows, wall, reason = _step_loop(deck, sim, programme, out, log)
    summary = {"sdec_version": __version__, "seed": deck.run.seed,
               "result": programme.summary(rows),
               "run": {"steps": sim.step, "time_s": sim.time, "stepping_wall_time_s": wall,
                       "build_wall_time_s": build_time, "stop_reason": reason,
                       "contact_rebuilds": sim.rebuilds,
                       "link_updates_per_s": sim.step * rep.links / wall if wall > 0 else 0.0},
               **info}
    summary["result"]["stop_reason"] = reason
    write_toml_atomic(out / "summary.toml", summary)
    res = summary["result"]
    log(f"done: {reason}; {sim.step} steps in {wall:.1f} s "
        f"({summary['run']['link_updates_per_s'] / 1e6:.1f} M link-updates/s)")
    if "peak_stress_Pa" in res:
        log(f"peak stress {res['peak_stress_Pa'] / 1e6:.2f} MPa at strain "
            f"{res['strain_at_peak']:.3e}; E = {res.get('young_modulus_Pa', float('nan')) / 1e9:.2f}"
            f" GPa, nu = {res.get('poisson_ratio', float('nan')):.3f}; post-peak: "
            f"{res.get('post_peak')}")


def _snapshot(writers, sim, programme, deck: Deck) -> None:
    """One snapshot: all elements (and links), plus the axial cut when asked."""
    from sdec_cli.observables import damage, element_strain, element_stress

    st = sim.state
    e = st.elements
    data = {"radius": e.radius, "group": e.group.astype(np.int32),
            "displacement": e.pos - e.pos0, "velocity": e.vel, "damage": damage(st),
            "stress": element_stress(st, sim.phi_g), "strain": element_strain(st)}
    if hasattr(programme, "snapshot_extra"):
        data.update(programme.snapshot_extra())
    lk = st.links
    links = link_data = None
    if deck.output.snapshot_links:
        links = np.column_stack([lk.i, lk.j])
        link_data = {"link_state": lk.state.astype(np.int32), "normal_force": lk.fn}
    writers[0].write(st.clock.step, st.clock.time, e.pos, data, links, link_data)
    if len(writers) > 1:
        keep = np.flatnonzero(np.abs(e.pos0[:, 1]) <= deck.output.axial_cut)
        writers[1].write(st.clock.step, st.clock.time, e.pos[keep],
                         {k: v[keep] for k, v in data.items()})


def _checkpoint(path: Path, sim, deck: Deck) -> None:
    from sdec_cli.writers import write_state_h5

    st = sim.state
    arrays = {}
    for prefix, obj in (("elements", st.elements), ("links", st.links),
                        ("contacts", st.contacts)):
        for name, value in vars(obj).items():
            if isinstance(value, np.ndarray):
                arrays[f"{prefix}/{name}"] = value
    arrays["simulation/acc"] = sim.acc
    arrays["simulation/prog"] = sim.prog
    arrays["simulation/table"] = sim.table
    attrs = {"step": st.clock.step, "time": st.clock.time, "dt": sim.dt,
             "sdec_version": __version__, "seed": deck.run.seed,
             "retired_slip": st.contacts.retired_slip, "mode": sim.mode,
             "numpy_version": np.__version__}
    write_state_h5(path, arrays, attrs)


def _step_loop(deck: Deck, sim, programme, out: Path, log: RunLog):
    """Advance to the next event; record; snapshot; checkpoint; stop."""
    from sdec_cli.writers import HistoryWriter, SnapshotWriter

    o, r = deck.output, deck.run
    snaps = [SnapshotWriter(out)]
    if o.axial_cut > 0:
        snaps.append(SnapshotWriter(out, prefix="cut"))
    rows: list[dict] = []
    reason = ""
    wall = 0.0
    last_ckpt = time.monotonic()
    with HistoryWriter(out / "history.csv", list(programme.columns)) as hist:
        row = programme.observe()
        hist.write([row[c] for c in programme.columns])
        rows.append(row)
        _snapshot(snaps, sim, programme, deck)
        while not reason:
            step = sim.step
            events = [o.history_every - step % o.history_every, r.max_steps - step]
            if o.snapshot_every:
                events.append(o.snapshot_every - step % o.snapshot_every)
            if r.checkpoint_every:
                events.append(r.checkpoint_every - step % r.checkpoint_every)
            t0 = time.perf_counter()
            sim.advance(min(events))
            wall += time.perf_counter() - t0
            step = sim.step
            if step % o.history_every == 0 or step >= r.max_steps:
                row = programme.observe()
                hist.write([row[c] for c in programme.columns])
                rows.append(row)
                reason = programme.update(row)
                frac = programme.progress(row)
                eta = wall / frac * (1 - frac) if frac > 0 else float("nan")
                log.bar(f"step {step}  {programme.status(row)}  ETA <= {eta:.0f} s")
            if not reason and step >= r.max_steps:
                reason = f"step limit run.max_steps = {r.max_steps} reached"
            if o.snapshot_every and step % o.snapshot_every == 0:
                _snapshot(snaps, sim, programme, deck)
            if (r.checkpoint_every and step % r.checkpoint_every == 0) or (
                    r.checkpoint_minutes and time.monotonic() - last_ckpt > 60 * r.checkpoint_minutes):
                _checkpoint(out / "state.h5", sim, deck)
                last_ckpt = time.monotonic()
        programme.stop_reason = reason
        if not (o.snapshot_every and sim.step % o.snapshot_every == 0):
            _snapshot(snaps, sim, programme, deck)
        _checkpoint(out / "state.h5", sim, deck)
    log.clear_bar()
    return rows, wall, reason


def plot_job(run_dir: str) -> list[str]:
    from sdec_cli.plot import plot_run

    return plot_run(Path(run_dir))
