"""The size of a run told from its deck alone, before any packing is built: elements, links,
memory, steps and stepping time; a deck that cannot fit in the machine's memory is refused.

Rough by design (within a factor of about 2): links per element about 6 at the paper's gamma
1.4, growing like gamma^3 (the linked volume); about 850 B of state per element with its ~6
links, the links dominating; the time step from the smallest element; the time from an
assumed 30 M link-updates/s on one thread (benchmarks/results.md measures the real speed).
Imports no numba kernel and builds nothing.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from sdec_cli import portable
from sdec_cli.errors import DeckError, Problem
from sdec_cli.programmes import programme_class

LINKS_PER_ELEMENT = 6.0     # at gamma = GAMMA_REF (measured: 5.5-5.9 in the example decks)
GAMMA_REF = 1.4
BYTES_PER_ELEMENT = 250.0   # positions, velocities, forces, masses, groups... without links
BYTES_PER_LINK = 100.0      # a link with its history variables and a contact slot
DT_FACTOR = 1.4             # dt_crit ~ DT_FACTOR r_small sqrt(rho / E) (measured 1.5-1.7)
LINK_UPDATES_PER_S = 30e6   # assumed speed of one thread
SNAPSHOT_BYTES_PER_ELEMENT = 600.0  # one VTU snapshot with its crack files (measured 250-620 B)
SNAPSHOT_BYTES_PER_LINK = 60.0      # with output.snapshot_links
HISTORY_BYTES_PER_ROW = 1200.0      # ~40 columns of full-precision numbers
MIB = 1 << 20


@dataclass(frozen=True)
class Estimate:
    elements: int           # specimen and platens
    links: int
    memory_bytes: float
    timestep_s: float
    steps: int
    wall_s: float
    output_bytes: float = 0.0  # snapshots and history on disk

    def verdict(self) -> str:
        return (f"deck OK: {self.elements} elements, ~{self.links} links, ~{self.steps} steps, "
                f"~{_mib(self.memory_bytes)} MiB, ~{self.wall_s:.0f} s (at an assumed "
                f"{LINK_UPDATES_PER_S / 1e6:.0f} M link-updates/s on one thread), "
                f"~{_mib(self.output_bytes)} MiB of output")


def _mib(nbytes: float) -> str:
    mib = nbytes / MIB
    return f"{mib:.0f}" if mib >= 10 else f"{mib:.1f}"


def estimate(deck) -> Estimate:
    """The estimate of a validated deck (no packing read or built)."""
    from sdec_cli.specimen.geometry import (mean_element_volume, specimen_section,
                                            specimen_volume)

    s, m, ld = deck.specimen, deck.material, deck.loading
    volume = specimen_volume(s)
    n_spec = s.elements or max(1, round(s.compacity * volume / mean_element_volume(
        s.size_law, s.radius_min, s.radius_max)))
    # the growth scales the drawn radii to the compacity; the platens are one hexagonal
    # layer each of the mean radius
    scale = portable.cbrt_(s.compacity * volume / (n_spec * mean_element_volume(
        s.size_law, s.radius_min, s.radius_max)))
    r_mean = portable.cbrt_(s.compacity * volume / (n_spec * 4.0 / 3.0 * math.pi))
    n_platen = 2 * math.ceil(specimen_section(s) / (2.0 * math.sqrt(3.0) * r_mean * r_mean))
    n = int(n_spec + n_platen)
    per_element = LINKS_PER_ELEMENT * portable.pow_(m.interaction_range / GAMMA_REF, 3.0)
    links = int(round(n * per_element))
    memory = n * (BYTES_PER_ELEMENT + BYTES_PER_LINK * per_element)
    dt = deck.run.timestep or (deck.run.timestep_safety * DT_FACTOR * s.radius_min * scale
                               * math.sqrt(m.density * deck.run.mass_scaling / m.young_modulus))
    physical = programme_class(ld.programme).physical_duration(deck)
    steps = int(min(deck.run.max_steps, math.ceil(physical / dt)))
    return Estimate(n, links, memory, dt, steps, steps * links / LINK_UPDATES_PER_S,
                    output_bytes(deck.output, n, links, steps))


def output_bytes(o, elements: int, links: int, steps: int) -> float:
    """Bytes the run writes: snapshots (the first, every ``snapshot_every``, the last) and the
    history (checkpoints are one state, about the memory)."""
    snaps = 2 + (steps // o.snapshot_every if o.snapshot_every > 0 else 0)
    per = elements * SNAPSHOT_BYTES_PER_ELEMENT + (links * SNAPSHOT_BYTES_PER_LINK
                                                   if o.snapshot_links else 0.0)
    if o.axial_cut > 0:
        per *= 1.2
    return snaps * per + (steps // o.history_every + 2) * HISTORY_BYTES_PER_ROW


def check_disk(est: Estimate, out) -> None:
    """A DeckError when the run's output cannot fit on the disk of ``out`` (or the nearest
    existing folder above it)."""
    import shutil
    from pathlib import Path

    p = Path(out).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        free = float(shutil.disk_usage(p).free)
    except OSError:
        return
    need = est.output_bytes + est.memory_bytes  # the outputs and a checkpoint
    if need > free:
        raise DeckError(Problem("output.snapshot_every", f"the run would write ~{_mib(need)} MiB "
                                f"(snapshots, history, a checkpoint) in {out}, more than the "
                                f"{free / MIB:.0f} MiB free there; expected a larger "
                                "output.snapshot_every or output.history_every, or another -o"))


def available_memory() -> float | None:
    """Bytes of memory available to a new process: MemAvailable of /proc/meminfo, else the
    free physical pages; None when neither can be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_fits(deck) -> Estimate:
    """The estimate, or a DeckError when the run cannot fit in the available memory."""
    est = estimate(deck)
    free = available_memory()
    if free is not None and est.memory_bytes > free:
        s, m = deck.specimen, deck.material
        given = (f"specimen.elements = {s.elements}" if s.elements else
                 "specimen.elements = 0 (derived from the radii and the compacity)")
        raise DeckError(Problem("specimen.elements", f"{given} with material.interaction_range "
                                f"= {m.interaction_range:g}: ~{est.elements} elements and "
                                f"~{est.links} links need ~{_mib(est.memory_bytes)} MiB, "
                                f"more than the {free / MIB:.0f} MiB available on this machine; "
                                "expected fewer elements (larger radii) or a smaller "
                                "interaction range"))
    return est
