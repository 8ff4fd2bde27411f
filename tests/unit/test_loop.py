"""The step loop's triggers and the bound on a kernel call's wall time (signals act between
calls, so a call must not run for minutes whatever the thread count or load)."""

from types import SimpleNamespace

from sdec_cli import loop
from sdec_cli.loop import Every, Run


def test_every_fires_on_multiples_and_never_for_zero():
    e = Every(50)
    assert e.fires(100) and not e.fires(101)
    assert e.steps_to_next(120) == 30
    assert Every(0).steps_to_next(7) == float("inf") and not Every(0).fires(0)


def fake_run(history=100, snapshots=0, checkpoints=0, servo=0, max_steps=10**9):
    r = Run.__new__(Run)  # the loop's arithmetic only: no deck, no simulation
    r.history, r.snapshots = Every(history), Every(snapshots)
    r.checkpoints, r.servo = Every(checkpoints), Every(servo)
    r.max_steps = max_steps
    return r


def test_a_call_runs_to_the_next_trigger():
    r = fake_run(history=100, servo=7, max_steps=1000)
    fast = 1e-6  # s per step: the time cap is far
    assert r._chunk(0, fast) == 7
    assert fake_run(history=10**6)._chunk(0, 0.0) == loop.FIRST_CALL_STEPS  # a speed probe
    assert loop.FIRST_CALL_STEPS == 1  # a million elements: 0.2 s, not 20 s for 100 steps
    assert r._chunk(95, fast) == 3  # the servo at 98 comes before the history row at 100
    assert fake_run(history=100, max_steps=1000)._chunk(990, fast) == 10


def test_a_call_lasts_about_half_a_second_at_the_measured_speed():
    r = fake_run(history=10**6)
    # 0.01 s per step (a slow or crowded machine): at most MAX_CALL_SECONDS of stepping
    assert loop.MAX_CALL_SECONDS == 0.5  # a plan may run twice as long under load: still < 2 s
    assert r._chunk(0, 0.01) == int(loop.MAX_CALL_SECONDS / 0.01)
    assert r._chunk(0, 100.0) == 1  # never less than one step
