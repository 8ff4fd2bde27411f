"""``sdec calibrate`` as one call, :func:`calibrate_job`: check the deck and the targets,
choose the executor, prepare the output folder and the log, run the procedure, write the
reports (also when it stops), print the summary.
"""

from __future__ import annotations

import math
from pathlib import Path

from sdec_cli import __version__
from sdec_cli.calibrate.procedure import (ELASTIC_STRAIN, ENERGY_MEASURES, SUBSET, Calibration,
                                          Targets)
from sdec_cli.calibrate.report import report_text, write_outputs
from sdec_cli.calibrate.samples import SampleRunner
from sdec_cli.deck import Deck, load_deck
from sdec_cli.errors import DeckError, Problem, SdecError, UsageError
from sdec_cli.estimate import check_fits
from sdec_cli.commands.executors import check_workers, make_executor

MAX_SAMPLES = 10_000  # packings of one calibration (each one run per stage and round)
MAX_ROUNDS = 1_000  # --iterations and --passes
TARGETS_MISSED = 3  # the exit code of a calibration that ended without reaching its targets


class TargetsMissed(SdecError):
    """The calibration ran to its end and wrote its results, but did not reach every target it
    identifies (exit 3: the calibrated deck is not to be trusted as is; the checked peak strain
    alone is not such a miss)."""

    exit_code = TARGETS_MISSED


def _bounds(samples: int, iterations: int, passes: int, subset: int) -> None:
    """Sizes refused before anything is allocated (a list of seeds, the rounds)."""
    for name, value, limit in (("--samples", samples, MAX_SAMPLES),
                               ("--iterations", iterations, MAX_ROUNDS),
                               ("--passes", passes, MAX_ROUNDS),
                               ("--subset", subset, MAX_SAMPLES)):
        if value > limit:
            raise UsageError(f"{name} {value}: expected at most {limit}")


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
    if t.fracture_energy_measure not in (None,) + ENERGY_MEASURES:
        raise UsageError(f"calibration target fracture_energy_measure must be one of "
                         f"{', '.join(ENERGY_MEASURES)}, got {t.fracture_energy_measure!r}")
    t = t.resolved(deck)
    for name in ("young_modulus", "compressive_strength", "tensile_strength",
                 "fracture_energy", "elastic_tolerance", "strength_tolerance",
                 "fracture_energy_tolerance", "peak_strain_over_elastic"):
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
    if m.softening_law == "bilinear":
        raise DeckError(Problem("material.softening_law", '"bilinear": calibrate identifies '
                                'G_l (or beta) of the "paper" and "fracture_energy" softening '
                                "only; set the bilinear law's link_fracture_energy by hand "
                                "(docs/fracture.md)", deck_path))
    if deck.specimen.packing_file:
        raise DeckError(Problem("specimen.packing_file", "calibrate makes its own packings "
                                "from the seeds run.seed + k; remove packing_file", deck_path))


def calibrate_job(deck_path: str, samples: int = 20, workers: int | None = None,
                  scheduler: str | None = None, outdir: str | None = None,
                  overrides: list[str] | tuple = (), force: bool = False, quiet: bool = False,
                  *, targets: Targets | dict | None = None, iterations: int = 8,
                  passes: int = 2, elastic_only: bool = False,
                  elastic_strain: float = ELASTIC_STRAIN, subset: int = SUBSET,
                  missed_is_error: bool = False) -> Path:
    """``sdec calibrate``: validate, prepare the folder, run the calibration, write it.

    ``targets``: :class:`Targets` or a dict of its fields (defaults: the deck's E and nu within
    3 %, sigma_c 50 MPa and sigma_t 5 MPa within 5 %, 60 J/m2 of crack fracture energy within
    30 % with ``softening_law = "fracture_energy"`` or of total G_f within 20 % with the paper's
    law, every tension sample followed to 5 % of its peak; the peak strain at most 1.3 sigma_t/E,
    checked).  ``iterations``: strength rounds on the first ``subset`` samples at most;
    ``passes``: strength rounds on all samples at most.  ``elastic_only``: stop after the energy
    criterion and xi/e (tests, quick looks).  ``missed_is_error`` (the command): raise
    :class:`TargetsMissed` (exit 3) after writing everything when an identified target (not
    the checked peak strain) was not reached.
    Returns the output folder.
    """
    from sdec_cli.io.folders import fresh_folder, record
    from sdec_cli.io.runlog import RunLog

    if samples < 1 or iterations < 1 or passes < 1 or subset < 1:
        raise UsageError("samples, iterations, passes and subset must be >= 1")
    _bounds(samples, iterations, passes, subset)
    check_workers(workers)
    if not (0 < elastic_strain < 0.01):
        raise UsageError(f"elastic_strain must be in (0, 0.01), got {elastic_strain!r}")
    deck = load_deck(deck_path, list(overrides))
    _check_deck(deck, deck_path)
    check_fits(deck)  # one sample at a time per worker: what cannot fit is refused now
    t = _targets(targets, deck)
    out = Path(outdir or Path("runs") / f"{Path(deck_path).stem}-calibration")
    if out.exists():
        if not out.is_dir():
            raise UsageError(f"{out} exists and is not a folder")
        if not force:
            raise UsageError(f"output folder {out} exists; use --force to replace it")
    seeds = [deck.run.seed + k for k in range(samples)]
    log = RunLog(None, quiet)
    executor = SampleRunner(make_executor(workers, scheduler, samples, log, "samples"))
    try:
        fresh_folder(out, "calibration", deck_path, say=log, replace=force)
        log.attach(out / "calibration.log")
        log(f"sdec {__version__} calibrate {deck_path} -> {out}: {samples} samples (seeds "
            f"{seeds[0]}..{seeds[-1]}), {executor.description}")
        crack = deck.material.softening_law == "fracture_energy"
        log(f"targets: E {t.young_modulus / 1e9:g} GPa and nu {t.poisson_ratio:g} within "
            f"{100 * t.elastic_tolerance:g} %" + ("" if elastic_only else
            f"; sigma_c {t.compressive_strength / 1e6:g} MPa and sigma_t "
            f"{t.tensile_strength / 1e6:g} MPa within {100 * t.strength_tolerance:g} %; "
            + ("crack fracture energy" if crack else "G_f")
            + f" {t.fracture_energy:g} J/m2 within {100 * t.fracture_energy_tolerance:g} %"
            + (" with every tension sample followed to 5 % of its peak"
               if t.require_post_peak else "")
            + f"; peak strain at most {t.peak_strain_over_elastic:g} sigma_t/E (checked)"))
        cal = Calibration(deck, deck_path, seeds, t, executor, log, iterations, passes,
                          elastic_only, elastic_strain, subset)
        try:
            cal.run()
        except SdecError as exc:
            write_outputs(cal, out, "stopped", str(exc), executor.description)
            log.file_only(f"error: {exc}")  # the CLI prints it
            raise
        except KeyboardInterrupt:  # SIGINT or SIGTERM (sdec_cli.io.runlog.stop_on_signals)
            from sdec_cli.io.runlog import last_signal

            error = SdecError(f"calibration stopped by {last_signal() or 'SIGINT'}; the runs "
                              f"made so far are in {out / 'calibration.toml'} (status stopped)")
            write_outputs(cal, out, "stopped", str(error), executor.description)
            log.file_only(f"error: {error}")
            raise error from None
        res = cal.results()
        missed = [k for k, v in res.items() if not v["reached"]]
        notes = list(cal.stage_notes)
        if missed:
            notes.insert(0, f"not reached ({iterations} rounds on {cal.subset} samples and "
                         f"{passes} on all at most): {', '.join(missed)}")
        status = "all targets reached" if not missed else "targets NOT all reached"
        if missed == ["peak_strain_over_elastic"]:
            status = ("identified targets reached; the checked peak strain NOT reached")
        if elastic_only:
            status = ("elastic targets reached" if not missed else
                      "elastic targets NOT reached") + " (elastic phase only)"
            notes = [n for n in notes if not n.startswith("elastic phase only")] + [
                "T, c and the softening are the deck's, not identified"]
        rec, rows = write_outputs(cal, out, status, "; ".join(notes), executor.description)
        text = report_text(rec, rows)
        log.file.write(text + "\n")
        log.file.flush()
        log.clear_bar()
        print(text, flush=True)
        print(f"wrote {out}/calibration.toml, samples.csv, calibrated.toml, calibration.log",
              flush=True)
        # the peak strain is checked, not identified (no parameter moves it alone): told in
        # the status, not an exit code
        identified = [k for k in missed if k != "peak_strain_over_elastic"]
        if identified and missed_is_error:
            error = TargetsMissed(f"{status}: {', '.join(identified)} (exit {TARGETS_MISSED}; "
                                  f"the results are in {out}, see docs/calibration.md)")
            log.file_only(f"error: {error}")
            raise error
    finally:
        executor.close()
        log.close()
        record(out, "calibration")  # what it wrote, for a later --force
    return out

