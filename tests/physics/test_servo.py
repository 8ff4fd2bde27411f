"""Crack-opening and lateral-strain control: the servo makes the measure follow its ramp, and
the platen moves back when the specimen snaps back."""

from pathlib import Path

import numpy as np
import pytest

from sdec_cli.deck import load_deck
from sdec_cli.commands.runner import simulate

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "decks" / "tiny.toml"


def ramp_target(t, rate, tr):
    return np.where(t < tr, 0.5 * t * t / tr, t - 0.5 * tr) * rate


@pytest.fixture(scope="module")
def gauge_run():
    deck = load_deck(TINY, ['loading.programme="tension"', 'loading.control="gauge"',
                            "loading.stop_post_peak=0.1", "loading.stop_strain=0.01",
                            "output.history_every=10"])
    return deck, simulate(deck)


def test_gauge_opening_follows_its_ramp_before_the_peak(gauge_run):
    deck, s = gauge_run
    h, res = s["history"], s["result"]
    t = np.array([r["time_s"] for r in h])
    g = np.array([r["gauge_opening_m"] for r in h])
    ipk = int(np.argmax([r["axial_stress_Pa"] for r in h]))
    lg = res["gauge_length_m"]
    want = ramp_target(t, deck.loading.strain_rate * lg, deck.loading.ramp_time)
    # after the start-up transient, up to 90 % of the time to the peak: at the peak the crack
    # opens faster than the servo's time constant
    sel = slice(ipk // 3, int(0.9 * ipk))
    np.testing.assert_allclose(g[sel], want[sel], rtol=0.05, atol=0.02 * want[ipk])


def test_platen_moves_back_after_the_peak_and_the_post_peak_is_followed(gauge_run):
    deck, s = gauge_run
    h, res = s["history"], s["result"]
    ipk = int(np.argmax([r["axial_stress_Pa"] for r in h]))
    v = np.array([r["platen_velocity_m_per_s"] for r in h])
    assert v[:ipk].min() >= 0.0 and v[ipk:].min() < 0.0  # snap-back: the platen reverses
    assert res["lowest_stress_after_peak_over_peak"] < 0.1
    assert res["stop_reason"].startswith("stress fell below")
    g = np.array([r["gauge_opening_m"] for r in h])
    assert np.all(np.diff(g[ipk:]) > -0.05 * g[ipk])  # the crack does not close again


def test_the_post_peak_is_judged_on_the_gauge_not_the_platen(gauge_run):
    """The platen moves back (above) yet the gauge opens: not the platen's 'snap-back (sudden
    drop)', a class judged on the gauge opening and the kinetic energy."""
    _, s = gauge_run
    res = s["result"]
    assert res["post_peak"] != "snap-back (sudden drop)"
    assert res["post_peak_class"] in ("I", "II", "dynamic drop", "not followed")
    assert res["followed"] == (res["post_peak_class"] in ("I", "II"))
    assert res["work_of_fracture_J_per_m2"] > 0
    assert res["young_modulus_elastic_Pa"] > 0 and res["elastic_fit_points"] >= 3


def test_post_peak_damping_changes_the_damping_after_the_peak_only(gauge_run):
    deck, s = gauge_run
    low = load_deck(TINY, ['loading.programme="tension"', 'loading.control="gauge"',
                           "loading.stop_post_peak=0.1", "loading.stop_strain=0.01",
                           "output.history_every=10", "loading.post_peak_damping=0.05"])
    s2 = simulate(low)
    step = s2["result"]["post_peak_damping_from_step"]
    h1, h2 = s["history"], s2["history"]
    ipk = int(np.argmax([r["axial_stress_Pa"] for r in h1]))
    assert step > h1[ipk]["step"]
    k = next(i for i, r in enumerate(h2) if r["step"] == step)
    assert h2[k]["axial_stress_Pa"] < 0.9 * h2[ipk]["axial_stress_Pa"]
    cols = ("axial_stress_Pa", "gauge_opening_m", "damping_J", "kinetic_J")
    assert all(h1[i][c] == h2[i][c] for i in range(k + 1) for c in cols)  # the same bits
    assert any(h1[i][c] != h2[i][c] for i in range(k + 1, min(len(h1), len(h2))) for c in cols)
    assert "post_peak_damping_from_step" not in s["result"]


def test_post_peak_damping_is_applied_again_on_resume():
    """A checkpoint taken after the switch: the programme's state brings the lower damping back
    onto a simulation built again from the deck (which starts at loading.damping)."""
    from sdec_cli.specimen import assembly
    from sdec_cli.programmes import make_programme

    deck = load_deck(TINY, ['loading.programme="tension"', 'loading.control="gauge"',
                            "loading.post_peak_damping=0.05"])
    _, _, sim = assembly.build_simulation(deck)
    prog = make_programme(deck, sim, deck.specimen)
    assert sim.law.damping == 0.4
    state = prog.get_state()
    assert state["damping_lowered"] is None
    prog.set_state(dict(state, damping_lowered=1234))
    assert sim.law.damping == 0.05 and prog.damping_lowered == 1234


@pytest.mark.slow
def test_lateral_control_in_compression():
    deck = load_deck(TINY, ['loading.control="lateral"', "loading.stop_post_peak=0.7",
                            "output.history_every=10"])
    s = simulate(deck)
    h = s["history"]
    t = np.array([r["time_s"] for r in h])
    radial = np.array([r["radial_strain"] for r in h])
    rate = 0.2 * deck.loading.strain_rate
    want = ramp_target(t, rate, deck.loading.ramp_time)
    ipk = int(np.argmax([-r["axial_stress_Pa"] for r in h]))
    sel = slice(ipk // 3, ipk + 1)
    np.testing.assert_allclose(radial[sel], want[sel], rtol=0.1, atol=0.05 * want[ipk])
    assert s["result"]["peak_stress_Pa"] > 0
