"""The one place numba flags are set.

Every kernel module decorates with :data:`njit` (serial) or :data:`pjit` (parallel) from here,
so caching, the cache folder and fastmath policy are decided once.  ``fastmath`` stays off: the
results must be bit-identical for the same deck and seed, and reassociation would break that.
"""

import hashlib
import os
from pathlib import Path

import numba


def cache_base() -> Path:
    """Where sdec caches packings and compiled kernels: ``$SDEC_CACHE`` or ``~/.cache/sdec``."""
    base = os.environ.get("SDEC_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "sdec")
    return Path(base)


def _kernel_cache_dir() -> Path:
    """A numba cache folder keyed by the source of every kernel module and numba's version.

    numba checks only the time stamp of the file that defines a cached function (not the
    flags, not the files of what it inlines), so a kernel that inlines a law from another
    module would keep running the old law after an edit; a folder per source hash (kernel
    modules and this file) makes every such edit recompile.  Old folders are left behind.
    Unwritable: numba falls back to its own locations.
    """
    h = hashlib.sha256(numba.__version__.encode())
    here = Path(__file__).resolve()
    for f in sorted(here.parent.rglob("*.py")):
        text = f.read_bytes()
        # modules that define kernels or whose functions kernels compile, and this one (the flags)
        if f == here or b"\n@njit" in text or b"\n@pjit" in text or b"\nNUMBA_SOURCE = True" in text:
            h.update(f.name.encode() + b"\0" + text)
    return cache_base() / "numba" / h.hexdigest()[:16]


# How long an OpenMP thread spins before it sleeps.  The step kernel opens one parallel loop per
# call (its threads then meet at sdec_cli.kernels.team's barrier, which spins briefly and yields the
# core), so OpenMP's own waiting happens only between calls and around the small loops of the
# other kernels.  libgomp's default spin (300 000) made threads that wait between parallel loops
# steal the cores of other processes (0.04-0.8x with runs beside, benchmarks/results.md,
# "Threads"); GOMP_SPINCOUNT=1000 lets them sleep at once.  A user's own setting wins.
if not (os.environ.get("GOMP_SPINCOUNT") or os.environ.get("OMP_WAIT_POLICY")):
    os.environ["GOMP_SPINCOUNT"] = "1000"
# The step kernel's team (sdec_cli.kernels.team) needs every thread it asks for running at once: an
# OpenMP runtime that hands out fewer leaves its first meeting waiting forever (measured: a hang
# with OMP_DYNAMIC=true, which libgomp applies from the load average, and with
# OMP_THREAD_LIMIT=1 on 2 threads).  So dynamic adjustment is off, whatever the user set, and
# use_threads never asks for more than OMP_THREAD_LIMIT.
os.environ["OMP_DYNAMIC"] = "false"
# TBB is never chosen (slower and hangs at exit on some machines): OpenMP, else workqueue.
if not os.environ.get("NUMBA_THREADING_LAYER"):
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # tbb: never reached

# The same bits on every x86-64 CPU: ``fastmath`` is off, so LLVM never reassociates,
# contracts into FMA or approximates, and the instruction set is capped at AVX2 (x86-64-v3):
# no AVX-512 code path, whatever the host.  The host's own CPU name is kept for its
# instruction scheduling (the pinned generic x86-64-v3 cost 2-5 % of the step on Zen 3), which
# does not change results; a host without AVX2 and FMA gets baseline x86-64.  The golden tier
# gives the same bits with the kernels compiled for x86-64, haswell, znver3 and this default
# (benchmarks/bench_cross_cpu.py; docs/architecture.md, "Determinism").  numba's Intel SVML
# vector maths (CPU-dispatched) is kept off by sdec_cli/__init__.py.  A user's NUMBA_CPU_NAME
# wins (for that comparison).
PORTABLE_TARGET = ("bmi", "bmi2", "avx", "avx2", "fma", "f16c", "lzcnt", "movbe")
_ABOVE_TARGET = ("avx512", "amx", "avx10", "evex512")


def _compilation_target() -> tuple[str, str]:
    """(CPU name, feature string) for numba: the host's name with its features capped."""
    try:
        import llvmlite.binding as ll

        host = ll.get_host_cpu_features()
        name = ll.get_host_cpu_name()
    except Exception:  # no feature query on this platform: the baseline is safe
        return "x86-64", ""
    if not all(host.get(f, False) for f in PORTABLE_TARGET):
        return "x86-64", ""
    feats = ",".join(("-" if k.startswith(_ABOVE_TARGET) or not v else "+") + k
                     for k, v in sorted(host.items()))
    return name, feats


if not os.environ.get("NUMBA_CPU_NAME"):
    numba.config.CPU_NAME, numba.config.CPU_FEATURES = _compilation_target()

if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(_kernel_cache_dir())

njit = numba.njit(cache=True, nogil=True, error_model="numpy")
pjit = numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
prange = numba.prange
# loops over pairs called from a parallel loop: no allocation inside, so no reference counting
# (with it, every array access in the inlined bodies pays atomic increments and decrements)
njit_loop = numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
# loop bodies with many array arguments: inlined at numba IR level, otherwise every call passes
# each array's whole descriptor and costs more than the physics it computes
njit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

# run.threads = 0 uses every core numba sees (NUMBA_NUM_THREADS, by default the CPU count), and
# the run loop's governor (sdec_cli.governor) moves to one thread while that is faster (a busy
# machine).  Several runs side by side (calibrate, batch, make -j) set run.threads = 1 themselves.


def use_threads(requested: int) -> int:
    """Set the numba thread count for the kernels (0: every core); returns the count used."""
    available = numba.config.NUMBA_NUM_THREADS
    limit = os.environ.get("OMP_THREAD_LIMIT", "").strip()
    if limit.isdigit() and int(limit) > 0:
        available = min(available, int(limit))
    k = available if requested <= 0 else max(1, min(int(requested), available))
    numba.set_num_threads(k)
    return k
