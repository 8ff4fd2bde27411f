"""Loading programmes: what is done to the specimen, what is recorded, when to stop.

A programme sets the platen kinematics of a :class:`~sdec_cli.simulation.Simulation`, turns its
state into one history row (:meth:`observe`), decides when to stop (:meth:`update`) and
condenses the history into the summary (:meth:`summary`).  The step loop lives in
:mod:`sdec_cli.jobs`.
"""

from __future__ import annotations

from sdec_cli.errors import MissingFeatureError


AVAILABLE = ("compression", "tension")


def check_available(name: str, strict: bool = True) -> bool:
    """Whether a programme exists; with ``strict`` a missing one raises (exit 1, nothing run)."""
    if name in AVAILABLE:
        return True
    if strict:
        raise MissingFeatureError(
            f"loading.programme = \"{name}\": the {name} programme is not implemented yet "
            "(issue: split Hopkinson pressure bar); nothing was run")
    return False


def make_programme(deck, sim, geometry):
    """The programme object for ``deck.loading.programme``."""
    name = deck.loading.programme
    if name in ("compression", "tension"):
        from sdec_cli.programmes.uniaxial import Uniaxial

        return Uniaxial(deck, sim, geometry)
    check_available(name)
