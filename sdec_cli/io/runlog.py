"""What a run tells: the log (run.log and the terminal), the provenance of every output, and
the signals a run honours between kernel calls.  Imports nothing of sdec's physics.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

from sdec_cli import __version__
from sdec_cli.errors import SdecError


def provenance(deck) -> dict:
    """What every output records: versions and seed."""
    import numba  # here, not at the top: the console script imports this module at once
    import numpy as np

    return {"sdec_version": __version__, "numpy_version": np.__version__,
            "numba_version": numba.__version__, "seed": deck.run.seed,
            "python_version": sys.version.split()[0]}


def prov_text(deck) -> str:
    return "written by sdec: " + ", ".join(f"{k} {v}" for k, v in provenance(deck).items())


PROGRESS_EVERY = 0.05  # without a tty, a progress line every this fraction of the run
PROGRESS_SECONDS = 5.0  # ... and at least every this many seconds (also when it does not move)
# the kernels' first compilation (packing and step), measured: a whole `sdec run decks/tiny.toml`
# with an empty cache 72-89 s on 2 cores (the paper's law, rotations blocked); a variant of the
# step kernel compiles on its first use (integrate.variant): the tail law +41 s, free rotations
# +130 s since their block pass (rotations.spin_link_leaves, 112 s of it) (benchmarks/results.md)
COMPILE_SECONDS = 90
_ETA = re.compile(r"ETA <= (\S+) s")


class RunLog:
    """Lines to run.log (always) and to the terminal (unless quiet); a progress bar on a tty,
    and without one (a batch job, a redirected stderr) a progress line every 5 % of the run.

    The step loop's bar text ends with the time left, extrapolated from the progress fraction
    ``f`` and the stepping time ``w`` so far: ``w (1 - f) / f``.  That is an estimate, not a
    bound, and is shown as ``ETA ~ N s``; the fraction of a line is read back from it as
    ``e / (e + ETA + 0.5 s)`` with ``e`` the time since the first bar of this process (the
    ETA comes rounded to the second; ``e`` also counts the writing, so the fraction is an
    estimate too, told as ``~N%``)."""

    def __init__(self, path: Path | None, quiet: bool):
        self.quiet = quiet
        self.file = open(path, "a", encoding="utf-8") if path else None
        self.tty = sys.stderr.isatty() and not quiet
        self._bar = False
        self._pending: list[str] = []  # lines logged before the run folder exists
        self._bar_start: float | None = None
        self._next_line = PROGRESS_EVERY
        self._last_line = 0.0

    def attach(self, path: Path) -> None:
        """Start writing to ``path``, with the lines logged so far."""
        self.file = open(path, "a", encoding="utf-8")
        for line in self._pending:
            self.file.write(line + "\n")
        self._pending.clear()
        self.file.flush()

    def __call__(self, text: str) -> None:
        self.file_only(text)
        if not self.quiet:
            self.clear_bar()
            print(text, file=sys.stderr)

    def result(self, text: str) -> None:
        """A result line: to run.log, and to stdout (so that `sdec run ... > out.txt` keeps the
        results while the progress stays on stderr) unless quiet."""
        self.file_only(text)
        if not self.quiet:
            self.clear_bar()
            print(text, file=sys.stdout, flush=True)

    def file_only(self, text: str) -> None:
        """A line for run.log only (the CLI shows errors itself)."""
        if self.file:
            self.file.write(text + "\n")
            self.file.flush()
        else:
            self._pending.append(text)

    def bar(self, text: str) -> None:
        now = time.monotonic()
        if self._bar_start is None:
            self._bar_start = self._last_line = now
        match = _ETA.search(text)
        eta = _number(match.group(1)) if match else math.nan
        if match:
            shown = f"ETA ~ {eta:.0f} s" if math.isfinite(eta) else "ETA ~ ? s"
            text = text[:match.start()] + shown + text[match.end():]
        if self.tty:
            print("\r" + text[:110].ljust(110), end="", file=sys.stderr, flush=True)
            self._bar = True
            return
        elapsed = now - self._bar_start
        stale = now - self._last_line >= PROGRESS_SECONDS
        if not (math.isfinite(eta) and elapsed + eta > 0):
            if stale:  # no fraction to tell: the step at least, so that the run is seen moving
                self._last_line = now
                self(f"progress ?: {' '.join(text.split())} (the stop criterion has not moved "
                     "yet)")
            return
        frac = elapsed / (elapsed + eta + 0.5)  # the ETA comes rounded to the second
        if frac >= self._next_line or stale:
            self._next_line = (math.floor(frac / PROGRESS_EVERY) + 1) * PROGRESS_EVERY
            self._last_line = now
            self(f"progress ~{frac:.0%}: {' '.join(text.split())}")

    def alive(self, step: int) -> None:
        """Between history rows: a line (no terminal) when nothing was told for
        PROGRESS_SECONDS, so that a long history interval is not a silence."""
        if self.tty or self._bar_start is None:
            return
        now = time.monotonic()
        if now - self._last_line >= PROGRESS_SECONDS:
            self._last_line = now
            self(f"progress: step {step} (between history rows)")

    def clear_bar(self) -> None:
        if self._bar:
            print("\r" + " " * 110 + "\r", end="", file=sys.stderr, flush=True)
            self._bar = False

    def close(self) -> None:
        self.clear_bar()
        if self.file:
            self.file.close()


def step_kernels_cached() -> bool:
    """Whether the step kernel is in numba's cache folder (``sdec_cli._jit`` sets it): if not,
    the first run compiles it (``COMPILE_SECONDS``), and says so before."""
    import numba

    folder = Path(numba.config.CACHE_DIR or "")
    try:
        return bool(numba.config.CACHE_DIR) and any(folder.rglob("integrate.advance_variant-*.nbi"))
    except OSError:
        return False


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


# A signal whose Python handler has not run after GRACE_S (the main thread inside one long
# kernel call or C call) ends the process; one whose handler has run gets ORDERLY_S to finish
# (the run loop's final checkpoint) before that.
GRACE_S = 1.5
ORDERLY_S = 10.0
_last = {"name": "", "handled": 0.0}
SEEN_SLACK_S = 0.5  # a handler that ran this long before the watchdog woke handled the signal
_watching: list[bool] = []  # non-empty while a command runs under stop_on_signals
_pipe: list[int] = []  # the write end of the watchdog's wakeup pipe


def _seen(signum) -> str:
    """Record that the main thread handles the signal ``signum``; returns its name."""
    name = signal.Signals(signum).name
    _last.update(name=name, handled=time.monotonic())
    return name


def last_signal() -> str:
    """The name of the last signal this process handled ("" if none)."""
    return _last["name"]


def _interrupt(signum, frame):
    _seen(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _stop_now(name: str) -> None:
    os.write(2, f"sdec: stopped by {name}\n".encode())
    os._exit(1)


def _watch(fd: int) -> None:
    while True:
        try:
            data = os.read(fd, 64)
        except OSError:
            return
        woke = time.monotonic()  # within milliseconds of the signal (the GIL's switch)
        for signum in data:
            if signum not in (signal.SIGINT, signal.SIGTERM) or not _watching:
                continue
            name = signal.Signals(signum).name
            time.sleep(GRACE_S)
            # not handled since it came (the handler may also have run just before we woke)
            if _watching and _last["handled"] < woke - SEEN_SLACK_S:
                _stop_now(name)
            time.sleep(max(0.0, _last["handled"] + ORDERLY_S - time.monotonic()))
            if _watching:
                _stop_now(name)


@contextlib.contextmanager
def stop_on_signals():
    """For a whole command (the console script): SIGTERM stops it as SIGINT does (a
    KeyboardInterrupt, so one message and exit 1, never the silent exit 143), and a thread ends
    the process with that message and exit 1 when the main thread cannot act on a signal soon
    (``GRACE_S``; the kernels release the GIL, so the thread runs beside them) or has not ended
    ``ORDERLY_S`` after it began to.  Main thread only; the handlers and the wakeup fd are put
    back on the way out, and the thread then ignores signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    if not _pipe:
        r, w = os.pipe()
        os.set_blocking(w, False)
        _pipe.append(w)
        threading.Thread(target=_watch, args=(r,), name="sdec-signals", daemon=True).start()
    old_fd = signal.set_wakeup_fd(_pipe[0], warn_on_full_buffer=False)
    _watching.append(True)
    try:
        yield
    finally:
        _watching.clear()
        signal.set_wakeup_fd(old_fd)
        for sig, handler in old.items():
            signal.signal(sig, handler)


class Signals:
    """SIGINT / SIGTERM set a flag that the step loop honours between kernel calls."""

    def __init__(self):
        self.received: str = ""
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread (e.g. a Dask worker): no handlers
                pass
        return self

    def _handle(self, signum, frame):
        self.received = _seen(signum)

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


class StopWhileBuilding(Signals):
    """SIGINT / SIGTERM while the specimen is packed and built (nothing written yet) stop the
    command at once with a message and exit 1, instead of dying silently.

    The handler raises wherever the main thread is, which may be inside numba compiling a
    kernel: there the exception passes through a C callback, is reported as "unraisable" and
    numba raises its own error instead, or carries on.  So the context also silences the
    unraisable report of its own error and, on the way out, turns whatever the signal caused
    (another error, or nothing) into the message."""

    def __enter__(self):
        self._hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        return super().__enter__()

    def _error(self):
        return SdecError(f"stopped by {self.received} while building the specimen; nothing "
                         "was written")

    def _handle(self, signum, frame):
        self.received = _seen(signum)
        raise self._error()

    def _unraisable(self, info) -> None:
        if not (self.received and isinstance(info.exc_value, SdecError)):
            self._hook(info)

    def __exit__(self, exc_type, exc, tb):
        super().__exit__(exc_type, exc, tb)
        sys.unraisablehook = self._hook
        # a signal whose error was swallowed (a C callback ignores it) or replaced still stops
        if self.received and not isinstance(exc, SdecError):
            raise self._error() from None
