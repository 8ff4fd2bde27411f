"""run.threads: 0 uses every core numba sees, a count is capped at it (no size rule).  The
OpenMP settings that would shrink the step's team: tests/physics/test_threads_openmp.py."""

import numba

from sdec_cli._jit import use_threads


def test_zero_means_every_core_and_a_count_is_capped():
    n = numba.config.NUMBA_NUM_THREADS
    try:
        assert use_threads(0) == n and numba.get_num_threads() == n
        assert use_threads(1) == 1 and numba.get_num_threads() == 1
        assert use_threads(n + 5) == n
    finally:
        numba.set_num_threads(n)
