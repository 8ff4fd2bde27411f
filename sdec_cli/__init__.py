"""sdec: a discrete element simulator for concrete after Hentz, Daudeville & Donze (2004)."""

import os as _os

# Numba decides at its import whether loops may call Intel's SVML (CPU-dispatched vector maths,
# whose last bits differ between CPUs); sdec's results must not depend on the CPU
# (docs/architecture.md, "Determinism"), so it is off unless the user says otherwise.
_os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")

__version__ = "0.1.0"
