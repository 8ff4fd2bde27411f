"""Loading programmes: what is done to the specimen, what is recorded, when to stop.

A programme sets the platen kinematics of a :class:`~sdec_cli.simulation.Simulation` in its
constructor ``Programme(deck, sim, spec)`` and provides

* ``columns``: the history.csv column names (units in the names);
* ``observe() -> dict``: one history row of the current state;
* ``update(row) -> str``: track the run, return a stop reason or ``""``;
* ``progress(row) -> float`` (0..1) and ``status(row) -> str``: the progress bar;
* ``summary(rows) -> dict``: the ``[result]`` table of summary.toml.

Programmes are listed in :mod:`sdec_cli.programmes.registry` (one entry each).  A programme
module may also provide ``validate_inputs(deck)`` (checks of its input files that
the schema cannot make, raising ``DeckError``); :func:`validate_inputs` here dispatches to it and
is meant to be called before the run folder is created.  It may also provide
``prepare_packing(deck, packing) -> packing``: the specimen as the test sees it, made from the
deck's (cached, checked) packing before the build, data only (positions, radii, groups; e.g. the
Brazilian disc turned on its side with its own loading strips; the notched beam with its
supports and nose).  The contract: the specimen elements stay first and in their order, then
the bottom platen, then the top platen; the specimen volume (for the masses) stays the deck's;
a programme that removes specimen elements (a notch) leaves the others where they were.
:func:`prepare_packing` dispatches to it.

It drives the specimen only through the boundary-condition API of the Simulation
(``prescribe``, ``set_groups``, ``set_table``, ``state.elements.ext_force``), never through
the kernel.  Optional: ``control_every`` (steps) and ``control()``, a servo called between
kernel calls; ``snapshot_extra()`` arrays for the snapshots; ``get_state()/set_state()`` for
checkpoints; ``result_line(result) -> str``, the run's final result line (else the shared
one of :func:`sdec_cli.runner.result_line`).  A programme module may also provide
``PLOT_COLUMNS`` and ``plot_figures(plt, history, result, run_dir, title, finish)``, figures
of its own for ``sdec plot``.  The step loop lives in :mod:`sdec_cli.runner`.
"""

from __future__ import annotations

import importlib

from sdec_cli.errors import MissingFeatureError
from sdec_cli.programmes.registry import REGISTRY




def _module(name: str):
    entry = REGISTRY[name]
    return importlib.import_module(f"sdec_cli.programmes.{entry.target.split(':')[0]}")


def check_available(name: str, strict: bool = True) -> bool:
    """Whether a programme exists; with ``strict`` a missing one raises (exit 1, nothing run)."""
    if name in REGISTRY:
        return True
    if strict:
        raise MissingFeatureError(
            f"loading.programme = \"{name}\": the {name} programme is not implemented yet; "
            "nothing was run")
    return False


def make_programme(deck, sim, geometry):
    """The programme object for ``deck.loading.programme`` (looked up in the registry)."""
    name = deck.loading.programme
    check_available(name)
    cls = getattr(_module(name), REGISTRY[name].target.split(":")[1])
    return cls(deck, sim, geometry)


def validate_inputs(deck) -> None:
    """Programme-specific checks of a validated deck (input files...), raising DeckError.

    Cheap (no packing, no build): call it right after loading the deck, before anything is
    written.  Dispatches to the programme module's ``validate_inputs(deck)`` if it has one."""
    if deck.loading.programme not in REGISTRY:
        return
    check = getattr(_module(deck.loading.programme), "validate_inputs", None)
    if check is not None:
        check(deck)


def prepare_packing(deck, packing):
    """The packing the programme runs on: the module's ``prepare_packing(deck, packing)`` if it
    has one, else ``packing`` itself (the same object)."""
    if deck.loading.programme not in REGISTRY:
        return packing
    prepare = getattr(_module(deck.loading.programme), "prepare_packing", None)
    return packing if prepare is None else prepare(deck, packing)
