"""The ``sdec`` command line: a thin click group.

Each command parses its arguments and calls one function of :mod:`sdec_cli.commands.jobs` (``run``:
:mod:`sdec_cli.commands.runner`); nothing else
happens here.  :class:`~sdec_cli.errors.SdecError` becomes a one-line (or one-block) message on
stderr and its exit code: 0 ok, 1 run failure, 2 bad deck or usage.
"""

from __future__ import annotations

import gc
import sys

import click

from sdec_cli import __version__
from sdec_cli.errors import SdecError
from sdec_cli.programmes.registry import NAMES as PROGRAMME_NAMES, VARIANTS


class _Named(click.Path):
    """A path the file system can hold (not empty, names and whole path within its limits),
    checked before any work: ``what`` it is, for the message."""

    def __init__(self, what: str, **kw):
        super().__init__(**kw)
        self.what = what

    def convert(self, value, param, ctx):
        from sdec_cli.io.folders import check_name

        try:
            check_name(str(value), self.what)
        except SdecError as exc:
            self.fail(str(exc), param, ctx)
        try:
            return super().convert(value, param, ctx)
        except OSError as exc:  # e.g. the whole path too long
            self.fail(f"{exc.strerror or exc}", param, ctx)


DECK = _Named("file", dir_okay=False, path_type=str)
OUTDIR = _Named("folder", file_okay=False)
SET_HELP = "Override a deck key, e.g. --set material.tensile_strength=6e6 (TOML value)."
WORKERS_HELP = ("Tasks at a time, each in a local Dask worker process; 1: one after the other "
                "in this process (default: one worker per core).")


class _Group(click.Group):
    """Turns sdec's own errors into clean messages and exit codes."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SdecError as exc:
            click.echo(f"sdec: error: {exc}", err=True)
            ctx.exit(exc.exit_code)
        except KeyboardInterrupt as exc:
            name = exc.args[0] if exc.args and str(exc.args[0]).startswith("SIG") else ""
            click.echo(f"sdec: stopped by {name}" if name else "sdec: interrupted", err=True)
            ctx.exit(1)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sdec")
def cli():
    """sdec: discrete element simulation of concrete (Hentz, Daudeville & Donze 2004).

    Exit codes: 0 ok, 1 run failure or stopped by SIGINT/SIGTERM, 2 bad deck or usage,
    3 calibrate: targets not reached.
    """


@cli.command()
@click.argument("deck", type=DECK)
@click.option("-o", "--outdir", type=OUTDIR, default=None,
              help="Run folder (default: runs/<deck name>).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help=SET_HELP)
@click.option("--force", is_flag=True, help="Replace an existing run folder.")
@click.option("--resume", is_flag=True, help="Continue the run in OUTDIR from its state.h5.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar or messages on the terminal.")
def run(deck, outdir, overrides, force, resume, quiet):
    """Build the specimen of DECK and run its loading programme."""
    from sdec_cli.commands import runner

    runner.run_deck(deck, outdir, list(overrides), force=force, resume=resume, quiet=quiet)


@cli.command()
@click.argument("deck", type=DECK)
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help=SET_HELP)
@click.option("--no-build", is_flag=True,
              help="Validate only; do not build the packing and links.")
def check(deck, overrides, no_build):
    """Validate DECK and print the resolved deck and derived quantities."""
    from sdec_cli.commands import jobs

    click.echo(jobs.check_job(deck, list(overrides), build=not no_build))


@cli.command()
@click.argument("programme", type=click.Choice(PROGRAMME_NAMES + tuple(VARIANTS)))
def new(programme):
    """Print a commented template deck for PROGRAMME on stdout (cyclic: compression with
    unloading-reloading cycles)."""
    from sdec_cli.commands import jobs

    click.echo(jobs.new_template(programme))


@cli.command()
@click.argument("deck", type=DECK)
@click.option("-o", "--outdir", type=OUTDIR, default=None,
              help="Output folder (default: runs/<deck name>-packing).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help=SET_HELP)
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
def pack(deck, outdir, overrides, force):
    """Build the packing of DECK: packing.h5, packing.vtu, size histogram, quality report."""
    from sdec_cli.commands import jobs

    click.echo(jobs.pack_job(deck, outdir, list(overrides), force=force))


@cli.command()
@click.argument("deck", type=DECK)
@click.option("--samples", type=click.IntRange(1), default=20, show_default=True,
              help="Number of packings (seeds run.seed, run.seed + 1, ...).")
@click.option("--workers", type=int, default=None, metavar="N", help=WORKERS_HELP)
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="A running Dask scheduler, e.g. tcp://127.0.0.1:8786.")
@click.option("-o", "--outdir", type=OUTDIR, default=None,
              help="Output folder (default: runs/<deck name>-calibration).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help=SET_HELP)
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on the terminal.")
@click.option("--elastic-only", is_flag=True,
              help="Only the elastic phase: E, nu and the energy factor per sample.")
@click.option("--target-young-modulus", type=float, default=None, metavar="PA",
              help="Target E of the elastic runs (default: the deck's material.young_modulus).")
@click.option("--target-poisson-ratio", type=float, default=None,
              help="Target nu (default: the deck's material.poisson_ratio).")
@click.option("--target-compressive-strength", type=float, default=50e6, show_default=True,
              metavar="PA")
@click.option("--target-tensile-strength", type=float, default=5e6, show_default=True,
              metavar="PA")
@click.option("--target-fracture-energy", type=float, default=60.0, show_default=True,
              metavar="J/M2", help="The crack fracture energy with softening_law = "
              '"fracture_energy", else the total G_f.')
@click.option("--iterations", type=click.IntRange(1), default=8, show_default=True,
              help="Strength rounds on the first --subset samples, at most.")
@click.option("--passes", type=click.IntRange(1), default=2, show_default=True,
              help="Strength rounds on all the samples, at most.")
@click.option("--subset", type=click.IntRange(1), default=2, show_default=True,
              help="Samples of the first strength rounds (the first seeds).")
def calibrate(deck, samples, workers, scheduler, outdir, overrides, force, quiet, elastic_only,
              target_young_modulus, target_poisson_ratio, target_compressive_strength,
              target_tensile_strength, target_fracture_energy, iterations, passes, subset):
    """Identify the local parameters of DECK over many packings (energy criterion, eqs. 20-21,
    then T, c and the softening - G_l or beta - jointly for sigma_t, sigma_c and the fracture
    energy: the crack's with softening_law = "fracture_energy", the total with the paper's)."""
    from sdec_cli import calibrate as cal

    targets = dict(young_modulus=target_young_modulus, poisson_ratio=target_poisson_ratio,
                   compressive_strength=target_compressive_strength,
                   tensile_strength=target_tensile_strength,
                   fracture_energy=target_fracture_energy)
    cal.calibrate_job(deck, samples=samples, workers=workers, scheduler=scheduler,
                      outdir=outdir, overrides=list(overrides), force=force, quiet=quiet,
                      targets=targets, iterations=iterations, passes=passes,
                      elastic_only=elastic_only, subset=subset, missed_is_error=True)


@cli.command()
@click.argument("deck", type=DECK)
@click.option("--grid", "grids", multiple=True, metavar="KEY=V1,V2,...",
              help="Values of one deck key (TOML values); several --grid: every combination.")
@click.option("--table", type=_Named("file", dir_okay=False), default=None, metavar="FILE.csv",
              help="A CSV whose header names deck keys, one job a row.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help=SET_HELP + " Applies to every job.")
@click.option("-o", "--outdir", type=OUTDIR, default=None,
              help="Batch folder (default: runs/<deck name>-batch).")
@click.option("--workers", type=int, default=None, metavar="N", help=WORKERS_HELP)
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="A running Dask scheduler, e.g. tcp://127.0.0.1:8786.")
@click.option("-q", "--quiet", is_flag=True, help="Only failures on the terminal.")
def batch(deck, grids, table, overrides, outdir, workers, scheduler, quiet):
    """Run a parameter study of DECK: one run folder per job, results.csv; finished jobs are
    skipped on a rerun (needs sdec[cluster] for Dask; serial without it)."""
    from sdec_cli.commands import batch as bt

    bt.batch_job(deck, list(grids), table, list(overrides), outdir, workers, scheduler, quiet)


@cli.command()
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False))
@click.option("--x", "x", default=None, metavar="KEY",
              help="Batch folder: the override key on the x axis (default: the first).")
@click.option("--y", "y", default=None, metavar="COLUMN",
              help="Batch folder: the results.csv column on the y axis "
                   "(default: result.peak_stress_Pa).")
def plot(run_dir, x, y):
    """Write PNG figures of a run, calibration or batch folder (needs the optional extra
    sdec[plot])."""
    from sdec_cli.commands import jobs

    for path in jobs.plot_job(run_dir, x, y):
        click.echo(path)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    from sdec_cli.io.runlog import stop_on_signals

    try:
        with stop_on_signals():  # SIGINT and SIGTERM: one message and exit 1, within 2 s
            cli.main(args=argv, prog_name="sdec")
    finally:
        # Exit at once: every output is closed by now, and the interpreter's final garbage
        # collections would walk each object left (0.3 s on a quiet machine, 1.3-2.8 s after
        # SIGTERM on a busy one: benchmarks/results.md, "Signals"); frozen, they are skipped.
        gc.freeze()


if __name__ == "__main__":
    main(sys.argv[1:])
