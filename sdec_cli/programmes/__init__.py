"""Loading programmes: what is done to the specimen, what is recorded, when to stop.

A programme sets the platen kinematics of a :class:`~sdec_cli.simulation.Simulation` in its
constructor ``Programme(deck, sim, spec)`` and provides

* ``columns``: the history.csv column names (units in the names);
* ``observe() -> dict``: one history row of the current state;
* ``update(row) -> str``: track the run, return a stop reason or ``""``;
* ``progress(row) -> float`` (0..1) and ``status(row) -> str``: the progress bar;
* ``summary(rows) -> dict``: the ``[result]`` table of summary.toml.

A programme module may also provide ``validate_inputs(deck)`` (checks of its input files that
the schema cannot make, raising ``DeckError``); :func:`validate_inputs` here dispatches to it and
is meant to be called before the run folder is created.

The step loop lives in :mod:`sdec_cli.runner`; snapshots add ``programme.snapshot_extra()`` arrays
if the programme has that method.
"""

from __future__ import annotations

from sdec_cli.errors import MissingFeatureError


AVAILABLE = ("compression", "tension", "hopkinson")


def check_available(name: str, strict: bool = True) -> bool:
    """Whether a programme exists; with ``strict`` a missing one raises (exit 1, nothing run)."""
    if name in AVAILABLE:
        return True
    if strict:
        raise MissingFeatureError(
            f"loading.programme = \"{name}\": the {name} programme is not implemented yet; "
            "nothing was run")
    return False


def make_programme(deck, sim, geometry):
    """The programme object for ``deck.loading.programme``."""
    name = deck.loading.programme
    if name in ("compression", "tension"):
        from sdec_cli.programmes.uniaxial import Uniaxial

        return Uniaxial(deck, sim, geometry)
    if name == "hopkinson":
        from sdec_cli.programmes.hopkinson import Hopkinson

        return Hopkinson(deck, sim, geometry)
    check_available(name)


def validate_inputs(deck) -> None:
    """Programme-specific checks of a validated deck (input files...), raising DeckError.

    Cheap (no packing, no build): call it right after loading the deck, before anything is
    written."""
    if deck.loading.programme == "hopkinson":
        from sdec_cli.programmes.hopkinson import validate_inputs as check

        check(deck)
