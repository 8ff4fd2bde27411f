"""The command exits at once after its work: the garbage collector is frozen on the way out, so
the interpreter's final collections do not walk every object left (seconds after SIGTERM on a
busy machine; benchmarks/bench_signals.py measures it)."""

import gc

import pytest

from sdec_cli import cli


@pytest.mark.parametrize("argv, code", [(["--version"], 0), (["run"], 2)])
def test_main_freezes_the_collector_on_every_exit(monkeypatch, argv, code):
    calls = []
    monkeypatch.setattr(gc, "freeze", lambda: calls.append(1))
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == code
    assert calls == [1]
