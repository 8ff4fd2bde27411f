"""[kernels] A barrier for a team of threads that stays inside one parallel loop for many steps.

numba's ``prange`` forks and joins the OpenMP team at every parallel loop.  A step of a small
specimen lasts 0.1-1 ms, so a thread that waits between two loops must either spin (and then
steals the core from other processes on a busy machine) or sleep (and then takes a large part of
a step to wake: benchmarks/results.md, "Threads").  :func:`sdec_cli.kernels.integrate.advance` instead
opens one ``prange`` over the threads for a whole kernel call, and its threads meet at
:func:`barrier` between the phases of a step: a thread that arrives first spins briefly and then
gives its core away (``sched_yield``) until the others arrive, so a quiet machine pays a few
atomic operations per phase and a busy one gets the core back at once.

The barrier is a monotone counter: every thread adds 1 at each meeting and waits until the
counter reaches ``meetings * threads``.  The atomic add has sequentially consistent order and the
loads acquire order, so what a thread wrote before it arrived is visible to every thread after
the meeting.  It needs every thread of the team running at the same time: one ``prange``
iteration per thread, never more iterations than ``numba.get_num_threads()``.

Imports numba, llvmlite and ctypes only.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform
import sys

from llvmlite import binding as llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from sdec_cli._jit import njit_inline

# spins before a waiting thread starts yielding its core (each spin one atomic load, a few ns):
# long enough for the imbalance of two threads on a quiet machine, short against a time slice
SPIN = 200

YIELD_SYMBOL = "sdec_team_yield"

# how the team measures its own waiting: the x86-64 time-stamp counter (``rdtsc``, constant rate
# on every core of a current x86 CPU); elsewhere no clock, and waits count as 0
X86 = platform.machine().lower() in ("x86_64", "amd64")


def _register_yield() -> None:
    """Make ``sdec_team_yield`` (the OS's "give the core away" call) known to the JIT linker,
    by address, so compiled and cached kernels find it by name on every platform."""
    if sys.platform == "win32":
        fn = ctypes.windll.kernel32.SwitchToThread  # type: ignore[attr-defined]
    else:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
        fn = libc.sched_yield
    llvm.add_symbol(YIELD_SYMBOL, ctypes.cast(fn, ctypes.c_void_p).value)


_register_yield()


def _item_pointer(context, builder, aryty, ary_value, index):
    ary = context.make_array(aryty)(context, builder, ary_value)
    return cgutils.get_item_pointer(context, builder, aryty, ary, [index])


@intrinsic
def atomic_add(typingctx, arr, idx, val):
    """``arr[idx] += val`` as one atomic operation (sequentially consistent); returns the old
    value.  ``arr``: a 1-d int64 array."""
    sig = types.int64(arr, idx, val)

    def codegen(context, builder, signature, args):
        ptr = _item_pointer(context, builder, signature.args[0], args[0], args[1])
        inc = context.cast(builder, args[2], signature.args[2], types.int64)
        return builder.atomic_rmw("add", ptr, inc, "seq_cst")

    return sig, codegen


@intrinsic
def atomic_load(typingctx, arr, idx):
    """``arr[idx]`` read with acquire order (never cached in a register by the compiler)."""
    sig = types.int64(arr, idx)

    def codegen(context, builder, signature, args):
        ptr = _item_pointer(context, builder, signature.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "acquire", 8)

    return sig, codegen


@intrinsic
def yield_core(typingctx):
    """Let the OS run another thread on this core (sched_yield, SwitchToThread on Windows)."""
    sig = types.int32()

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(32), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, YIELD_SYMBOL)
        return builder.call(fn, [])

    return sig, codegen


@intrinsic
def cycles(typingctx):
    """The time-stamp counter (x86-64 ``rdtsc``); 0 elsewhere."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        if not X86:
            return ir.Constant(ir.IntType(64), 0)
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])

    return sig, codegen


@njit_inline
def barrier(counter, meeting, threads):
    """Meeting number ``meeting`` (1, 2, ...) of ``threads`` threads on ``counter[0]``
    (int64, 0 before the first meeting): returns when all have arrived, with the time this
    thread waited (:func:`cycles`)."""
    t0 = cycles()
    atomic_add(counter, 0, 1)
    target = meeting * threads
    k = 0
    while atomic_load(counter, 0) < target:
        k += 1
        if k > SPIN:
            yield_core()
    return cycles() - t0
