"""The step loop: one :class:`Run` object whose writers carry their own triggers.

``Run.run()``, in pseudocode (the model is LAMMPS' ``Verlet::run`` and HOOMD's triggered
writers)::

    if the run is new: record the first history row, write the first snapshot
    while there is no stop reason:
        n = steps until the next trigger fires (history, snapshot, checkpoint, servo, step
            limit), at most about half a second of stepping (so that signals act soon)
        run.threads = 0: the governor sets this call's thread count (sdec_cli.governor)
        sim.advance(n)                          # the kernel: n steps, no Python in between
        for each action whose trigger fires at this step, in this order:
            servo       programme.control()     # boundary conditions for the next steps
            history     row = programme.observe(); energy check; history.csv;
                        reason = programme.update(row); progress bar
            step limit  reason = "step limit"
            snapshot    VTU of the elements (+ axial cut), cracks VTP
            checkpoint  state.h5 (every n steps, every m minutes, or on SIGINT/SIGTERM)
        on a signal: stop with exit 1, the checkpoint written
    final snapshot (unless one was just written); final checkpoint marked finished

Only the ``Every`` triggers decide when something happens, and only the kernel steps: the
result does not depend on how the run is cut into calls, on outputs or on resuming.
Imports no numba.
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdec_cli.errors import SdecError, UnstableError
from sdec_cli.governor import Governor
from sdec_cli.runlog import RunLog, Signals, prov_text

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


@dataclass(frozen=True)
class Every:
    """Fires at every multiple of ``n`` steps (never when n = 0)."""

    n: int

    def steps_to_next(self, step: int) -> float:
        return self.n - step % self.n if self.n else math.inf

    def fires(self, step: int) -> bool:
        return bool(self.n) and step % self.n == 0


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
    """

    def __init__(self, deck, sim, programme, out: Path | None, log: RunLog, counters: dict,
                 resume: bool, deck_path: str = "", checkpoint=None):
        self.deck, self.sim, self.programme = deck, sim, programme
        self.out, self.log, self.counters = out, log, counters
        self.resume, self.deck_path = resume, deck_path
        self.write_checkpoint = checkpoint
        o, r = deck.output, deck.run
        self.cols = list(programme.columns)
        self.history = Every(o.history_every)
        self.snapshots = Every(o.snapshot_every)
        self.checkpoints = Every(r.checkpoint_every if out is not None else 0)
        self.servo = Every(int(getattr(programme, "control_every", 0) or 0))
        self.max_steps = r.max_steps
        self.rows: list[dict] = []
        self.reason = ""
        self.wall = counters["wall"]
        self.output_wall = 0.0  # records, snapshots, checkpoints (this session)
        # run.threads = 0 on several cores: the count of each call measured, not assumed
        self.governor = (Governor(sim.threads, sim.set_threads, lambda: sim.alone_steps)
                         if r.threads == 0 and sim.threads > 1 else None)
        self._open_outputs()

    # ---- outputs ----------------------------------------------------------------------------
    def _open_outputs(self) -> None:
        from sdec_cli.cracks import CrackWriter
        from sdec_cli.plot import read_history
        from sdec_cli.writers import HistoryWriter, SnapshotWriter

        deck, out, cols = self.deck, self.out, self.cols
        o = deck.output
        prov = prov_text(deck)
        self.snaps, self.cracks = [], None
        if out is None:
            self.hist = _NoHistory()
            return
        try:
            if self.resume:
                self.snaps = [SnapshotWriter.resume(out, self.sim.step, provenance=prov)]
                if o.axial_cut > 0:
                    self.snaps.append(SnapshotWriter.resume(out, self.sim.step, prefix="cut",
                                                            provenance=prov))
                n = self.counters["history_rows"]
                self.hist = HistoryWriter(out / "history.csv", cols, resume_rows=n)
                old = read_history(out / "history.csv")
                self.rows = [{c: old[c][k] for c in cols} for k in range(n)]
            else:
                self.snaps = [SnapshotWriter(out, provenance=prov)]
                if o.axial_cut > 0:
                    self.snaps.append(SnapshotWriter(out, prefix="cut", provenance=prov))
                self.hist = HistoryWriter(out / "history.csv", cols)
            if o.cracks:
                self.cracks = CrackWriter(out, resume_step=self.sim.step if self.resume
                                          else None, provenance=prov)
        except (ValueError, KeyError, IndexError, ET.ParseError) as exc:
            raise SdecError(f"--resume: the outputs in {out} are damaged ({exc}); start "
                            "again with --force") from None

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

    def snapshot(self) -> None:
        """One snapshot: all elements (and links), the axial cut when asked, the cracks."""
        from sdec_cli.observables import damage, element_strain, element_stress

        if not self.snaps:
            return
        sim, deck = self.sim, self.deck
        st = sim.state
        e = st.elements
        data = {"radius": e.radius, "group": e.group.astype(np.int32),
                "element_id": np.arange(e.n, dtype=np.int32),
                "displacement": e.pos - e.pos0, "velocity": e.vel, "damage": damage(st),
                "stress": element_stress(st, sim.phi_g), "strain": element_strain(st)}
        if hasattr(self.programme, "snapshot_extra"):
            data.update(self.programme.snapshot_extra())
        lk = st.links
        links = link_data = None
        if deck.output.snapshot_links:
            links = np.column_stack([lk.i, lk.j])
            link_data = {"link_state": lk.state.astype(np.int32), "normal_force": lk.fn}
        self.snaps[0].write(st.clock.step, st.clock.time, e.pos, data, links, link_data)
        if len(self.snaps) > 1:
            keep = np.flatnonzero(np.abs(e.pos0[:, 1]) <= deck.output.axial_cut)
            self.snaps[1].write(st.clock.step, st.clock.time, e.pos[keep],
                                {k: v[keep] for k, v in data.items()})
        if self.cracks is not None:
            self.cracks.write(sim, self.programme)

    def checkpoint(self, finished: str = "") -> None:
        if self.out is not None and self.write_checkpoint is not None:
            self.write_checkpoint(self.out / "state.h5", self.sim, self.deck, self.programme,
                                  len(self.rows), self.wall, finished=finished)

    # ---- the loop ---------------------------------------------------------------------------
    def _chunk(self, step: int, per_step: float, probe: bool = False) -> int:
        nxt = min(self.history.steps_to_next(step), self.snapshots.steps_to_next(step),
                  self.checkpoints.steps_to_next(step), self.servo.steps_to_next(step),
                  self.max_steps - step)
        return call_steps(nxt, per_step, self.governor if probe else None)

    def run(self) -> tuple[list[dict], float, str]:
        """Step to the end; returns (history rows, stepping wall seconds, stop reason)."""
        log = self.log
        last_ckpt = time.monotonic()
        loop_start, wall_start = time.perf_counter(), self.wall
        per_step = 0.0
        try:
            self._loop(last_ckpt, per_step)
        finally:
            self.hist.close()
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

    def _loop(self, last_ckpt: float, per_step: float) -> None:
        sim, r = self.sim, self.deck.run
        with Signals() as signals:
            if not self.resume:
                self._output(self.record)
                self._output(self.snapshot)
            gov = self.governor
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
                if self.servo.fires(step):
                    self.programme.control()
                if self.history.fires(step) or step >= self.max_steps:
                    self._output(self.record)
                if not self.reason and step >= self.max_steps:
                    self.reason = f"step limit run.max_steps = {self.max_steps} reached"
                if self.snapshots.fires(step):
                    self._output(self.snapshot)
                due = self.checkpoints.fires(step) or (
                    r.checkpoint_minutes
                    and time.monotonic() - last_ckpt > 60 * r.checkpoint_minutes)
                if due or signals.received:
                    self._output(self.checkpoint)
                    last_ckpt = time.monotonic()
                if signals.received and not self.reason:
                    self._stop_by_signal(signals.received)
            self.programme.stop_reason = self.reason
            if not self.snapshots.fires(sim.step):
                self._output(self.snapshot)
            self._output(self.checkpoint, finished=self.reason)

    def _stop_by_signal(self, name: str) -> None:
        self.log.clear_bar()
        if self.out is None:
            raise SdecError(f"stopped by {name} at step {self.sim.step}")
        raise SdecError(f"stopped by {name} at step {self.sim.step}; state.h5 written: "
                        f"continue with `sdec run {self.deck_path or 'DECK'} -o {self.out} "
                        "--resume`")
