"""The parallel step equals the serial one bit for bit (no race, no reordered sums:
sdec_cli.partition), and the same deck gives the same result twice."""

from pathlib import Path

import numba

from sdec_cli import integrate
import pytest

from sdec_cli.deck import load_deck
from sdec_cli.runner import simulate

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
def test_one_and_two_threads_give_identical_histories():
    runs = {}
    for k in (1, 2, 2):
        deck = load_deck(ROOT / "decks" / "tiny.toml", [f"run.threads={k}",
                                                        "loading.stop_strain=0.002"])
        s = simulate(deck)
        assert s["run"]["threads"] == k
        runs.setdefault(k, []).append(s["history"])
    assert runs[1][0] == runs[2][0]  # serial == parallel, exactly
    assert runs[2][0] == runs[2][1]  # parallel is repeatable
    assert runs[1][0][-1]["links_broken"] > 0  # the run did break links (a real test)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 threads")
def test_one_and_two_threads_give_the_same_bits_in_every_branch():
    """One thread runs the pair groups in turn, two run the groups of a level side by side:
    the same state after links softened and broke, broken links touched again and never-linked
    pairs collided."""
    import numpy as np

    from test_engine import make_sim  # pytest puts this folder on sys.path (prepend mode)

    def run(threads):
        rng = np.random.default_rng(5)
        n = 200
        r = rng.uniform(0.3e-3, 0.9e-3, n)
        pos = rng.uniform(0, 0.01, (n, 3))
        sim = make_sim(pos, r, np.zeros(n), material={"interaction_range": 1.0,
                                                      "tensile_strength": 3e7,
                                                      "cohesion": 6e7})
        sim.state.elements.vel[:] = rng.standard_normal((n, 3)) * 2.0
        numba.set_num_threads(threads)
        try:
            touched = 0
            for _ in range(40):
                sim.advance(50)
                touched = max(touched, int(sim.acc[integrate.TOUCHING]))
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        return sim, touched

    (one, touched), (two, _) = run(1), run(2)
    states = np.bincount(one.state.links.state, minlength=3)
    assert touched > 0 and np.all(states > 0), (touched, states)  # every branch ran
    a, b = one.state_arrays(), two.state_arrays()
    for key in a:
        if key.startswith("contacts/") and a[key].shape != b[key].shape:
            raise AssertionError(f"{key}: {a[key].shape} != {b[key].shape}")
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
