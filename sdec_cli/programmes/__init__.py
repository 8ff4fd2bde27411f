"""Loading programmes: what is done to the specimen, what is recorded, when to stop.

The contract every programme follows is :class:`sdec_cli.programmes.base.Programme` (its
docstring); the programmes are listed in :mod:`sdec_cli.programmes.registry` (one entry each).
The functions here look a programme up by its name for the rest of sdec, which never names
one: the class (:func:`programme_class`), the union of the ``[loading]`` keys
(:func:`loading_keys`, the deck's schema), the run object (:func:`make_programme`), the checks
of its input files (:func:`validate_inputs`, before the run folder is made), the specimen it
runs on (:func:`prepare_packing`), the figures only some programmes draw
(:func:`programme_figures`) and the programme of a history without summary
(:func:`programme_of_history`).  Importing a programme's class imports no numba.
"""

from __future__ import annotations

import functools
import importlib

from sdec_cli.errors import MissingFeatureError
from sdec_cli.programmes.registry import REGISTRY


def check_available(name: str, strict: bool = True) -> bool:
    """Whether a programme exists; with ``strict`` a missing one raises (exit 1, nothing run)."""
    if name in REGISTRY:
        return True
    if strict:
        raise MissingFeatureError(
            f"loading.programme = \"{name}\": the {name} programme is not implemented yet; "
            "nothing was run")
    return False


def programme_class(name, strict: bool = True):
    """The class of a programme (``Entry.target``); for an unknown name None, or with
    ``strict`` a MissingFeatureError."""
    if not isinstance(name, str) or name not in REGISTRY:
        if strict:
            check_available(str(name))  # raises
        return None
    module, cls = REGISTRY[name].target.split(":")
    return getattr(importlib.import_module(f"sdec_cli.programmes.{module}"), cls)


def programme_classes() -> list:
    """Every programme's class, in the registry's order."""
    return [programme_class(name) for name in REGISTRY]


@functools.cache
def loading_keys() -> dict:
    """Every programme's ``[loading]`` keys, name -> Key: the programmes' keys in the
    registry's order, a key shared by several programmes once (its first place).  A name
    declared twice with two declarations is a programming error."""
    out: dict = {}
    for cls in programme_classes():
        for name, key in cls.keys.items():
            if out.setdefault(name, key) is not key:
                raise TypeError(f"[loading] key {name} is declared twice ({cls.__name__}): "
                                "a shared key must be one declaration")
    return out


def programme_figures() -> dict:
    """The figures of the programmes' own (name -> history columns it reads)."""
    out: dict = {}
    for cls in programme_classes():
        out.update(cls.figure_columns)
    return out


def programme_of_history(history: dict):
    """The class of the first programme that recognises a history.csv (read as columns), or
    None."""
    return next((cls for cls in programme_classes() if cls.from_history(history)), None)


def make_programme(deck, sim, geometry):
    """The programme object for ``deck.loading.programme`` (looked up in the registry)."""
    return programme_class(deck.loading.programme)(deck, sim, geometry)


def validate_inputs(deck) -> None:
    """Programme-specific checks of a validated deck (input files...), raising DeckError.

    Cheap (no packing, no build): call it right after loading the deck, before anything is
    written."""
    cls = programme_class(deck.loading.programme, strict=False)
    if cls is not None:
        cls.validate_inputs(deck)


def prepare_packing(deck, packing):
    """The packing the programme runs on (``Programme.prepare_packing``; the same object when
    the programme takes the deck's packing as it is)."""
    cls = programme_class(deck.loading.programme, strict=False)
    return packing if cls is None else cls.prepare_packing(deck, packing)
