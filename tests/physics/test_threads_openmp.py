"""An OpenMP setting that would give the step's team fewer threads than it asks for (a hang:
every thread of sdec_cli.kernels.team must run at once) is overridden or obeyed: a step in a process
of its own with that setting."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

STEP = """
import sys
sys.path[:0] = [{root!r}, {here!r}]
from test_engine import make_sim
sim = make_sim([[0, 0, 0], [0.1, 0, 0]], [1e-3, 1e-3], [0, 0])  # run.threads = 0
sim.advance(10)
print(sim.threads, sim.step)
"""


@pytest.mark.slow
@pytest.mark.parametrize("env, threads", [({"OMP_DYNAMIC": "true"}, "2"),
                                          ({"OMP_THREAD_LIMIT": "1"}, "1")])
def test_openmp_settings_that_shrink_the_team_do_not_hang_the_step(env, threads):
    root = Path(__file__).resolve().parents[2]
    code = STEP.format(root=str(root), here=str(root / "tests" / "physics"))
    env = dict(os.environ, NUMBA_NUM_THREADS="2", **env)
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=env, timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{env}: the step hangs")
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == [threads, "10"]
