"""Instability: a clear error naming step, time, element and cause; the last good state kept."""

from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner

import sdec_cli.commands.runner as runner
from sdec_cli.cli import cli
from sdec_cli.errors import UnstableError

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")


def test_too_large_time_step_stops_with_exit_1_and_keeps_the_checkpoint(tmp_path, monkeypatch):
    real = runner.build_simulation

    def unstable_after_a_while(deck, log=None):
        packing, origin, sim = real(deck, log)
        sim.advance(0)
        original = sim.advance

        def advance(n):
            if sim.step >= 600:  # a good checkpoint exists at step 500, then it blows up
                sim.dt = 4.0 * sim.dt_crit
            original(n)

        sim.advance = advance
        return packing, origin, sim

    monkeypatch.setattr(runner, "build_simulation", unstable_after_a_while)
    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["run", TINY, "-o", str(out), "--quiet", "--set",
                                 "run.checkpoint_every=500", "--set", "output.history_every=50"])
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output
    msg = r.output
    assert "step" in msg and "time" in msg and "element" in msg
    assert "time step" in msg  # the likely cause
    with h5py.File(out / "state.h5") as f:
        assert f.attrs["step"] == 500  # the last good checkpoint, not the broken state
    assert "error:" in (out / "run.log").read_text()


def test_energy_blow_up_is_detected():
    from types import SimpleNamespace

    import numpy as np

    from sdec_cli.loop import check_energy as _check_energy

    e = SimpleNamespace(group=np.zeros(3, np.int8), vel=np.array([[0, 0, 1.0], [0, 0, 9.0],
                                                                   [0, 0, 0]]))
    sim = SimpleNamespace(state=SimpleNamespace(elements=e), step=7, time=1e-6, dt=1e-7,
                          dt_crit=2e-7, likely_cause=lambda: "likely cause: the time step")
    _check_energy({"external_work_J": 1.0, "kinetic_J": 0.5, "elastic_J": 0.4}, sim)
    with pytest.raises(UnstableError, match="energy blow-up at step 7.*element 1"):
        _check_energy({"external_work_J": 1e-3, "kinetic_J": 5.0, "elastic_J": 1.0}, sim)


def test_unwritable_run_folder_gives_exit_2_before_the_build(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = CliRunner().invoke(cli, ["run", TINY, "-o", str(blocker / "run"), "--quiet"])
    assert r.exit_code == 2, r.output
    assert "cannot write the output folder" in r.output and "Traceback" not in r.output
    assert "specimen:" not in r.output  # told before the packing is built


def test_disk_full_gives_exit_1_and_a_clear_message(tmp_path, monkeypatch):
    import errno

    from sdec_cli.io import writers

    real = writers.HistoryWriter.write
    calls = {"n": 0}

    def full(self, values):
        calls["n"] += 1
        if calls["n"] > 5:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        real(self, values)

    monkeypatch.setattr(writers.HistoryWriter, "write", full)
    r = CliRunner().invoke(cli, ["run", TINY, "-o", str(tmp_path / "run"), "--quiet"])
    assert r.exit_code == 1, r.output
    assert "No space left on device" in r.output and "history.csv" in r.output
    assert "Traceback" not in r.output


def test_the_likely_cause_of_a_blow_up_is_named():
    """The time step when it is above the critical one; the load when a platen moves at more
    than 1 % of the wave speed; the time step or the stiffness otherwise."""
    from sdec_cli.specimen.assembly import build_simulation
    from sdec_cli.deck import load_deck

    _, _, sim = build_simulation(load_deck(TINY))
    assert "the time step" in sim.likely_cause()
    sim.bc.speed[2] = 500.0  # m/s: far above 1 % of the wave speed (about 3500 m/s)
    assert "the load" in sim.likely_cause() and "500 m/s" in sim.likely_cause()
    sim.dt = 2.0 * sim.dt_crit
    assert "above the critical step" in sim.likely_cause()


@pytest.mark.slow
def test_results_go_to_stdout_and_progress_to_stderr(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "sdec_cli", "run", TINY, "-o", str(out), "--set",
                        "loading.stop_strain=0.0015"], capture_output=True, text=True,
                       cwd=str(ROOT))
    assert p.returncode == 0, p.stderr
    assert "peak stress" in p.stdout and "done:" in p.stdout
    assert "specimen:" in p.stderr and "specimen:" not in p.stdout


@pytest.mark.slow
def test_sigterm_while_packing_stops_with_a_message_and_writes_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    env = dict(os.environ, SDEC_CACHE=str(tmp_path / "cache"))  # no cached packing
    env.pop("NUMBA_CACHE_DIR", None)
    p = subprocess.Popen([sys.executable, "-m", "sdec_cli", "run", TINY, "-o", str(out),
                          "--set", "specimen.elements=40000", "--set", "specimen.diameter=0.05",
                          "--set", "specimen.height=0.08"],
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                         cwd=str(ROOT), env=env)
    try:
        seen = ""
        t0 = time.monotonic()
        while "packing" not in seen and time.monotonic() - t0 < 120:
            line = p.stderr.readline()
            if not line:
                break
            seen += line
        assert "packing" in seen, seen
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        rest = p.stderr.read()
        code = p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert code == 1, rest
    assert "stopped by SIGTERM while building the specimen" in rest
    assert "Traceback" not in rest
    assert not out.exists()


def test_a_signal_inside_a_compilation_still_gives_the_message():
    """The handler's error raised inside a C callback (numba compiling a kernel) is reported
    as unraisable and replaced by another error: the context still ends with the message."""
    import os
    import signal

    from sdec_cli.errors import SdecError
    from sdec_cli.io.runlog import StopWhileBuilding

    def compile_like_numba():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler runs at the next bytecode
                pass
        except SdecError:
            raise RuntimeError("no compiled object yet") from None

    with pytest.raises(SdecError, match="stopped by SIGTERM while building"):
        with StopWhileBuilding():
            compile_like_numba()


def test_a_swallowed_signal_still_stops_at_the_end_of_the_build():
    """A callback that ignores the handler's error: the build goes on, but the context ends
    with the message instead of letting the run start."""
    import os
    import signal

    from sdec_cli.errors import SdecError
    from sdec_cli.io.runlog import StopWhileBuilding

    def swallowing_callback():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):
                pass
        except SdecError:
            pass

    with pytest.raises(SdecError, match="stopped by SIGTERM while building"):
        with StopWhileBuilding():
            swallowing_callback()
