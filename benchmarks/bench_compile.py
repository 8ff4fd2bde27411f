"""Where the first compilation goes: one sdec command under numba's compile events.

    SDEC_CACHE=$(mktemp -d) PYTHONPATH=. python benchmarks/bench_compile.py run decks/tiny.toml -o /tmp/x

Runs the command (the arguments of ``sdec``) in this process and prints its wall time, then the
compile time of each function, its own share only (the time of the functions it compiled on
the way is theirs), largest first.  With an empty cache it shows which kernels a deck compiles
(the step kernel's variants, docs/architecture.md, "Kernel variants"); with a warm one, nothing.
"""
import collections
import sys
import time

from numba.core import event

own = collections.defaultdict(float)
open_ = []


class CompileTimes(event.Listener):
    def on_start(self, ev):
        d = ev.data.get("dispatcher")
        open_.append((d.py_func.__qualname__ if d is not None else "?", time.perf_counter()))

    def on_end(self, ev):
        name, t0 = open_.pop()
        took = time.perf_counter() - t0
        own[name] += took
        if open_:
            own[open_[-1][0]] -= took


event.register("numba:compile", CompileTimes())

from sdec_cli.cli import main  # noqa: E402  (after the listener: imports may compile)

t0 = time.perf_counter()
try:
    main(sys.argv[1:])
except SystemExit as e:
    print("exit", e.code)
print(f"total {time.perf_counter() - t0:.1f} s")
for name, s in sorted(own.items(), key=lambda kv: -kv[1])[:25]:
    print(f"{s:8.1f}  {name}")
