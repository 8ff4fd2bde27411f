"""``sdec run``: the run folder, the step loop, checkpoints and resume.

The run folder contract (README): ``deck.resolved.toml``, ``run.log``, ``history.csv``,
``snapshots/*.vtu`` with ``snapshots.pvd``, ``summary.toml``, ``state.h5``.  A bad deck is
rejected before anything is written; an existing folder is untouched unless ``--force`` (start
again) or ``--resume`` (continue from its ``state.h5``).

The step loop is :class:`sdec_cli.loop.Run` (its docstring has the pseudocode): advance to the
next trigger (history row, snapshot, checkpoint, servo, step limit), record, decide, write.  ``state.h5`` holds everything needed
to continue bit for bit: element, link and contact arrays, platen kinematics, clock, programme
state and output counters; it is written atomically, so a run killed at any moment resumes from
its last checkpoint and reproduces the uninterrupted run exactly.  SIGINT and SIGTERM write a
final checkpoint and stop with exit 1.
"""

from __future__ import annotations

import json
import shlex
import time
from pathlib import Path


from sdec_cli import __version__
from sdec_cli.deck import Deck, load_deck, resolved_dict
from sdec_cli.errors import DeckError, Problem, SdecError, UsageError
from sdec_cli.specimen.assembly import build_simulation, describe_build
from sdec_cli.io.cracks import crack_summary, load_axis, write_crack_csv
from sdec_cli.estimate import check_disk, check_fits
from sdec_cli.loop import Run
from sdec_cli.io.runlog import (COMPILE_SECONDS, RunLog, StopWhileBuilding, prov_text, provenance,
                             step_kernels_cached)
from sdec_cli.programmes import check_available, make_programme, programme_class, validate_inputs
from sdec_cli.programmes.base import Programme

# keys a resumed run may change (they do not change the physics)
RESUMABLE_CHANGES = {("run", "max_steps"), ("run", "checkpoint_every"),
                     ("run", "checkpoint_minutes"), ("run", "threads"), ("title",)}


def _diff_keys(a: dict, b: dict, prefix=()) -> list[tuple]:
    out = []
    for k in sorted(set(a) | set(b)):
        if k == "sdec_version":
            continue
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _diff_keys(va, vb, prefix + (k,))
        elif va != vb:
            out.append(prefix + (k,))
    return out


def run_deck(deck_path: str, outdir: str | None, overrides: list[str], force: bool = False,
             resume: bool = False, quiet: bool = False) -> Path:
    """Validate, prepare the run folder, run; returns the folder."""
    import tomli_w

    from sdec_cli.io import folders
    from sdec_cli.io.writers import write_text_atomic

    deck = load_deck(deck_path, overrides)
    check_available(deck.loading.programme)
    validate_inputs(deck)
    size = check_fits(deck)  # before anything is built: what cannot fit is refused
    out = Path(outdir or Path("runs") / Path(deck_path).stem)
    if force and resume:
        raise UsageError("--force and --resume exclude each other")
    resolved = resolved_dict(deck)
    inputs = folders.deck_inputs(deck)
    if resume:
        state_file = out / "state.h5"
        if not state_file.is_file():
            raise UsageError(f"--resume: {state_file} does not exist; nothing to continue")
        folders.check_marked(out, "run")
        import tomllib

        try:
            old = tomllib.loads((out / "deck.resolved.toml").read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise UsageError(f"--resume: cannot read {out / 'deck.resolved.toml'}: {exc}") from None
        changed = [k for k in _diff_keys(old, resolved) if k not in RESUMABLE_CHANGES]
        if changed:
            keys = ", ".join(".".join(k) for k in changed[:8])
            raise DeckError(Problem("--resume", f"the deck differs from the run's "
                                    f"deck.resolved.toml at {keys}; only run.max_steps, "
                                    "run.checkpoint_* and run.threads may change"))
    elif out.exists() and not force:
        raise UsageError(f"output folder {out} exists; use --force to replace it "
                         "(or --resume to continue it)")
    elif out.exists():
        folders.check_replaceable(out, "run", deck_path, inputs)
    folders.check_writable(out)  # before the build: an unwritable -o is told at once
    check_disk(size, out)  # and outputs that cannot fit on its disk
    lock = folders.FolderLock(out) if out.is_dir() else None  # one run per folder
    log = RunLog(None, quiet)
    prov = provenance(deck)
    what = "resuming" if resume else "running"
    log(f"sdec {__version__} {what} {deck_path} -> {out} (programme "
        f"{deck.loading.programme}, seed {deck.run.seed}, numpy {prov['numpy_version']}, numba "
        f"{prov['numba_version']})")
    log(f"estimate: {size.verdict().removeprefix('deck OK: ')}")
    # everything that can reject the input happens before anything is written
    try:
        with StopWhileBuilding():
            built = build(deck, log)
        if resume:
            restore(deck, out, built, log)
    except BaseException:
        if lock:
            lock.release()
        raise
    try:
        if not resume:
            lock = folders.fresh_folder(out, "run", deck_path, inputs, lock, say=log,
                                        replace=force)
        log.attach(out / "run.log")
        write_text_atomic(out / "deck.resolved.toml",
                          f"# {prov_text(deck)}, from {deck_path}\n"
                          "# every default filled in; `sdec run` on this file reproduces the "
                          f"run\n# {threads_used(deck, built['sim'])}\n"
                          + tomli_w.dumps(resolved))
        # the resume hint on a signal: this command's deck and overrides (a batch job's too)
        again = shlex.join([str(deck_path)] + [a for o in overrides for a in ("--set", o)])
        run_in_folder(deck, out, log, built, resume, again)
    except OSError as exc:
        msg = f"I/O error: {exc.strerror or exc} ({exc.filename or out})"
        log.file_only(f"error: {msg}")  # the CLI prints it
        raise SdecError(msg) from None
    except SdecError as exc:
        log.file_only(f"error: {exc}")
        raise
    finally:
        log.close()
        folders.record(out, "run")  # what this run wrote, for a later --force
        if lock:
            lock.release()
    return out


def threads_used(deck: Deck, sim) -> str:
    """The thread count of the step, in words (the resolved deck keeps the deck's value)."""
    asked = deck.run.threads
    if asked == 0:
        return f"run.threads = 0: every core, {sim.threads} thread(s)"
    if asked > sim.threads:
        return f"run.threads = {asked}: {sim.threads} thread(s), all that numba sees"
    return f"run.threads = {asked}: {sim.threads} thread(s)"


def _thread_words(sim, run: dict) -> str:
    """The thread count of the performance line; with run.threads = 0 on several cores, the
    share of the stepping the governor (sdec_cli.governor) spent on one thread."""
    words = f"{sim.threads} thread(s)"
    one = run.get("threads_one_wall_s", 0.0)
    total = one + run.get("threads_all_wall_s", 0.0)
    if total > 0:
        words += (f" (1 thread for {100 * one / total:.0f} % of the stepping, "
                  f"{run['threads_auto_switches']} switch(es))")
    return words


def build(deck: Deck, log: RunLog) -> dict:
    """Packing, simulation and programme: all input checks that need a build."""
    t0 = time.perf_counter()
    if not step_kernels_cached():  # a silence of a minute otherwise
        log(f"compiling the step kernels, first run only, about {COMPILE_SECONDS} s")
    packing, origin, sim = build_simulation(deck, log)
    info = describe_build(deck, packing, origin, sim)
    rep = sim.report
    log(f"specimen: {sim.n_spec} elements ({origin} packing), phi_g {sim.phi_g:.4f}, "
        f"{rep.links} links ({rep.links_per_element:.2f} per element, "
        f"{rep.links_per_element_interior:.2f} inside)")
    log(f"affine estimate: E_V = {rep.voigt_young_modulus / 1e9:.2f} GPa, "
        f"nu_V = {rep.voigt_poisson_ratio:.3f} (deck: {deck.material.young_modulus / 1e9:.2f} "
        f"GPa, {deck.material.poisson_ratio:.3f}); xi = {rep.xi:.4f}")
    log(f"time step {sim.dt:.4g} s = {sim.dt / sim.dt_crit:.3f} of the critical "
        f"{sim.dt_crit:.4g} s (rigorous lower bound {sim.dt_crit_bound:.4g} s); "
        f"{threads_used(deck, sim)}")
    programme = make_programme(deck, sim, deck.specimen)
    t1 = time.perf_counter()
    sim.compile()  # so that the stepping wall time is stepping only
    compile_time = time.perf_counter() - t1
    log(f"step kernel ready in {compile_time:.1f} s (compiled once, then loaded from the cache)")
    return {"sim": sim, "programme": programme, "info": info,
            "build_time": t1 - t0, "compile_time": compile_time}


def simulate(deck: Deck, quiet: bool = True) -> dict:
    """Run a validated deck in memory, writing nothing: the summary ``sdec run`` would write,
    with the history rows under ``"history"`` (for calibration and scripts)."""
    log = RunLog(None, quiet)
    built = build(deck, log)
    counters = {"history_rows": 0, "wall": 0.0}
    rows, wall, reason = Run(deck, built["sim"], built["programme"], None, log, counters,
                             False).run()
    summary = _summary(deck, built, rows, wall, reason, counters)
    summary["history"] = rows
    return summary


def _shares(sim, counters: dict) -> dict:
    """The loop's wall time by part (docs/architecture.md, "Performance line"): links,
    contacts and integration split the kernel's time by a sample (sdec_cli.kernel_shares);
    rebuilds and output are timed; other is the rest (servo, progress)."""
    loop = counters.get("loop_wall_s", 0.0)
    kernel = counters.get("kernel_wall_s", 0.0)
    if loop <= 0 or kernel <= 0:
        return {}
    rebuild = min(sim.rebuild_wall, kernel)
    split = sim.sample_kernel_shares(kernel - rebuild)
    if not split:
        return {}
    out = {"loop_wall_time_s": loop}
    for part in ("links", "contacts", "integration"):
        out[f"share_{part}"] = split[part] * (kernel - rebuild) / loop
    out["share_rebuilds"] = rebuild / loop
    out["share_output"] = counters.get("output_wall_s", 0.0) / loop
    out["share_other"] = max(0.0, 1.0 - sum(v for k, v in out.items() if k.startswith("share_")))
    out["shares_note"] = (f"links, contacts and integration split the kernel time by {split['steps']}"
                          " steps of each alone on a copy of the final state (sampled); "
                          "rebuilds and output timed")
    return out


def _summary(deck: Deck, built: dict, rows: list, wall: float, reason: str,
             counters: dict) -> dict:
    sim, programme = built["sim"], built["programme"]
    links = sim.report.links
    summary = dict(provenance(deck),
                   result=programme.summary(rows),
                   run={"steps": sim.step, "time_s": sim.time, "stepping_wall_time_s": wall,
                        "build_wall_time_s": built["build_time"],
                        "compile_wall_time_s": built["compile_time"], "stop_reason": reason,
                        "contact_rebuilds": sim.rebuilds, "threads": sim.threads,
                        "link_updates_per_s": sim.step * links / wall if wall > 0 else 0.0,
                        "steps_per_s": sim.step / wall if wall > 0 else 0.0,
                        "element_steps_per_s": (sim.step * sim.state.elements.n / wall
                                                if wall > 0 else 0.0),
                        "outside_kernel_fraction": counters.get("outside_kernel_fraction", 0.0),
                        **{k: v for k, v in counters.items() if k.startswith("threads_")},
                        **_shares(sim, counters)},
                   cracks=crack_summary(sim, load_axis(programme)),
                   **built["info"])
    summary["result"]["stop_reason"] = reason
    return summary


def restore(deck: Deck, out: Path, built: dict, log: RunLog) -> None:
    """Load the checkpoint of ``out`` into the built simulation (raises before any write)."""
    from sdec_cli.io.folders import folder_id
    from sdec_cli.io.integrity import deck_digest
    from sdec_cli.io.writers import read_state_h5

    sim, programme = built["sim"], built["programme"]
    arrays, attrs = read_state_h5(out / "state.h5")
    if attrs.get("deck_sha256") != deck_digest(resolved_dict(deck), RESUMABLE_CHANGES):
        raise DeckError(Problem("--resume", f"{out / 'state.h5'} was written by a run of "
                                "another deck (or deck.resolved.toml was edited); expected the "
                                "checkpoint of this deck: start again with --force"))
    if attrs.get("folder_id") != folder_id(out):
        raise DeckError(Problem("--resume", f"{out / 'state.h5'} belongs to another run folder "
                                f"than {out}; expected the folder's own checkpoint"))
    finished = str(attrs.get("finished", ""))
    if finished:
        by_limit = finished.startswith("step limit")
        if not (by_limit and deck.run.max_steps > int(attrs["step"])):
            hint = ("raise run.max_steps above the steps made" if by_limit else
                    "it stopped by its own criterion; start again with --force")
            raise UsageError(f"--resume: the run in {out} has finished ({finished}); {hint}")
    try:
        sim.restore(arrays, attrs, deck.output.history_every)
        if hasattr(programme, "set_state"):
            programme.set_state(json.loads(attrs["programme_state"]))
        built["counters"] = {"history_rows": int(attrs["history_rows"]),
                             "wall": float(attrs["stepping_wall_time_s"])}
    except (KeyError, ValueError) as exc:
        raise DeckError(Problem("state.h5", f"incomplete checkpoint ({exc}); start again "
                                "with --force")) from None
    log(f"resuming from step {sim.step} (time {sim.time:.6g} s)")


def run_in_folder(deck: Deck, out: Path, log: RunLog, built: dict, resume: bool = False,
                  deck_path: str = "") -> dict:
    """Restore if resuming, run the programme, write the summary; returns it.  ``deck_path``:
    what follows ``sdec run`` in the resume hint (the deck and its ``--set`` overrides)."""
    from sdec_cli.io.writers import write_toml_atomic

    sim, programme = built["sim"], built["programme"]
    counters = built.get("counters", {"history_rows": 0, "wall": 0.0})
    rows, wall, reason = Run(deck, sim, programme, out, log, counters, resume, deck_path,
                             checkpoint=checkpoint).run()
    summary = _summary(deck, built, rows, wall, reason, counters)
    if deck.output.cracks:
        write_crack_csv(out / "cracks.csv", sim, load_axis(programme))
    write_toml_atomic(out / "summary.toml", summary)
    res = summary["result"]
    run = summary["run"]
    log.result(f"{out}: done: {reason}; {sim.step} steps in {wall:.1f} s")
    log(f"performance: {run['steps_per_s']:.0f} steps/s, "
        f"{run['element_steps_per_s'] / 1e6:.2f} M element-steps/s, "
        f"{run['link_updates_per_s'] / 1e6:.1f} M link-updates/s on {_thread_words(sim, run)}; "
        f"{100 * run['outside_kernel_fraction']:.0f} % of the loop outside the step kernel "
        f"(records, snapshots, checkpoints); {sim.rebuilds} contact rebuilds")
    if "share_links" in run:
        log(f"loop time {run['loop_wall_time_s']:.1f} s: " + ", ".join(
            f"{part} {100 * run['share_' + part]:.0f} %" for part in
            ("links", "contacts", "integration", "rebuilds", "output", "other"))
            + " (links/contacts/integration sampled)")
    for line in programme.result_lines(res):
        log.result(line)
    return summary


def result_line(res: dict) -> str:
    """The first result line of a summary's ``[result]`` (its programme's,
    ``Programme.result_lines``), e.g. ``E = 29.6 GPa (Young's modulus, fit over 10-40 % of the
    peak), nu = 0.270 (Poisson's ratio, same fit); peak stress 50.9 MPa (compressive
    strength) at strain 2.27e-03; post-peak: ...``."""
    cls = programme_class(res.get("programme"), strict=False) or Programme
    return cls.result_lines(res)[0]


def checkpoint(path: Path, sim, deck: Deck, programme, history_rows: int, wall: float,
               finished: str = "") -> None:
    from sdec_cli.io.folders import folder_id, record
    from sdec_cli.io.integrity import deck_digest
    from sdec_cli.io.writers import write_state_h5

    attrs = dict(sim.state_attrs(), **provenance(deck), history_rows=history_rows,
                 deck_sha256=deck_digest(resolved_dict(deck), RESUMABLE_CHANGES),
                 folder_id=folder_id(path.parent),
                 stepping_wall_time_s=wall, finished=finished,
                 programme_state=json.dumps(getattr(programme, "get_state", dict)()))
    write_state_h5(path, sim.state_arrays(), attrs)
    record(path.parent, "run")  # a run killed after this checkpoint is still known
