"""Elastic compression of the 2000-element specimen: E and nu against the affine estimate."""

from pathlib import Path

import pytest

from sdec_cli.deck import load_deck
from sdec_cli.specimen.assembly import build_simulation
from sdec_cli.programmes.uniaxial import Uniaxial

ROOT = Path(__file__).resolve().parents[2]


def test_measured_modulus_follows_the_affine_estimate():
    deck = load_deck(ROOT / "decks" / "compression.toml",
                     ["material.tensile_strength=1e15", "material.cohesion=1e15",
                      "loading.stop_strain=3e-4"])
    packing, _, sim = build_simulation(deck)
    prog = Uniaxial(deck, sim, deck.specimen)
    rows = [prog.observe()]
    while not prog.update(rows[-1]):
        sim.advance(100)
        rows.append(prog.observe())
    res = prog.summary(rows)
    e_v = sim.report.voigt_young_modulus
    nu_v = sim.report.voigt_poisson_ratio
    assert res["fit_points"] >= 5
    # the affine (Voigt) estimate is an upper bound; the relaxed packing is within 10 %
    assert 0.90 * e_v <= res["young_modulus_Pa"] <= 1.0 * e_v
    assert res["poisson_ratio"] == pytest.approx(nu_v, abs=0.03)
    assert res["quasistatic"]
    # purely elastic: the energy balance closes
    assert abs(rows[-1]["energy_error"]) < 0.02
    assert rows[-1]["links_broken"] == 0
