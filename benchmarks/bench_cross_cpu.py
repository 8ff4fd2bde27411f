"""The golden tier with the kernels compiled for several CPU targets, and with the machine-
specific paths of numpy and of the C library masked: the same bits in every configuration?

    python benchmarks/bench_cross_cpu.py [--targets default,x86-64,haswell,znver3] [--masked]
                                         [--cases tiny-compression,fracture-tension-gauge]

Each configuration is a child process with a fresh kernel cache (so a recompilation, 1-3 min)
and a fresh packing cache; it runs the golden cases (tests/regression/golden.py) and the
result is compared with golden.json's SHA-256 of each history.  ``default`` is sdec's pinned
target (sdec_cli/_jit.py); a target this CPU cannot execute (AVX-512 on a machine without it)
is skipped.  ``--masked`` also limits numpy's dispatch to its baseline and masks glibc's FMA /
AVX2 variants (what tests/regression/test_cross_cpu.py does with the pinned target only).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "regression"))

from _common import record  # noqa: E402
from golden import CASES, GOLDEN  # noqa: E402

MASKS = {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
         "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-AVX512F"}
NEEDS = {"skylake-avx512": "avx512f", "icelake-server": "avx512f", "znver4": "avx512f",
         "haswell": "avx2", "znver3": "avx2", "x86-64-v3": "avx2"}
CHILD = r"""
import json, sys
ROOT = __ROOT__
sys.path[:0] = [ROOT, ROOT + "/tests/regression"]
import golden
out = {}
for name, deck, over in golden.CASES:
    if name in __NAMES__:
        hist, _ = golden.run_case(deck, over)
        out[name] = golden.digest(hist)
print(json.dumps(out))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", default="default,x86-64,haswell,znver3")
    ap.add_argument("--cases", default=",".join(c[0] for c in CASES))
    ap.add_argument("--masked", action="store_true")
    a = ap.parse_args()
    import llvmlite.binding as ll

    host = ll.get_host_cpu_features()
    names = a.cases.split(",")
    gold = json.loads(GOLDEN.read_text())["cases"]
    rows = []
    for target in a.targets.split(","):
        need = NEEDS.get(target)
        if need and not host.get(need, False):
            rows.append([target, "skipped: this CPU has no " + need, "", ""])
            continue
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, SDEC_CACHE=tmp)
            env.pop("NUMBA_CACHE_DIR", None)
            if target != "default":
                env["NUMBA_CPU_NAME"] = target
                env["NUMBA_CPU_FEATURES"] = ""
            if a.masked:
                env.update(MASKS)
            code = CHILD.replace("__ROOT__", repr(str(ROOT))).replace("__NAMES__", repr(names))
            t0 = time.time()
            done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                  text=True)
            wall = time.time() - t0
        if done.returncode:
            rows.append([target, "failed: " + done.stderr.strip().splitlines()[-1], "", wall])
            continue
        got = json.loads(done.stdout.strip().splitlines()[-1])
        same = [n for n in names if got[n] == gold[n]["sha256"]]
        rows.append([target, f"{len(same)}/{len(names)} cases to the bit",
                     ", ".join(n for n in names if n not in same) or "-", wall])
    record("Golden tier across compilation targets" + (" (numpy, glibc masked)" if a.masked else ""),
           ["kernels compiled for", "result", "cases that differ", "wall s"], rows)


if __name__ == "__main__":
    main()
