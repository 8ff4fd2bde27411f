"""The performance line's split of the kernel time, checked against splits known in advance:
the sample leaves the run's state untouched, each of its passes gets only its own pairs, a
kernel whose cost is a known function of the links and contacts it is given comes out in those
proportions, and the loop's shares are the timed parts over the loop time (runner._shares)."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sdec_cli import kernel_shares
from sdec_cli.commands import runner
from sdec_cli.specimen.assembly import build_simulation
from sdec_cli.deck import load_deck

TINY = Path(__file__).resolve().parents[2] / "decks" / "tiny.toml"


# interaction range -> the tiny deck's pairs after 400 steps: contacts only (no pair is
# linked at gamma = 1), links only (every near pair linked), both
GAMMA = {"contacts": "1.0", "links": "1.4", "both": "1.05"}


@pytest.fixture(scope="module")
def sims():
    out = {}
    for kind, gamma in GAMMA.items():
        _, _, sim = build_simulation(load_deck(TINY, [f"material.interaction_range={gamma}",
                                                      "run.threads=1"]))
        sim.advance(400)
        nl, nc = len(sim.state.links.i), len(sim.state.contacts.i)
        assert (nl > 0, nc > 0) == {"contacts": (False, True), "links": (True, False),
                                    "both": (True, True)}[kind], (kind, nl, nc)
        out[kind] = sim
    return out


@pytest.fixture
def sim(sims):
    return sims["both"]


def _arrays(sim):
    st = sim.state
    return [a.copy() for a in (st.elements.pos, st.elements.vel, st.elements.force,
                               st.links.state, st.links.soft, st.links.fs, st.contacts.fs,
                               sim.acc, sim.bc.force)]


def test_the_sample_does_not_touch_the_state(sim):
    before = _arrays(sim)
    step = sim.state.clock.step
    split = kernel_shares.sample(sim, 1.0)
    for a, b in zip(before, _arrays(sim)):
        np.testing.assert_array_equal(a, b)
    assert sim.state.clock.step == step and split["steps"] >= kernel_shares.MIN_STEPS


@pytest.mark.parametrize("links, contacts", [(False, False), (True, False), (False, True)])
def test_each_pass_gets_only_its_own_pairs(sim, links, contacts):
    b, lk, c, g = kernel_shares._copies(sim, links, contacts)
    full_b, full_lk, full_c, full_g = sim.kernel_args()
    assert len(lk.i) == (len(full_lk.i) if links else 0)
    assert len(c.i) == (len(full_c.i) if contacts else 0)
    assert (g.links.any() == links) and (g.contacts.any() == contacts)
    assert len(g.link_pair) == (len(full_g.link_pair) if links else 0)
    assert len(g.contact_pair) == (len(full_g.contact_pair) if contacts else 0)
    for name in ("pos", "vel", "force", "leaf_force"):  # copies, not views
        assert not np.shares_memory(getattr(b, name), getattr(full_b, name)), name
    if links:
        assert not np.shares_memory(lk.fs, full_lk.fs)
    if contacts:
        assert not np.shares_memory(c.fs, full_c.fs)


def test_a_known_split_comes_out(sim, monkeypatch):
    """A kernel that takes a known time (on a clock of the test's) for the integration and
    for each link and contact it is given: the sample must find those proportions."""
    nl, nc = len(sim.state.links.i), len(sim.state.contacts.i)
    base = 1e-3  # s a step
    per_link, per_contact = base / nl, 0.75 * base / nc
    now = [0.0]

    def fake_advance(steps, dt, step, b, lk, c, g, law, bc, acc, threads):
        now[0] += steps * (base + per_link * len(lk.i) + per_contact * len(c.i))

    monkeypatch.setattr(kernel_shares.integrate, "advance", fake_advance)
    monkeypatch.setattr(kernel_shares, "time", SimpleNamespace(perf_counter=lambda: now[0]))
    split = kernel_shares.sample(sim, 1.0)
    got = [split["links"], split["contacts"], split["integration"]]
    assert got == pytest.approx([1.0 / 2.75, 0.75 / 2.75, 1.0 / 2.75], rel=1e-12)


@pytest.mark.parametrize("kind", ["contacts", "links"])
def test_a_specimen_with_one_kind_of_pair(sims, kind, monkeypatch):
    """The real kernel on a specimen with contacts only, or links only: the other kind's
    share is about nothing.  Each pass is the fastest of 7 of 1000 steps, the three passes
    taken in turn (a busy machine slows some of them, not the fastest of each)."""
    sim = sims[kind]
    sim.set_threads(1)
    passes = [(False, False), (True, False), (False, True)]
    best = dict.fromkeys(passes, float("inf"))
    for _ in range(7):
        for p in passes:
            best[p] = min(best[p], kernel_shares.seconds_alone(sim, 1000, *p))
    monkeypatch.setattr(kernel_shares, "seconds_alone",
                        lambda sim, steps, links, contacts: best[(links, contacts)])
    split = kernel_shares.sample(sim, 1.0)
    other = "links" if kind == "contacts" else "contacts"
    assert split[other] < 0.15 and split[kind] > 0.5, split


def test_the_steps_of_a_sample_and_too_short_runs(monkeypatch):
    calls = []

    def alone(sim, steps, links, contacts):
        calls.append((steps, links, contacts))
        return {(False, False): 1.0, (True, False): 4.0, (False, True): 0.5}[(links, contacts)]

    monkeypatch.setattr(kernel_shares, "seconds_alone", alone)
    fake = SimpleNamespace(step=1000)
    split = kernel_shares.sample(fake, 10.0)  # 0.3 % of 1000 steps: 3 steps
    assert split == {"links": 3.0 / 4.0, "contacts": 0.0, "integration": 1.0 / 4.0,
                     "steps": 3}  # the contacts faster than nothing: none, not negative
    assert [c[1:] for c in calls] == [(False, False), (True, False), (False, True)]
    assert kernel_shares.sample(SimpleNamespace(step=10**6), 1e3)["steps"] == \
        kernel_shares.MAX_STEPS  # 0.3 % of the steps made, at most MAX_STEPS
    assert kernel_shares.sample(SimpleNamespace(step=5), 10.0) == {}
    assert kernel_shares.sample(fake, 0.0) == {}


def test_the_loop_shares_are_the_timed_parts(monkeypatch):
    split = {"links": 0.5, "contacts": 0.3, "integration": 0.2, "steps": 7}
    fake = SimpleNamespace(rebuild_wall=1.0, sample_kernel_shares=lambda seconds: split)
    out = runner._shares(fake, {"loop_wall_s": 10.0, "kernel_wall_s": 6.0,
                                "output_wall_s": 2.0})
    want = {"links": 0.25, "contacts": 0.15, "integration": 0.1, "rebuilds": 0.1,
            "output": 0.2, "other": 0.2}
    for part, share in want.items():
        assert out[f"share_{part}"] == pytest.approx(share, abs=1e-12), part
    assert out["loop_wall_time_s"] == 10.0 and "by 7 steps" in out["shares_note"]
    assert runner._shares(fake, {"loop_wall_s": 0.0, "kernel_wall_s": 6.0}) == {}
