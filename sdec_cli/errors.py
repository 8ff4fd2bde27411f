"""Errors sdec raises on purpose.  The CLI maps each to a clean message and an exit code.

Imports nothing of sdec: every module may raise these.
"""

from __future__ import annotations

from dataclasses import dataclass


class SdecError(Exception):
    """Base class: a message meant for the user, never a traceback."""

    exit_code = 1


class UsageError(SdecError):
    """The command line or the environment is wrong (exit 2)."""

    exit_code = 2


@dataclass(frozen=True)
class Problem:
    """One problem found in a deck: where, what was given, what is expected."""

    key: str
    message: str
    file: str = ""

    def __str__(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return f"{where}{self.key}: {self.message}" if self.key else f"{where}{self.message}"


class DeckError(SdecError):
    """A deck (or an input file it names) is invalid.  Carries every problem found at once."""

    exit_code = 2

    def __init__(self, problems: list[Problem] | Problem):
        self.problems = [problems] if isinstance(problems, Problem) else list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


class PackingError(DeckError):
    """The specimen asked for cannot be packed (impossible compacity, element too large...)."""


class UnstableError(SdecError):
    """The integration blew up: non-finite values or an energy blow-up."""

    exit_code = 1


class MissingFeatureError(SdecError):
    """A part of sdec the deck needs does not exist yet (exit 1, nothing made up)."""

    exit_code = 1


def g3(value: float) -> str:
    """A number in a message: 3 significant digits."""
    return f"{float(f'{value:.3g}'):g}"
