"""Hostile inputs and environments: --force never deletes what sdec did not write, corrupt or
foreign state is refused, one run per folder, no traceback for absurd inputs, unwritable
output told before the build.  The contract of every refusal: exit 2, one message naming the
file or key, the value and what is expected, nothing written, no traceback.  (Hostile decks and
packing files live in tests/bad_inputs/ and run through test_bad_inputs.py.)"""

import errno
import re
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.specimen import assembly
from sdec_cli.cli import cli
from sdec_cli.deck import load_deck
from sdec_cli.io.folders import MARKER, FolderLock

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")
SHORT = ["--set", "run.max_steps=200", "--set", "run.checkpoint_every=100",
         "--set", "output.history_every=50", "--quiet"]


def sdec(args):
    r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert "Traceback" not in r.output
    return r


def listing(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.stat().st_mtime_ns
            for p in sorted(folder.rglob("*"))}


def marked(folder: Path, kind="run") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / MARKER).write_text(f'kind = "{kind}"\n')
    return folder


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("hard") / "run"
    r = sdec(["run", TINY, "-o", out] + SHORT)
    assert r.exit_code == 0, r.output
    return out


# --------------------------------------------------------------------------------------------
# 1. --force deletes only sdec's own folders

def test_run_and_pack_folders_are_marked(tiny_run, tmp_path):
    assert 'kind = "run"' in (tiny_run / MARKER).read_text()
    r = sdec(["pack", TINY, "-o", tmp_path / "p"])
    assert r.exit_code == 0, r.output
    assert 'kind = "pack"' in (tmp_path / "p" / MARKER).read_text()
    (tmp_path / "p" / "stale.txt").write_text("x")
    r = sdec(["pack", TINY, "-o", tmp_path / "p", "--force"])  # its own folder: replaced
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p" / MARKER).is_file()
    # what sdec did not write is kept, and said (tests/cli/test_trust.py: the manifest)
    assert (tmp_path / "p" / "stale.txt").read_text() == "x"
    assert "kept 1 entry" in r.output and "stale.txt" in r.output


@pytest.mark.parametrize("case", ["cwd", "parent", "deck_folder", "home", "unrelated",
                                  "symlink_to_cwd", "other_kind", "file"])
def test_force_refuses_what_sdec_did_not_write(case, tmp_path, monkeypatch):
    work = marked(tmp_path / "work")  # even a marked folder is protected in these places
    (work / "precious.dat").write_text("data")
    deck = work / "tiny.toml"
    shutil.copy(TINY, deck)
    monkeypatch.chdir(work)
    command, target, why = "run", ".", "it is the current directory"
    if case == "parent":
        marked(tmp_path)
        command, target, why = "pack", "..", "it contains the current directory"
    elif case == "deck_folder":
        monkeypatch.chdir(tmp_path)
        target, why = work, "it holds the deck"
    elif case == "home":
        monkeypatch.chdir(tmp_path)
        monkeypatch.setenv("HOME", str(work))
        deck = shutil.copy(TINY, tmp_path / "tiny.toml")
        target, why = work, "home folder"
    elif case == "unrelated":
        monkeypatch.chdir(tmp_path)
        deck = shutil.copy(TINY, tmp_path / "tiny.toml")
        (work / MARKER).unlink()
        target, why = work, "not made by sdec (no .sdec-folder marker)"
    elif case == "symlink_to_cwd":
        os.symlink(work, work / "link")
        target, why = "link", "it is the current directory"
    elif case == "other_kind":
        monkeypatch.chdir(tmp_path)
        deck = shutil.copy(TINY, tmp_path / "tiny.toml")
        marked(work, "calibration")
        target, why = work, "it is an sdec calibration folder, not a run folder"
    elif case == "file":
        target, why = "precious.dat", "'precious.dat' is a file"
    before = listing(tmp_path)
    r = sdec([command, deck, "-o", target, "--force"] + (["--quiet"] if command == "run" else []))
    assert r.exit_code == 2, r.output
    assert why in r.output, r.output
    assert case == "file" or "refusing to replace" in r.output
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------------------------
# 2. corrupt or foreign state is refused

def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_corrupt_state_is_refused(tiny_run, tmp_path):
    out = copy_run(tiny_run, tmp_path / "run")
    with h5py.File(out / "state.h5", "r+") as f:
        f["elements/vel"][0, 0] += 1.0
    before = listing(out)
    r = sdec(["run", TINY, "-o", out, "--resume", "--set", "run.max_steps=400"] + SHORT[2:])
    assert r.exit_code == 2 and "state.h5" in r.output and "checksum does not match" in r.output
    assert listing(out) == before


def test_state_of_another_deck_or_an_edited_resolved_deck_is_refused(tiny_run, tmp_path):
    other = tmp_path / "other"
    r = sdec(["run", TINY, "-o", other, "--set", "material.cohesion=9e6"] + SHORT)
    assert r.exit_code == 0, r.output
    out = copy_run(tiny_run, tmp_path / "run")
    shutil.copy(other / "state.h5", out / "state.h5")  # a state.h5 from another run
    before = listing(out)
    r = sdec(["run", TINY, "-o", out, "--resume", "--set", "run.max_steps=400"] + SHORT[2:])
    assert r.exit_code == 2 and "written by a run of another deck" in r.output, r.output
    assert listing(out) == before
    # the run's own state, but its deck.resolved.toml edited to match another deck
    out2 = copy_run(tiny_run, tmp_path / "run2")
    text = (out2 / "deck.resolved.toml").read_text().replace("cohesion = 3500000.0",
                                                             "cohesion = 9000000.0")
    assert "9000000.0" in text
    (out2 / "deck.resolved.toml").write_text(text)
    before = listing(out2)
    r = sdec(["run", out2 / "deck.resolved.toml", "-o", out2, "--resume", "--set",
              "run.max_steps=400"] + SHORT[2:])
    assert r.exit_code == 2 and "deck.resolved.toml was edited" in r.output, r.output
    assert listing(out2) == before


def test_state_of_another_folder_is_refused(tiny_run, tmp_path):
    other = tmp_path / "other"
    assert sdec(["run", TINY, "-o", other] + SHORT).exit_code == 0
    out = copy_run(tiny_run, tmp_path / "run")
    shutil.copy(other / "state.h5", out / "state.h5")  # same deck, another run folder
    r = sdec(["run", TINY, "-o", out, "--resume", "--set", "run.max_steps=400"] + SHORT[2:])
    assert r.exit_code == 2 and "belongs to another run folder" in r.output, r.output


def test_a_corrupt_cache_entry_is_rebuilt_and_an_unwritable_cache_is_no_error(tmp_path,
                                                                             monkeypatch):
    monkeypatch.setenv("SDEC_CACHE", str(tmp_path / "cache"))
    deck = load_deck(TINY)
    first, origin = assembly.get_packing(deck)
    assert origin == "built"
    path = assembly.cache_dir() / f"{assembly.packing_key(deck)}.h5"
    with h5py.File(path, "r+") as f:
        f["radius"][3] *= 1.5  # content changed, checksum not
    again, origin = assembly.get_packing(deck)
    assert origin == "built"
    np.testing.assert_array_equal(again.pos, first.pos)
    assert assembly.get_packing(deck)[1] == "cache"
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    monkeypatch.setenv("SDEC_CACHE", str(blocker))
    assert assembly.get_packing(deck)[1] == "built"
    r = sdec(["check", TINY])
    assert r.exit_code == 0, r.output


# --------------------------------------------------------------------------------------------
# 3. one run per folder

def test_a_second_run_into_a_locked_folder_is_refused(tiny_run, tmp_path):
    out = copy_run(tiny_run, tmp_path / "run")
    lock = FolderLock(out)  # as a running sdec holds it
    try:
        before = listing(out)
        for extra in (["--force"], ["--resume", "--set", "run.max_steps=400"]):
            r = sdec(["run", TINY, "-o", out] + extra + SHORT[2:])
            assert r.exit_code == 2 and "in use by another sdec process" in r.output, r.output
            assert listing(out) == before
    finally:
        lock.release()
    r = sdec(["run", TINY, "-o", out, "--resume", "--set", "run.max_steps=400"] + SHORT[2:])
    assert r.exit_code == 0, r.output


# --------------------------------------------------------------------------------------------
# 4. hostile inputs and environments (decks and packing files: tests/bad_inputs/)

def enospc(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def hostile_dev_zero(tmp_path, monkeypatch):
    return ["run", "/dev/zero", "-o", tmp_path / "out"], ["/dev/zero", "not a regular file"]


def hostile_huge_deck(tmp_path, monkeypatch):
    deck = tmp_path / "huge.toml"
    deck.write_text(("# padding\n" * 200_000) + "[run]\nseed = 1\n")
    return ["run", deck, "-o", tmp_path / "out"], ["huge.toml", "larger than 1 MiB"]


def hostile_long_name_run(tmp_path, monkeypatch):
    return (["run", TINY, "-o", tmp_path / ("x" * 300)],
            ["--outdir", "is 300 bytes long", "at most 255 bytes"])


def hostile_long_name_pack(tmp_path, monkeypatch):
    return (["pack", TINY, "-o", tmp_path / "a" / ("y" * 300)],
            ["--outdir", "is 300 bytes long", "at most 255 bytes"])


def hostile_long_name_calibrate(tmp_path, monkeypatch):
    return (["calibrate", TINY, "-o", tmp_path / ("z" * 300)],
            ["--outdir", "is 300 bytes long"])


def hostile_unwritable_pack(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("x")
    return (["pack", TINY, "-o", tmp_path / "file" / "out"],
            ["cannot write the output folder", "file/out", "not a directory"])


def hostile_disk_full_at_run_start(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "fsync", enospc)
    return (["run", TINY, "-o", tmp_path / "out"],
            ["cannot write the output folder", "no space left on device"])


def hostile_disk_full_in_pack(tmp_path, monkeypatch):
    from sdec_cli.specimen import files

    def half_written(path, pk):
        Path(path).write_bytes(b"")  # what a full disk leaves
        enospc()

    monkeypatch.setattr(files, "write_packing_vtu", half_written)
    return (["pack", TINY, "-o", tmp_path / "out"],
            ["cannot write", "packing.vtu", "No space left on device", "nothing was kept"])


def hostile_disk_full_in_plot(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    run = tmp_path / "out"
    run.mkdir()
    (run / "history.csv").write_text(
        "axial_strain,radial_strain,axial_stress_Pa\n0,0,0\n-0.001,0.0002,-3e7\n")

    def full(self, fname, **kw):
        Path(fname).write_bytes(b"\x89PNG")
        enospc()

    monkeypatch.setattr(Figure, "savefig", full)
    return ["plot", run], ["cannot write the figures", "No space left on device"]


HOSTILE = [hostile_dev_zero, hostile_huge_deck, hostile_long_name_run, hostile_long_name_pack,
           hostile_long_name_calibrate, hostile_unwritable_pack, hostile_disk_full_at_run_start,
           hostile_disk_full_in_pack, hostile_disk_full_in_plot]


@pytest.mark.parametrize("make", HOSTILE, ids=[h.__name__[8:] for h in HOSTILE])
def test_hostile_input(make, tmp_path, monkeypatch):
    args, frags = make(tmp_path, monkeypatch)
    before = listing(tmp_path)
    r = sdec(args)
    assert r.exit_code == 2, r.output
    for frag in frags:
        assert frag in r.output, (frag, r.output)
    after = listing(tmp_path)
    if make is hostile_disk_full_in_plot:  # the run folder keeps exactly what it had
        assert set(after) == set(before)
    else:
        assert after == before, "a refused command must not write anything"


# --------------------------------------------------------------------------------------------
# 5. an unwritable output is told before the packing is built

@pytest.mark.parametrize("command", ["run", "pack"])
def test_unwritable_output_is_told_before_the_build(command, tmp_path, monkeypatch):
    from sdec_cli.specimen import growth

    def no_build(*a, **k):
        raise AssertionError("the packing was built before the output folder was checked")

    monkeypatch.setattr(growth, "build_packing", no_build)
    monkeypatch.setenv("SDEC_CACHE", str(tmp_path / "cache"))
    (tmp_path / "file").write_text("x")
    r = sdec([command, TINY, "-o", tmp_path / "file" / "out"])
    assert r.exit_code == 2 and "cannot write the output folder" in r.output, r.output


# --------------------------------------------------------------------------------------------
# 6. honest Hopkinson output: no wave speed from rows too far apart to time the transit

def _front_rows(interval, height=0.036, c=3464.1, rise=20e-6, duration=100e-6):
    t = np.arange(0.0, duration, interval)
    f_in = 1e5 * np.clip(t / rise, 0, 1)
    f_out = 2e5 * np.clip((t - height / c) / rise, 0, 1)
    return t, f_in, f_out


@pytest.mark.parametrize("every", [5, 100])
def test_hopkinson_wave_speed_is_told_only_when_resolved(every):
    from sdec_cli.programmes.hopkinson import wave_measure

    deck = load_deck(ROOT / "decks" / "hopkinson.toml")
    dt = 9.9e-8
    t, f_in, f_out = _front_rows(every * dt)
    w = wave_measure(t, f_in, f_out, deck.specimen.height, deck)
    if every == 5:  # 0.5 us rows against a 10.4 us transit
        assert w["wave_speed_m_per_s"] == pytest.approx(3464.1, rel=0.05)
        assert "wave_speed_note" not in w
    else:  # 9.9 us rows: one row per transit
        assert np.isnan(w["wave_speed_m_per_s"]) and np.isnan(w["wave_transit_time_s"])
        assert "history interval 9.9e-06 s" in w["wave_speed_note"]
        assert "output.history_every" in w["wave_speed_note"]


def test_hopkinson_template_resolves_the_transit_and_packs_densely(tmp_path):
    r = sdec(["new", "hopkinson"])
    assert r.exit_code == 0
    lines = r.output.splitlines()
    assert any(line.startswith("history_every = 5 ") for line in lines)
    assert any(line.startswith("compacity = 0.64 ") for line in lines)
    deck = tmp_path / "h.toml"
    deck.write_text(r.output)
    assert sdec(["check", "--no-build", deck]).exit_code == 0


# --------------------------------------------------------------------------------------------
# 7. the size of a run, estimated before anything is built; what cannot fit is refused

def test_check_ends_with_a_one_line_verdict():
    r = sdec(["check", "--no-build", TINY])
    assert r.exit_code == 0, r.output
    last = r.output.strip().splitlines()[-1]
    assert re.fullmatch(r"deck OK: \d+ elements, ~\d+ links, ~\d+ steps, ~[\d.]+ MiB, ~\d+ s "
                        r"\(at an assumed 30 M link-updates/s on one thread\), ~[\d.]+ MiB of "
                        r"output", last), last


def test_the_estimate_is_near_the_built_specimen():
    from sdec_cli.estimate import estimate

    deck = load_deck(TINY)
    est = estimate(deck)
    packing, _, sim = assembly.build_simulation(deck)
    assert 0.7 < est.elements / len(packing.radius) < 1.4
    assert 0.5 < est.links / sim.report.links < 2.0
    assert 0.5 < est.timestep_s / sim.dt < 1.5  # from the smallest element
    steps = (deck.loading.stop_strain / deck.loading.strain_rate + deck.loading.ramp_time) / sim.dt
    assert 0.5 < est.steps / steps < 2.0
    wide = estimate(load_deck(TINY, ["material.interaction_range=2.8"]))
    assert wide.links == pytest.approx(8 * est.links, rel=0.01)  # like gamma^3


@pytest.mark.parametrize("command", ["run", "check"])
def test_a_run_that_cannot_fit_is_refused_before_the_build(command, tmp_path, monkeypatch):
    from sdec_cli import estimate
    from sdec_cli.specimen import growth as packing

    def no_build(*a, **k):
        raise AssertionError("the packing was built before its size was estimated")

    monkeypatch.setattr(packing, "build_packing", no_build)
    monkeypatch.setattr(estimate, "available_memory", lambda: 1024.0 * 2**20)  # 1 GiB free
    big = ["--set", "specimen.elements=2000000", "--set", "specimen.diameter=0.2",
           "--set", "specimen.height=0.2"]
    before = listing(tmp_path)
    args = [command, TINY] + big + (["-o", tmp_path / "out", "--quiet"] if command == "run"
                                    else [])
    r = sdec(args)
    assert r.exit_code == 2, r.output
    for frag in ("specimen.elements = 2000000", "material.interaction_range = 1.4",
                 "more than the 1024 MiB available on this machine"):
        assert frag in r.output, (frag, r.output)
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------------------------
# 8. batch logs: without a tty, a progress line every ~5 %, and an ETA that claims no bound

@pytest.mark.parametrize("quiet", [False, True])
def test_progress_lines_without_a_tty(quiet, tmp_path, monkeypatch, capsys):
    from sdec_cli.io import runlog

    clock = [100.0]
    monkeypatch.setattr(runlog.time, "monotonic", lambda: clock[0])
    log = runlog.RunLog(tmp_path / "run.log", quiet)
    assert not log.tty  # pytest captures stderr
    told = []
    for k in range(1, 1001):  # a 100 s run, the step loop's bar every 0.1 s
        clock[0] += 0.1
        f, wall = k / 1000, k * 0.1
        eta = wall / f * (1 - f)
        log.bar(f"step {10 * k}  strain -1e-03  ETA <= {eta:.0f} s")
        text = (tmp_path / "run.log").read_text()
        if text.count("\n") > len(told):
            told.append(f)
    log.close()
    lines = (tmp_path / "run.log").read_text().splitlines()
    assert 15 <= len(lines) <= 21, lines
    assert all(line.startswith("progress ~") and "ETA ~ " in line and "<=" not in line
               for line in lines), lines
    shown = [float(re.search(r"~(\d+)%", line).group(1)) / 100 for line in lines]
    assert all(s <= f + 0.01 for s, f in zip(shown, told))  # not ahead when the clock only steps
    err = capsys.readouterr().err
    assert (err == "") == quiet and (quiet or err.count("progress ~") == len(lines))


# --------------------------------------------------------------------------------------------
# 9. --scheduler: the timeout bounds the whole connection, whatever answers at the address

@pytest.fixture
def fake_server(request):
    """A TCP server on 127.0.0.1 that accepts and answers with garbage, an HTTP reply or
    nothing; closed after the test (its threads are daemons, bounded by a 30 s deadline)."""
    import socket
    import threading
    import time

    mode = request.param
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    srv.settimeout(0.2)
    stop = threading.Event()

    def talk(conn):
        with conn:
            try:
                conn.settimeout(1.0)
                if mode == "http":
                    try:
                        conn.recv(4096)
                    except OSError:
                        pass
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok")
                elif mode == "garbage":
                    conn.sendall(b"\xff\xfe\x00\x01" * 64 + b"not dask\n")
                stop.wait(30)
            except OSError:
                pass

    def serve():
        deadline = time.monotonic() + 30
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            threading.Thread(target=talk, args=(conn,), daemon=True).start()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield mode, f"127.0.0.1:{srv.getsockname()[1]}"
    stop.set()
    thread.join(5)
    srv.close()


@pytest.mark.slow
@pytest.mark.parametrize("command", ["calibrate", "batch"])
@pytest.mark.parametrize("fake_server", ["garbage", "http", "silent"], indirect=True)
def test_scheduler_address_held_by_something_else(fake_server, command, tmp_path, monkeypatch):
    import time

    pytest.importorskip("distributed")
    from sdec_cli.commands import executors

    mode, address = fake_server
    limit = 10.0
    if mode == "silent":  # says nothing: only the timeout ends it (shortened for the test)
        monkeypatch.setattr(executors, "CONNECT_TIMEOUT", 2.0)
        limit = 6.0
    before = listing(tmp_path)
    t0 = time.monotonic()
    what = ["--samples", "2"] if command == "calibrate" else ["--grid", "run.seed=1,2"]
    r = sdec([command, TINY] + what + ["--scheduler", address, "-o", tmp_path / "out"])
    elapsed = time.monotonic() - t0
    assert r.exit_code == 2, r.output
    assert f"--scheduler {address}" in r.output, r.output
    assert elapsed < limit, (elapsed, r.output)
    if mode == "silent":
        assert "no Dask scheduler answers there within 2 s" in r.output, r.output
    assert listing(tmp_path) == before


def test_a_batch_job_that_cannot_fit_is_refused_before_any_runs(tmp_path, monkeypatch):
    from sdec_cli import estimate

    monkeypatch.setattr(estimate, "available_memory", lambda: 1024.0 * 2**20)
    r = sdec(["batch", TINY, "--grid", "specimen.elements=300,2000000", "--set",
              "specimen.diameter=0.2", "--set", "specimen.height=0.2", "--workers", "1",
              "-o", tmp_path / "b", "--quiet"])
    assert r.exit_code == 2, r.output
    assert "job 2" in r.output and "more than the 1024 MiB available" in r.output, r.output
    assert not (tmp_path / "b").exists()
