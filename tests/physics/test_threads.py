"""The parallel step equals the serial one bit for bit (no race, no reordered sums), and the
same deck gives the same result twice."""

from pathlib import Path

import numba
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
