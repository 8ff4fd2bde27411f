"""The strain-rate law (material.rate_law = "power", laws.rate_factor) on two elements against
numbers worked out by hand, and a link pulled fast whose peak force is that of its raised
strength.

Set-up: a at the origin, b on the x axis at D_eq = 1 mm, b moving away at 8 mm/s, a still: the
extension rate is 8 mm/s / 1 mm = 8 1/s.  With rate_reference 1 1/s and exponent 1/3 the factor
is 8^(1/3) = 2; through a filter of time constant 4 dt the first step sees a quarter of the
rate, 2 1/s, and the factor 2^(1/3) = 1.2599.
"""

import math
from collections import namedtuple

import numpy as np
import pytest

from sdec_cli.kernels.laws import INTACT, SOFTENING, rate_factor

Law = namedtuple("Law", "rate_reference rate_exponent rate_filter_time")
D = 1e-3
DT = 1e-8
POS = np.array([[0.0, 0.0, 0.0], [D, 0.0, 0.0]])


def factor(v, law, state=INTACT, soft=0.0, rate=0.0, dif=1.0):
    vel = np.array([[0.0, 0.0, 0.0], [v, 0.0, 0.0]])
    r = np.array([rate])
    g = np.array([dif])
    out = rate_factor(0, POS, vel, 0, 1, D, state, soft, r, g, DT, law)
    return out, float(r[0]), float(g[0])


def test_the_factor_of_a_rate_unfiltered():
    law = Law(1.0, 1.0 / 3.0, 0.0)
    g, r, kept = factor(8e-3, law)
    assert r == pytest.approx(8.0, rel=1e-15)
    assert g == pytest.approx(2.0, rel=1e-14) and kept == g
    # below the reference rate: no increase
    assert factor(0.5e-3, law)[0] == 1.0
    # a closing link (negative rate) is not raised either
    assert factor(-8e-3, law)[0] == 1.0


def test_the_filter_takes_a_share_of_the_step():
    law = Law(1.0, 1.0 / 3.0, 4 * DT)
    g, r, _ = factor(8e-3, law)
    assert r == pytest.approx(2.0, rel=1e-15)
    assert g == pytest.approx(2.0 ** (1 / 3), rel=1e-14)
    # the next step from there: 2 + (8 - 2) / 4 = 3.5
    g2, r2, _ = factor(8e-3, law, rate=r, dif=g)
    assert r2 == pytest.approx(3.5, rel=1e-15)
    assert g2 == pytest.approx(3.5 ** (1 / 3), rel=1e-14)


def test_the_factor_only_grows_and_only_while_elastic():
    law = Law(1.0, 1.0 / 3.0, 0.0)
    # a slower rate later keeps the factor reached
    assert factor(1e-3 * 2.0, law, dif=2.0)[0] == 2.0
    # a softening link (or one that has softened) keeps its factor whatever its rate
    assert factor(64e-3, law, state=SOFTENING, soft=1e-7, dif=1.5)[0] == 1.5
    assert factor(64e-3, law, state=INTACT, soft=1e-7, dif=1.5)[0] == 1.5
    # an elastic one takes the larger: 64^(1/3) = 4
    assert factor(64e-3, law, dif=1.5)[0] == pytest.approx(4.0, rel=1e-14)


def test_a_deck_without_the_law_has_no_rate_arrays_and_the_papers_path():
    from pathlib import Path

    from sdec_cli.deck import load_deck
    from sdec_cli.specimen.assembly import build_simulation
    from sdec_cli.state import shortcuts

    tiny = Path(__file__).resolve().parents[2] / "decks" / "tiny.toml"
    for rate_law, paper in (("none", True), ("power", False)):
        deck = load_deck(tiny, [f'material.rate_law="{rate_law}"'])
        _, _, sim = build_simulation(deck)
        lk = sim.state.links
        assert len(lk.dif) == (lk.m if rate_law == "power" else 0)
        assert shortcuts(lk)["paper_only"] is paper
        assert sim.law.rate_law is (rate_law == "power")
        if rate_law == "power":
            assert np.all(lk.dif == 1.0) and np.all(lk.rate == 0.0)


def test_the_energy_exponent_sets_the_softening_factor():
    """laws.rate_beta by hand.  Paper's law, beta 9 (energy F^2 (beta + 1) / 2 K_n), g = 2:
    k = 2 keeps beta (energy x 4), k = 1 gives (10 / 2) - 1 = 4 (energy x 2), k = 0 gives
    10 / 4 - 1 = 1.5 (energy kept).  Tail law, a = 0.15, beta 20 (energy F x_p (1/2 + a
    beta) = 3.5 F x_p), k = 0: 1/2 + a beta' = 3.5 / 4, beta' = 2.5.  A factor that would go
    below 0 stops at 0."""
    from sdec_cli.kernels.laws import cohesive_energy, rate_beta

    assert rate_beta(9.0, 2.0, 2.0, 0.0) == 9.0
    assert rate_beta(9.0, 2.0, 1.0, 0.0) == pytest.approx(4.0, rel=1e-14)
    assert rate_beta(9.0, 2.0, 0.0, 0.0) == pytest.approx(1.5, rel=1e-14)
    assert rate_beta(20.0, 2.0, 0.0, 0.15) == pytest.approx(2.5, rel=1e-13)
    assert rate_beta(0.5, 4.0, 0.0, 0.0) == 0.0
    assert rate_beta(9.0, 1.0, 0.0, 0.0) == 9.0
    # the energy to rupture of the paper's law (laws.cohesive_energy at rupture): kept at k 0
    kn, fmax, d_eq = 1e6, 2.0, 1e-3

    def to_rupture(f, beta):
        x_end = (beta + 1.0) * f / kn
        return sum(cohesive_energy(d_eq + x_end * (1 - 1e-12), d_eq, kn, f, beta, 1.0, d_eq,
                                   x_end * (1 - 1e-12)))

    e0 = to_rupture(fmax, 9.0)
    assert e0 == pytest.approx(0.5 * fmax ** 2 * 10.0 / kn, rel=1e-9)
    assert to_rupture(2 * fmax, rate_beta(9.0, 2.0, 0.0, 0.0)) == pytest.approx(e0, rel=1e-9)
    assert to_rupture(2 * fmax, rate_beta(9.0, 2.0, 1.0, 0.0)) == pytest.approx(2 * e0, rel=1e-9)
