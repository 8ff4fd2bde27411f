"""How long `sdec run` takes to act on SIGTERM and SIGINT, on a busy machine.

    python benchmarks/bench_signals.py [--threads 2] [--burners N] [--repeat 3] [--after 3]
                                       [--history-every 100]

Runs `sdec run decks/compression.toml --set run.threads=T` (no snapshots, no stop before the
signal) in a fresh process beside N CPU-bound processes (`while True: pass`; default one per
core, 0 for a quiet machine), waits until the step loop has written its first history row, then
``--after`` seconds more, sends the signal and times the wall seconds until the process has
exited.  The CLI runs with time stamps around each kernel call, the signal handler and the
checkpoint, so the delay is split into the rest of the kernel call (Python runs the handler
only when the call returns), the checkpoint, the end of the command and the interpreter's exit.
``--history-every 1000000`` makes every call as long as the loop allows
(``loop.MAX_CALL_SECONDS``).  Each run must stop with exit 1, say "stopped by SIG..." and leave
state.h5.  Target (issue 16): within 2 s whatever the load and thread count."""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from _common import ROOT, load_average, record  # noqa: E402

TARGET_S = 2.0


def history_rows(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            return f.read().count(b"\n")
    except OSError:
        return 0


# the CLI, with time stamps (wall clock, to stderr) around each kernel call, the signal handler
# and the checkpoint: where the seconds between the signal and the exit go
TRACED = """
import sys, time
from sdec_cli import simulation
from sdec_cli.commands import runner
from sdec_cli.io import runlog
from sdec_cli.cli import main

def stamp(*what):
    sys.stderr.write("TRACE " + " ".join(map(str, what)) + f" {time.time():.4f}\\n")
    sys.stderr.flush()

advance = simulation.Simulation.advance
def traced_advance(self, n):
    t = time.time()
    advance(self, n)
    stamp("call", n, f"{time.time() - t:.4f}")
simulation.Simulation.advance = traced_advance

handle = runlog.Signals._handle
def traced_handle(self, signum, frame):
    stamp("handler")
    handle(self, signum, frame)
runlog.Signals._handle = traced_handle

checkpoint = runner.checkpoint
def traced_checkpoint(*a, **k):
    stamp("checkpoint-start")
    checkpoint(*a, **k)
    stamp("checkpoint-end")
runner.checkpoint = traced_checkpoint
try:
    main(sys.argv[1:])
finally:
    stamp("exit")
"""


def one(sig: signal.Signals, threads: int, after: float, folder: Path,
        history_every: int) -> dict:
    """Start a run, signal it once it steps, return the timings (s)."""
    out = folder / f"run-{sig.name}-{time.monotonic_ns()}"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-c", TRACED, "run", str(ROOT / "decks" / "compression.toml"),
           "-o", str(out), "--quiet", "--set", f"run.threads={threads}",
           "--set", "loading.stop_strain=1", "--set", "loading.stop_post_peak=0",
           "--set", "run.max_steps=100000000", "--set", f"output.history_every={history_every}",
           "--set", "output.snapshot_every=0"]
    t_start = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    while history_rows(out / "history.csv") < 2:  # the header and the first row
        if p.poll() is not None:
            raise RuntimeError(f"the run ended before stepping: {p.communicate()}")
        time.sleep(0.02)
    stepping = time.perf_counter()
    time.sleep(after)
    sent = time.time()
    t0 = time.perf_counter()
    p.send_signal(sig)
    text, trace = p.communicate(timeout=1200)
    acted = time.perf_counter() - t0
    gone = time.time()
    marks: dict[str, float] = {}
    calls = []  # (steps, seconds, end time)
    for line in trace.splitlines():
        w = line.split()
        if not w or w[0] != "TRACE":
            continue
        if w[1] == "call":
            calls.append((int(w[2]), float(w[3]), float(w[4])))
        else:
            marks.setdefault(w[1], float(w[-1]))
    handler = marks.get("handler", float("nan"))
    ends_after = [c for c in calls if c[2] >= handler]
    last = ends_after[0] if ends_after else (0, float("nan"), float("nan"))
    ck0 = next((float(line.split()[-1]) for line in trace.splitlines()
                if line.startswith("TRACE checkpoint-start") and float(line.split()[-1])
                >= handler), float("nan"))
    ck1 = next((float(line.split()[-1]) for line in trace.splitlines()
                if line.startswith("TRACE checkpoint-end") and float(line.split()[-1])
                >= ck0), float("nan"))
    return {"signal": sig.name, "to stepping s": stepping - t_start, "act s": acted,
            "handler s": handler - sent, "call left s": last[2] - handler,
            "call s": last[1], "call steps": last[0],
            "longest call s": max((c[1] for c in calls), default=float("nan")),
            "checkpoint s": ck1 - ck0, "to main's end s": marks.get("exit", math.nan) - ck1,
            "teardown s": gone - marks.get("exit", math.nan),
            "exit": p.returncode, "message": f"stopped by {sig.name}" in text + trace,
            "state.h5": (out / "state.h5").is_file()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--burners", type=int, default=os.cpu_count() or 1,
                    help="CPU-bound processes beside the run (default: one per core)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--after", type=float, default=3.0,
                    help="seconds of stepping before the signal")
    ap.add_argument("--history-every", type=int, default=100,
                    help="output.history_every (the deck's 100; 10**6: calls as long as the loop "
                         "allows, loop.MAX_CALL_SECONDS)")
    args = ap.parse_args()
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
               for _ in range(args.burners)]
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.repeat):
                for sig in (signal.SIGTERM, signal.SIGINT):
                    load = load_average()
                    r = one(sig, args.threads, args.after, Path(tmp), args.history_every)
                    ok = (r["act s"] <= TARGET_S and r["exit"] == 1 and r["message"]
                          and r["state.h5"])
                    rows.append([r["signal"], args.threads, args.burners, load,
                                 r["act s"], r["handler s"], r["call s"],
                                 r["call steps"], r["longest call s"], r["checkpoint s"],
                                 r["to main's end s"], r["teardown s"], r["exit"],
                                 "yes" if r["message"] and r["state.h5"] else "NO",
                                 "yes" if ok else "NO"])
                    print(rows[-1], flush=True)
    finally:
        for p in burners:
            p.kill()
            p.wait()
    record("Signals under load (bench_signals.py)",
           ["signal", "threads", "burners", "load average", "signal to exit s",
            "to the handler (rest of the call) s", "that call s", "its steps", "longest call s",
            "checkpoint s", "then to main's end s", "interpreter exit s", "exit code", "message + state.h5",
            f"within {TARGET_S:g} s"],
           rows, note=f"decks/compression.toml, output.history_every = {args.history_every}, "
           f"signal after {args.after:g} s of stepping")


if __name__ == "__main__":
    main()
