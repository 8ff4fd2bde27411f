"""The same bits with the machine-specific code paths of numpy and of the C library switched
off: what an older or another x86-64 CPU would run, emulated on this one.

A child process runs two golden cases (Weibull strengths, fracture-energy softening, gauge
control; the Hopkinson bar) and builds the Fuller packing of tests/physics/test_packing_bits.py
with numpy's SIMD dispatch limited to its baseline (``NPY_DISABLE_CPU_FEATURES``) and glibc's
FMA / AVX2 variants of its maths masked (``GLIBC_TUNABLES``; they differ from the SSE2 ones in
the last bit of about 1 call in 1000).  The kernels' compilation target is pinned
(``sdec_cli._jit``), so the child reuses the compiled kernels; ``benchmarks/bench_cross_cpu.py``
varies that target too (a recompilation each).  Bits equal to ``golden.json`` and to the
recorded packing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from golden import GOLDEN, machine  # noqa: E402

sys.path.insert(0, str(ROOT / "tests" / "physics"))

CASES = ["fracture-tension-gauge", "hopkinson"]
CHILD = r"""
import json, sys
ROOT = __ROOT__
sys.path[:0] = [ROOT, ROOT + "/tests/regression", ROOT + "/tests/physics"]
import golden, test_packing_bits as pb
out = {}
for name, deck, over in golden.CASES:
    if name in __NAMES__:
        hist, _ = golden.run_case(deck, over)
        out[name] = golden.digest(hist)
out["fuller"] = list(pb.digest(pb.build("fuller")))
print(json.dumps(out))
"""
MASKS = {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
         "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-AVX512F"}


@pytest.mark.slow
def test_same_bits_without_the_cpu_specific_paths(tmp_path):
    data = json.loads(GOLDEN.read_text())
    if machine() != data["machine"]:
        pytest.skip(f"recorded with {data['machine']}, this is {machine()}")
    env = dict(os.environ, **MASKS)
    env["SDEC_CACHE"] = str(tmp_path)  # packings built afresh ...
    kernels = os.environ.get("NUMBA_CACHE_DIR")
    if not kernels:  # ... with the compiled kernels of this session
        from sdec_cli import _jit
        env["NUMBA_CACHE_DIR"] = str(_jit.numba.config.CACHE_DIR)
    code = CHILD.replace("__ROOT__", repr(str(ROOT))).replace("__NAMES__", repr(CASES))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    for name in CASES:
        assert got[name] == data["cases"][name]["sha256"], name
    from test_packing_bits import RECORDED
    assert tuple(got["fuller"]) == RECORDED["fuller"]
