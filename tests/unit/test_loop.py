"""The step loop: its triggers, the list of operations it fires in order, and the bound on a
kernel call's wall time (signals act between calls, so a call must not run for minutes
whatever the thread count or load).  The loop runs here on a fake simulation and programme
that only count steps: no deck file, no kernel."""

import ast
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from sdec_cli import loop
from sdec_cli.errors import SdecError
from sdec_cli.loop import AnyOf, AtStep, Every, Minutes, Output, Run, When
from sdec_cli.io.runlog import RunLog


def test_every_fires_on_multiples_and_never_for_zero():
    e = Every(50)
    assert e.fires(100) and not e.fires(101)
    assert e.steps_to_next(120) == 30
    assert Every(0).steps_to_next(7) == float("inf") and not Every(0).fires(0)


def test_the_other_triggers():
    limit = AtStep(40)
    assert limit.steps_to_next(30) == 10 and not limit.fires(39)
    assert limit.fires(40) and limit.fires(41)  # a resume past the limit stops at once
    both = AnyOf(Every(25), limit)
    assert both.steps_to_next(30) == 10 and both.fires(25) and both.fires(40)
    assert not both.fires(30)
    flag = []
    when = When(lambda: bool(flag))
    assert when.steps_to_next(0) == float("inf") and not when.fires(0)
    flag.append(1)
    assert when.fires(0)
    clock = Minutes(1e-6)  # 60 us
    time.sleep(0.001)
    assert clock.fires(0) and clock.steps_to_next(0) == float("inf")
    clock.restart()
    assert not Minutes(0).fires(0)


class FakeSim:
    """Steps and a clock only; ``at``: {step: callable} run when a call ends there."""

    def __init__(self, at=None):
        self.step, self.threads, self.alone_steps = 0, 1, 0
        self.calls, self.at = [], at or {}

    @property
    def time(self):
        return self.step / 4  # exact in binary: the CSV round trip is plain to read

    def advance(self, n):
        self.calls.append(n)
        self.step += n
        if self.step in self.at:
            self.at[self.step]()

    def set_threads(self, n):
        pass


class FakeProgramme:
    columns = ("step", "time_s")

    def __init__(self, sim, events, control_every=0, stop_at=0):
        self.sim, self.events, self.stop_at = sim, events, stop_at
        self.control_every = control_every

    def observe(self):
        self.events.append(("history", self.sim.step))
        return {"step": self.sim.step, "time_s": self.sim.time}

    def update(self, row):
        return "programme done" if self.stop_at and self.sim.step >= self.stop_at else ""

    def progress(self, row):
        return 0.0

    def status(self, row):
        return ""

    def control(self):
        self.events.append(("servo", self.sim.step))


def fake_deck(history=100, snapshots=0, checkpoints=0, max_steps=10**9):
    return SimpleNamespace(
        output=SimpleNamespace(history_every=history, snapshot_every=snapshots, axial_cut=0.0,
                               cracks=False, snapshot_links=False),
        run=SimpleNamespace(max_steps=max_steps, checkpoint_every=checkpoints,
                            checkpoint_minutes=0.0, threads=1, seed=1))


def fake_run(history=100, snapshots=0, checkpoints=0, servo=0, max_steps=10**9, events=None,
             sim=None, out=None, stop_at=0, checkpoint=None, resume=False, rows=0):
    sim = sim or FakeSim()
    deck = fake_deck(history, snapshots, checkpoints, max_steps)
    programme = FakeProgramme(sim, [] if events is None else events, servo, stop_at)
    return Run(deck, sim, programme, out, RunLog(None, True),
               {"history_rows": rows, "wall": 0.0}, resume, checkpoint=checkpoint)


def test_a_call_runs_to_the_next_trigger():
    r = fake_run(history=100, servo=7, max_steps=1000)
    fast = 1e-6  # s per step: the time cap is far
    assert r._chunk(0, fast) == 7
    assert fake_run(history=10**6)._chunk(0, 0.0) == loop.FIRST_CALL_STEPS  # a speed probe
    assert loop.FIRST_CALL_STEPS == 1  # a million elements: 0.2 s, not 20 s for 100 steps
    assert r._chunk(95, fast) == 3  # the servo at 98 comes before the history row at 100
    assert fake_run(history=100, max_steps=1000)._chunk(990, fast) == 10
    # in memory the snapshots write nothing, yet their trigger cuts the calls as it always did
    assert fake_run(history=100, snapshots=30)._chunk(0, fast) == 30
    assert fake_run(history=100, checkpoints=30)._chunk(0, fast) == 100  # no state.h5


def test_a_call_lasts_about_half_a_second_at_the_measured_speed():
    r = fake_run(history=10**6)
    # 0.01 s per step (a slow or crowded machine): at most MAX_CALL_SECONDS of stepping
    assert loop.MAX_CALL_SECONDS == 0.5  # a plan may run twice as long under load: still < 2 s
    assert r._chunk(0, 0.01) == int(loop.MAX_CALL_SECONDS / 0.01)
    assert r._chunk(0, 100.0) == 1  # never less than one step


def probe_output(events, every):
    """A new output as a user would add one: a class with its trigger, open and write."""

    class Probe(Output):
        def __init__(self, run):
            self.trigger = Every(every)

        def write(self, run):
            events.append(("probe", run.sim.step))

        def close(self):
            events.append(("closed", None))

    return Probe


def test_the_operations_fire_in_order_and_an_output_is_one_class(monkeypatch):
    events = []
    monkeypatch.setattr(loop, "OUTPUTS", loop.OUTPUTS + (probe_output(events, 20),))
    r = fake_run(history=10, servo=5, max_steps=45, events=events)
    assert [op.name for op in r.operations] == [
        "servo", "history", "step limit", "snapshots", "probe", "checkpoint", "signal"]
    rows, _, reason = r.run()
    assert reason == "step limit run.max_steps = 45 reached"
    assert [row["step"] for row in rows] == [0, 10, 20, 30, 40, 45]  # and at the limit
    assert events == [
        ("history", 0), ("probe", 0),  # before the first step
        ("servo", 5), ("servo", 10), ("history", 10), ("servo", 15),
        ("servo", 20), ("history", 20), ("probe", 20), ("servo", 25),
        ("servo", 30), ("history", 30), ("servo", 35),
        ("servo", 40), ("history", 40), ("probe", 40),
        ("servo", 45), ("history", 45),
        ("probe", 45),  # the last one: it did not fire at 45
        ("closed", None)]
    assert r.sim.calls[0] == loop.FIRST_CALL_STEPS and sum(r.sim.calls) == 45
    # every call ends where something fires: no step between two triggers is a call's end
    ends = [sum(r.sim.calls[:k + 1]) for k in range(len(r.sim.calls))]
    assert all(e % 5 == 0 or e == 45 for e in ends[1:])


def test_the_last_write_is_not_repeated_at_a_step_it_fired(monkeypatch):
    events = []
    monkeypatch.setattr(loop, "OUTPUTS", (probe_output(events, 20),))
    fake_run(history=10, stop_at=40, events=events).run()
    assert [e for e in events if e[0] == "probe"] == [("probe", 0), ("probe", 20),
                                                      ("probe", 40)]


def test_a_signal_writes_the_checkpoint_then_stops_and_the_history_resumes(monkeypatch,
                                                                          tmp_path):
    monkeypatch.setattr(loop, "OUTPUTS", ())
    saved = []

    def checkpoint(path, sim, deck, programme, rows, wall, finished=""):
        saved.append((sim.step, rows, finished))

    sim = FakeSim()
    r = fake_run(history=10, max_steps=100, sim=sim, out=tmp_path, checkpoint=checkpoint)
    sim.at[30] = lambda: setattr(r.signals, "received", "SIGTERM")
    with pytest.raises(SdecError, match=r"stopped by SIGTERM at step 30; state.h5 written: "
                       r"continue with .*--resume"):
        r.run()
    assert saved == [(30, 4, "")]
    assert (tmp_path / "history.csv").read_text().splitlines() == [
        "step,time_s", "0,0.0", "10,2.5", "20,5.0", "30,7.5"]
    # resumed from a checkpoint at step 20 with 3 rows: the rows read back, the 4th dropped
    sim = FakeSim()
    sim.step = 20
    rows, _, reason = fake_run(history=10, max_steps=40, sim=sim, out=tmp_path, resume=True,
                               rows=3, checkpoint=checkpoint).run()
    assert [row["step"] for row in rows] == [0.0, 10.0, 20.0, 30.0, 40.0]
    assert reason.startswith("step limit") and saved[-1] == (40, 5, reason)
    assert (tmp_path / "history.csv").read_text().splitlines()[-2:] == ["30,7.5", "40,10.0"]


def test_the_loop_does_not_import_the_plots():
    source = Path(loop.__file__).read_text()
    names = {n.module for n in ast.walk(ast.parse(source)) if isinstance(n, ast.ImportFrom)}
    assert "sdec_cli.io.writers" in names and "sdec_cli.io.plot" not in names
