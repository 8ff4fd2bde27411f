"""The performance line's shares: the sample of links / contacts / integration leaves the run's
state untouched, and the shares of a run add up to the loop time."""

from pathlib import Path

import numpy as np

from sdec_cli import kernel_shares
from sdec_cli.assembly import build_simulation
from sdec_cli.deck import load_deck
from sdec_cli.runner import simulate

TINY = Path(__file__).resolve().parents[2] / "decks" / "tiny.toml"


def test_the_sample_does_not_touch_the_state():
    deck = load_deck(TINY, [])
    _, _, sim = build_simulation(deck)
    sim.advance(400)
    st = sim.state
    before = [a.copy() for a in (st.elements.pos, st.elements.vel, st.elements.force,
                                 st.links.state, st.links.soft, st.links.fs, st.contacts.fs,
                                 sim.acc, sim.bc.force)]
    split = kernel_shares.sample(sim, 1.0)
    after = [st.elements.pos, st.elements.vel, st.elements.force, st.links.state,
             st.links.soft, st.links.fs, st.contacts.fs, sim.acc, sim.bc.force]
    for a, b in zip(before, after):
        np.testing.assert_array_equal(a, b)
    assert split["steps"] >= kernel_shares.MIN_STEPS
    assert abs(split["links"] + split["contacts"] + split["integration"] - 1.0) < 1e-12
    assert all(0.0 <= split[k] <= 1.0 for k in ("links", "contacts", "integration"))


def test_the_shares_of_a_run_add_up():
    run = simulate(load_deck(TINY, ["loading.stop_strain=0.001"]))["run"]
    parts = [run[f"share_{p}"] for p in ("links", "contacts", "integration", "rebuilds",
                                         "output", "other")]
    assert all(0.0 <= p <= 1.0 for p in parts)
    assert abs(sum(parts) - 1.0) < 1e-9
    assert run["loop_wall_time_s"] > 0 and "sampled" in run["shares_note"]
