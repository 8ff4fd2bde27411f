"""The step loop: one :class:`Run`, whose step is a list of operations, each a ``(trigger,
action)`` pair (as HOOMD-blue's operations with their triggers, or YADE's engine list).

``Run.run()``, in pseudocode (the model is LAMMPS' ``Verlet::run`` and HOOMD's
``Simulation.run``)::

    ops = [servo, history, step limit, *outputs, checkpoint, signal]    # in firing order
    if the run is new: the ops marked first     # the first history row and snapshot
    while there is no stop reason:
        n = min(op.trigger.steps_to_next(step) for op in ops), at most about half a second of
            stepping (so that signals act soon)
        run.threads = 0: the governor sets this call's thread count (sdec_cli.governor)
        sim.advance(n)                          # the kernel: n steps, no Python in between
        for op in ops: if op.trigger.fires(step): op.action()
            servo       programme.control()     # boundary conditions for the next steps
            history     row = programme.observe(); energy check; history.csv;
                        reason = programme.update(row); progress bar (and at the step limit)
            step limit  reason = "step limit"
            outputs     each writer of OUTPUTS: snapshots VTU (+ axial cut), cracks VTP
            checkpoint  state.h5 (every n steps, every m minutes, or on SIGINT/SIGTERM)
            signal      stop with exit 1, the checkpoint just written
    the ops marked last, unless they fired at this step    # the final snapshot
    final checkpoint marked finished

Only the triggers decide when something happens, and only the kernel steps: the result does
not depend on how the run is cut into calls, on outputs or on resuming.  A new output is one
:class:`Output` class in ``OUTPUTS`` (its trigger from its deck key, its files opened or
resumed, its write) and its deck key; the loop does not change.
Imports no numba.
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Protocol

import numpy as np

from sdec_cli.errors import SdecError, UnstableError
from sdec_cli.governor import Governor
from sdec_cli.io.runlog import RunLog, Signals, prov_text

# longest stretch of stepping between two returns to Python, in wall seconds: SIGINT/SIGTERM
# are honoured between kernel calls.  A call is planned from the speed of the one before, and on
# a busy machine the speed halves from one call to the next (a 1 s plan ran 1.9 s), so 0.5 s
# keeps the signal's whole delay, checkpoint and exit included, under 2 s
# (benchmarks/bench_signals.py); a return to Python costs microseconds.
MAX_CALL_SECONDS = 0.5
# the first call, before the speed is known: one step (100 steps of a million elements take 20 s)
FIRST_CALL_STEPS = 1


def call_steps(limit: float, per_step: float, probing=None) -> int:
    """Steps of the next kernel call, at most ``limit`` (the next trigger): the first call
    probes the speed (``per_step``, wall seconds per step, 0 while unknown); later ones last
    about MAX_CALL_SECONDS, a governor's probe (``probing``: the Governor) its probe length."""
    n = min(limit, max(1, int(MAX_CALL_SECONDS / per_step)) if per_step > 0
            else FIRST_CALL_STEPS)
    if probing is not None and per_step > 0:
        n = min(n, probing.probe_steps(per_step))
    return max(1, int(n))


def next_per_step(seconds: float, steps: int, per_step: float) -> float:
    """The speed to plan the next call with: a slower call counts at once, a faster one (a
    lucky slice of a busy machine) only halfway per call."""
    return max(seconds / steps, 0.5 * per_step)


# ---- triggers: when an operation fires -------------------------------------------------------
class Trigger(Protocol):
    """``fires(step)``: whether to act after the kernel has reached ``step``;
    ``steps_to_next(step)``: how far a kernel call may go from ``step`` before it could fire
    (``math.inf`` for a trigger that steps do not drive: a clock, a signal)."""

    def steps_to_next(self, step: int) -> float: ...

    def fires(self, step: int) -> bool: ...


@dataclass(frozen=True)
class Every:
    """Fires at every multiple of ``n`` steps (never when n = 0)."""

    n: int

    def steps_to_next(self, step: int) -> float:
        return self.n - step % self.n if self.n else math.inf

    def fires(self, step: int) -> bool:
        return bool(self.n) and step % self.n == 0


@dataclass(frozen=True)
class AtStep:
    """Fires at step ``n`` and after it (the step limit)."""

    n: int

    def steps_to_next(self, step: int) -> float:
        return self.n - step

    def fires(self, step: int) -> bool:
        return step >= self.n


class AnyOf:
    """Fires when any of its triggers does."""

    def __init__(self, *triggers: Trigger):
        self.triggers = triggers

    def steps_to_next(self, step: int) -> float:
        return min([t.steps_to_next(step) for t in self.triggers])

    def fires(self, step: int) -> bool:
        for t in self.triggers:
            if t.fires(step):
                return True
        return False


class Minutes:
    """Fires once ``minutes`` of wall time have passed since :meth:`restart` (never for 0)."""

    def __init__(self, minutes: float):
        self.seconds = 60 * minutes
        self.restart()

    def restart(self) -> None:
        self.since = time.monotonic()

    def steps_to_next(self, step: int) -> float:
        return math.inf

    def fires(self, step: int) -> bool:
        return bool(self.seconds) and time.monotonic() - self.since > self.seconds


@dataclass(frozen=True)
class When:
    """Fires whenever ``condition()`` holds (a signal received)."""

    condition: Callable[[], bool]

    def steps_to_next(self, step: int) -> float:
        return math.inf

    def fires(self, step: int) -> bool:
        return bool(self.condition())


@dataclass(frozen=True)
class Operation:
    """One entry of the step: ``action()`` after every kernel call that ends at a step where
    ``trigger`` fires; ``first``: also before the first step of a new run; ``last``: also
    after the last step, unless it fired there; ``output``: its wall time is output time (the
    performance line's share)."""

    name: str
    trigger: Trigger
    action: Callable[[], object]
    first: bool = False
    last: bool = False
    output: bool = True


# ---- outputs: the writers of the run folder that the deck switches on -------------------------
class Output:
    """A writer of the step loop.  ``open(run)`` makes it from the deck (None: not wanted);
    its ``__init__`` sets ``trigger`` from its deck key and opens its files, or on a resume
    (``run.resume_step``: the checkpoint's step) reopens them, dropping what came after that
    step; ``write(run)`` writes at a firing; ``close()`` at the end.  An in-memory run
    (``run.out`` None) writes no file.  ``first`` / ``last``: also before the first step of a
    new run / after the last step (see :class:`Operation`)."""

    first = True
    last = True
    trigger: Trigger = Every(0)

    @classmethod
    def open(cls, run: Run) -> Output | None:
        return cls(run)

    def __init__(self, run: Run):
        raise NotImplementedError

    def write(self, run: Run) -> None:
        raise NotImplementedError

    def close(self) -> None:
        pass


class Snapshots(Output):
    """``output.snapshot_every``: ``snapshots/snap_<step>.vtu`` + ``snapshots.pvd``, every
    element (and link: ``output.snapshot_links``) with its fields; ``output.axial_cut`` > 0:
    ``cut_<step>.vtu`` + ``cut.pvd``, the elements within that distance of the y = 0 plane.
    In memory it writes nothing but keeps its trigger, so that the kernel calls are cut as they
    always were."""

    def __init__(self, run: Run):
        from sdec_cli.io.writers import SnapshotWriter

        o = run.deck.output
        self.trigger = Every(o.snapshot_every)
        prefixes = ["snap"] + (["cut"] if o.axial_cut > 0 else [])
        self.writers = [SnapshotWriter(run.out, prefix, resume_step=run.resume_step,
                                       provenance=run.provenance)
                        for prefix in (prefixes if run.out is not None else [])]

    def write(self, run: Run) -> None:
        from sdec_cli.observables import damage, element_strain, element_stress

        if not self.writers:
            return
        sim, deck = run.sim, run.deck
        st = sim.state
        e = st.elements
        data = {"radius": e.radius, "group": e.group.astype(np.int32),
                "element_id": np.arange(e.n, dtype=np.int32),
                "displacement": e.pos - e.pos0, "velocity": e.vel, "damage": damage(st),
                "stress": element_stress(st, sim.phi_g), "strain": element_strain(st)}
        if hasattr(run.programme, "snapshot_extra"):
            data.update(run.programme.snapshot_extra())
        lk = st.links
        links = link_data = None
        if deck.output.snapshot_links:
            links = np.column_stack([lk.i, lk.j])
            link_data = {"link_state": lk.state.astype(np.int32), "normal_force": lk.fn}
        self.writers[0].write(st.clock.step, st.clock.time, e.pos, data, links, link_data)
        if len(self.writers) > 1:
            keep = np.flatnonzero(np.abs(e.pos0[:, 1]) <= deck.output.axial_cut)
            self.writers[1].write(st.clock.step, st.clock.time, e.pos[keep],
                                  {k: v[keep] for k, v in data.items()})


class Cracks(Output):
    """``output.cracks``: with every snapshot, ``snapshots/cracks_<step>.vtp`` (every crack so
    far, and its ``.vtu`` twin) and ``cracks.pvd`` (sdec_cli.io.cracks)."""

    @classmethod
    def open(cls, run: Run) -> Output | None:
        return cls(run) if run.out is not None and run.deck.output.cracks else None

    def __init__(self, run: Run):
        from sdec_cli.io.cracks import CrackWriter

        self.trigger = Every(run.deck.output.snapshot_every)
        self.writer = CrackWriter(run.out, resume_step=run.resume_step,
                                  provenance=run.provenance)

    def write(self, run: Run) -> None:
        self.writer.write(run.sim, run.programme)


# the outputs, in the order they fire (after the history row, before the checkpoint)
OUTPUTS: tuple[type[Output], ...] = (Snapshots, Cracks)


def check_energy(row: dict, sim) -> None:
    """Energy created from nothing means the integration diverges (it is not physics)."""
    work = max(row.get("external_work_J", 0.0), 0.0)
    held = row.get("kinetic_J", 0.0) + row.get("elastic_J", 0.0)
    if held > 2.0 * work + 1e-9 and held > 10.0 * (work + 1e-12):
        e = sim.state.elements
        spec = np.flatnonzero(e.group == 0)
        worst = int(spec[np.argmax(np.sum(e.vel[spec] * e.vel[spec], axis=1))])
        raise UnstableError(
            f"energy blow-up at step {sim.step}, time {sim.time:.6g} s: kinetic + elastic "
            f"{held:.3g} J against {work:.3g} J of external work; fastest element {worst}; "
            f"{sim.likely_cause()}; "
            "the last good state.h5 is kept")


def _nothing() -> None:
    pass


class _NoHistory:
    """Stands in for the history file of an in-memory run."""

    def write(self, values):
        pass

    def close(self):
        pass


class Run:
    """One run of a programme on a built simulation, into ``out`` (or in memory if None).

    ``counters``: ``history_rows`` and ``wall`` (stepping seconds) carried over a resume; the
    loop adds ``outside_kernel_fraction``.  ``checkpoint(path, sim, deck, programme, rows,
    wall, finished="")`` writes state.h5 (given by the runner, which owns its format).
    ``operations``: the step's ``(trigger, action)`` list, in firing order.
    """

    def __init__(self, deck, sim, programme, out: Path | None, log: RunLog, counters: dict,
                 resume: bool, deck_path: str = "", checkpoint=None):
        self.deck, self.sim, self.programme = deck, sim, programme
        self.out, self.log, self.counters = out, log, counters
        self.resume, self.deck_path = resume, deck_path
        self.resume_step = sim.step if resume else None
        self.provenance = prov_text(deck) if out is not None else ""
        self.write_checkpoint = checkpoint
        o, r = deck.output, deck.run
        self.cols = list(programme.columns)
        self.max_steps = r.max_steps
        self.rows: list[dict] = []
        self.reason = ""
        self.wall = counters["wall"]
        self.output_wall = 0.0  # records, snapshots, checkpoints (this session)
        self.signals: Signals | None = None  # while the loop runs
        # run.threads = 0 on several cores: the count of each call measured, not assumed
        self.governor = (Governor(sim.threads, sim.set_threads, lambda: sim.alone_steps)
                         if r.threads == 0 and sim.threads > 1 else None)
        self.outputs = self._open_outputs()
        self.clock = Minutes(r.checkpoint_minutes)
        servo = int(getattr(programme, "control_every", 0) or 0)
        self.operations = [
            Operation("servo", Every(servo), programme.control if servo else _nothing,
                      output=False),
            Operation("history", AnyOf(Every(o.history_every), AtStep(self.max_steps)),
                      self.record, first=True),
            Operation("step limit", AtStep(self.max_steps), self._step_limit, output=False),
            *(Operation(type(w).__name__.lower(), w.trigger, partial(w.write, self),
                        first=w.first, last=w.last) for w in self.outputs),
            Operation("checkpoint", AnyOf(Every(r.checkpoint_every if out is not None else 0),
                                          self.clock, When(self._signalled)),
                      self._checkpoint_due),
            Operation("signal", When(lambda: self._signalled() and not self.reason),
                      lambda: self._stop_by_signal(self.signals.received), output=False),
        ]

    # ---- outputs ----------------------------------------------------------------------------
    def _open_outputs(self) -> list[Output]:
        """The history file (on a resume, its rows up to the checkpoint, read back), then
        every output of OUTPUTS that the deck wants."""
        try:
            self._open_history()
            return [w for w in (cls.open(self) for cls in OUTPUTS) if w is not None]
        except (ValueError, KeyError, IndexError, ET.ParseError) as exc:
            raise SdecError(f"--resume: the outputs in {self.out} are damaged ({exc}); start "
                            "again with --force") from None

    def _open_history(self) -> None:
        from sdec_cli.io.writers import HistoryWriter, read_history

        self.hist = _NoHistory()
        if self.out is None:
            return
        path = self.out / "history.csv"
        if not self.resume:
            self.hist = HistoryWriter(path, self.cols)
            return
        n = self.counters["history_rows"]
        self.hist = HistoryWriter(path, self.cols, resume_rows=n)
        old = read_history(path)
        self.rows = [{c: old[c][k] for c in self.cols} for k in range(n)]

    def record(self) -> None:
        """One history row: observe, check, write, let the programme decide."""
        sim, programme = self.sim, self.programme
        row = programme.observe()
        if self.rows:  # the first row has no work done yet
            check_energy(row, sim)
        self.hist.write([row[c] for c in self.cols])
        self.rows.append(row)
        self.reason = programme.update(row) if len(self.rows) > 1 else ""
        frac = programme.progress(row)
        eta = self.wall / frac * (1 - frac) if frac > 0 else float("nan")
        self.log.bar(f"step {sim.step}  {programme.status(row)}  ETA <= {eta:.0f} s")

    def checkpoint(self, finished: str = "") -> None:
        if self.out is not None and self.write_checkpoint is not None:
            self.write_checkpoint(self.out / "state.h5", self.sim, self.deck, self.programme,
                                  len(self.rows), self.wall, finished=finished)

    def _checkpoint_due(self) -> None:
        self.checkpoint()
        self.clock.restart()

    def _step_limit(self) -> None:
        if not self.reason:
            self.reason = f"step limit run.max_steps = {self.max_steps} reached"

    def _signalled(self) -> bool:
        return self.signals is not None and bool(self.signals.received)

    # ---- the loop ---------------------------------------------------------------------------
    def _chunk(self, step: int, per_step: float, probe: bool = False) -> int:
        nxt = min([op.trigger.steps_to_next(step) for op in self.operations])
        return call_steps(nxt, per_step, self.governor if probe else None)

    def run(self) -> tuple[list[dict], float, str]:
        """Step to the end; returns (history rows, stepping wall seconds, stop reason)."""
        log = self.log
        self.clock.restart()
        loop_start, wall_start = time.perf_counter(), self.wall
        try:
            self._loop()
        finally:
            self.hist.close()
            for w in self.outputs:
                w.close()
            if self.governor is not None:  # the count the run was given, for what follows
                self.sim.set_threads(self.sim.threads)
        log.clear_bar()
        loop = time.perf_counter() - loop_start
        # what the loop spends outside the step kernel: records, snapshots, checkpoints
        self.counters["outside_kernel_fraction"] = (
            1.0 - (self.wall - wall_start) / loop if loop > 0 else 0.0)
        self.counters["loop_wall_s"] = loop
        self.counters["kernel_wall_s"] = self.wall - wall_start
        self.counters["output_wall_s"] = self.output_wall
        if self.governor is not None:
            self.counters.update(self.governor.summary())
        return self.rows, self.wall, self.reason

    def _output(self, action, **kw) -> None:
        """An output action (record, snapshot, checkpoint), its wall time counted."""
        t0 = time.perf_counter()
        action(**kw)
        self.output_wall += time.perf_counter() - t0

    def _fire(self, op: Operation) -> None:
        if op.output:
            self._output(op.action)
        else:
            op.action()

    def _loop(self) -> None:
        sim, ops, gov = self.sim, self.operations, self.governor
        per_step = 0.0
        with Signals() as self.signals:
            if not self.resume:
                for op in ops:
                    if op.first:
                        self._fire(op)
            while not self.reason:
                probe = gov.plan() if gov is not None else False
                n = self._chunk(sim.step, per_step, probe)
                t0 = time.perf_counter()
                sim.advance(n)
                dt_wall = time.perf_counter() - t0
                if gov is not None:
                    gov.done(n, dt_wall)
                self.wall += dt_wall
                per_step = next_per_step(dt_wall, n, per_step)
                step = sim.step
                self.log.alive(step)
                for op in ops:
                    if op.trigger.fires(step):
                        self._fire(op)
            self.programme.stop_reason = self.reason
            for op in ops:
                if op.last and not op.trigger.fires(sim.step):
                    self._fire(op)
            self._output(self.checkpoint, finished=self.reason)

    def _stop_by_signal(self, name: str) -> None:
        self.log.clear_bar()
        if self.out is None:
            raise SdecError(f"stopped by {name} at step {self.sim.step}")
        raise SdecError(f"stopped by {name} at step {self.sim.step}; state.h5 written: "
                        f"continue with `sdec run {self.deck_path or 'DECK'} -o {self.out} "
                        "--resume`")
