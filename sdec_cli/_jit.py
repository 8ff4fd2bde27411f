"""The one place numba flags are set.

Every kernel module decorates with :data:`njit` (serial) or :data:`pjit` (parallel) from here,
so caching and fastmath policy are decided once.  ``fastmath`` stays off: the results must be
bit-identical for the same deck and seed, and reassociation would break that.
"""

import numba

njit = numba.njit(cache=True, nogil=True, error_model="numpy")
pjit = numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
prange = numba.prange
# loop bodies with many array arguments: inlined at numba IR level, otherwise every call passes
# each array's whole descriptor and costs more than the physics it computes
njit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

# run.threads = 0 uses one thread below this many links and all cores above.  Two threads are
# faster on a quiet machine (2000 elements, 11 800 links: 37-41 M link-updates/s against 25 M on
# one), but numba's OpenMP threads spin while they wait: on a machine busy with other runs
# (make -j, Dask workers, a second user) the same run fell to 0.6 M/s.  So parallel stepping is
# opt-in (run.threads = 2) below this size, where a run takes minutes anyway.
AUTO_PARALLEL_LINKS = 200_000


def use_threads(requested: int, links: int) -> int:
    """Set the numba thread count for the kernels; 0 chooses by problem size. Returns it."""
    available = numba.config.NUMBA_NUM_THREADS
    if requested <= 0:
        requested = available if links >= AUTO_PARALLEL_LINKS else 1
    k = max(1, min(int(requested), available))
    numba.set_num_threads(k)
    return k
