"""``sdec calibrate``: identify the local parameters over many packings (docs/model.md).

N samples, the packings of the seeds ``run.seed + k``, are run with the paper's energy
criterion (eqs. 20-21) and then a few secant rounds per parameter until the sample means reach
the macroscopic targets: xi and e for E and nu, then T, c and the softening (the link fracture
energy G_l, or the paper's beta) jointly for sigma_t, sigma_c and the fracture energy.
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

The submodules, each with one concern (imports go down this list, never up):

- :mod:`~sdec_cli.calibrate.samples` - one sample: :func:`run_sample` (a run in memory through
  :func:`sdec_cli.commands.runner.simulate`) and :func:`affine_sample` (build only), pure functions of
  (deck dict, seed); the by-name trampoline the executors submit, and :class:`SampleRunner`,
  the samples on an executor of :mod:`sdec_cli.commands.executors` (serial, Dask LocalCluster or an
  existing scheduler, as for ``sdec batch``) with one retry of a failed sample.
- :mod:`~sdec_cli.calibrate.procedure` - the identification: :class:`Targets`, the formulas
  (eqs. 20-21, set statistics, secant steps) and :class:`Calibration` (the stages, the rounds,
  the checks of the targets).
- :mod:`~sdec_cli.calibrate.report` - calibration.toml, samples.csv, calibrated.toml, the
  printed report and the figures.
- :mod:`~sdec_cli.calibrate.job` - :func:`calibrate_job`, the command: checks, folder, log,
  executor, procedure, reports.

This package imports :mod:`sdec_cli.commands.runner`, :mod:`~sdec_cli.specimen.assembly`, :mod:`~sdec_cli.io.runlog`,
:mod:`~sdec_cli.deck`, :mod:`~sdec_cli.io.writers`, :mod:`~sdec_cli.programmes` and the build
helpers of :mod:`~sdec_cli.specimen`, :mod:`~sdec_cli.commands.executors` and :mod:`~sdec_cli.specimen.links`, never :mod:`sdec_cli.commands.jobs` or
:mod:`sdec_cli.cli` (which import it).
"""

from sdec_cli.calibrate.job import calibrate_job
from sdec_cli.calibrate.procedure import (ELASTIC_STRAIN, Calibration, Params, Targets,
                                          affine_modulus_shape, broyden_update, energy_factor,
                                          energy_ratio, newton_step, secant_linear, secant_log,
                                          set_statistics)
from sdec_cli.calibrate.report import (SAMPLE_COLUMNS, calibrated_deck, calibration_record,
                                       plot_calibration, report_text, sample_rows)
from sdec_cli.calibrate.samples import ELASTIC_STRENGTH, affine_sample, run_sample

__all__ = [
    "ELASTIC_STRAIN", "ELASTIC_STRENGTH", "SAMPLE_COLUMNS", "Calibration", "Params", "Targets",
    "affine_modulus_shape", "affine_sample", "broyden_update", "calibrate_job",
    "calibrated_deck", "newton_step",
    "calibration_record", "energy_factor", "energy_ratio", "plot_calibration", "report_text",
    "run_sample", "sample_rows", "secant_linear", "secant_log", "set_statistics",
]
