"""Triaxial compression (confining pressure as forces on the lateral surface) and cyclic
uniaxial compression, on the tiny specimen, against laws of mechanics."""

import math
from pathlib import Path

import numpy as np
import pytest

from sdec_cli.specimen.assembly import build_simulation
from sdec_cli.deck import load_deck
from sdec_cli.programmes import make_programme
from sdec_cli.commands.runner import simulate

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "decks" / "tiny.toml"


def triaxial(p, *more):
    return load_deck(TINY, ['loading.programme="triaxial"', f"loading.confining_pressure={p}",
                            "loading.stop_post_peak=0.7", "loading.stop_strain=0.008",
                            "output.history_every=20", *more])


def test_lateral_forces_add_up_to_the_pressure_on_the_lateral_area():
    deck = triaxial(4e6)
    _, _, sim = build_simulation(deck)
    prog = make_programme(deck, sim, deck.specimen)
    sim.advance(int(2 * prog.t_hydro / sim.dt))
    prog.control()
    f = sim.state.elements.ext_force[prog.surface]
    s = deck.specimen
    radial = np.hypot(f[:, 0], f[:, 1]).sum()
    assert radial == pytest.approx(4e6 * math.pi * s.diameter * s.height, rel=1e-9)
    assert np.all(f[:, 2] == 0.0)
    # a symmetric surface: the net lateral force is small against the sum of magnitudes
    assert np.hypot(*f[:, :2].sum(axis=0)) < 0.05 * radial


@pytest.fixture(scope="module")
def runs():
    return {p: simulate(triaxial(p)) for p in (0.0, 5e6)}


@pytest.mark.slow
def test_hydrostatic_phase_strains_as_elasticity_says(runs):
    """Under p on every face: sigma_axial = p and eps = p (1 - 2 nu) / E in every direction."""
    s = runs[5e6]
    h = s["history"]
    row = next(r for r in h if r["axial_phase"])
    res = s["result"]
    e, nu = runs[0.0]["result"]["young_modulus_Pa"], runs[0.0]["result"]["poisson_ratio"]
    eps = 5e6 * (1 - 2 * nu) / e
    assert -row["axial_stress_Pa"] == pytest.approx(5e6, rel=0.01)
    assert -row["radial_strain"] == pytest.approx(eps, rel=0.25)
    assert -row["axial_strain"] == pytest.approx(eps, rel=0.25)
    assert res["hydrostatic_end_axial_stress_Pa"] == pytest.approx(5e6, rel=0.01)
    assert row["kinetic_to_elastic"] < 1e-3  # quasistatic


@pytest.mark.slow
def test_confinement_raises_the_strength(runs):
    """sigma_1 = sigma_c + k sigma_3 with k well above 1 (concrete 3-5)."""
    sc = runs[0.0]["result"]["peak_axial_stress_Pa"]
    s1 = runs[5e6]["result"]["peak_axial_stress_Pa"]
    k = (s1 - sc) / 5e6
    assert 2.0 < k < 10.0, k
    assert abs(runs[5e6]["result"]["final_energy_error"]) < 0.02  # applied forces counted


@pytest.mark.slow
def test_confined_modulus_is_fitted_on_the_added_deviator(runs):
    """E and nu of a triaxial test come from 10-40 % of the deviator added by the axial phase
    (not of sigma_1, which starts at the pressure): the window lies above p and the confined E
    is that of the unconfined test within 30 %."""
    free, conf = runs[0.0]["result"], runs[5e6]["result"]
    assert conf["fit_points"] >= 3
    assert conf["young_modulus_Pa"] == pytest.approx(free["young_modulus_Pa"], rel=0.3)


@pytest.mark.slow
def test_cyclic_compression_loses_stiffness_and_keeps_permanent_strain():
    deck = load_deck(TINY, ["loading.cycle_strain=0.0006", "loading.stop_strain=0.003",
                            "loading.stop_post_peak=0.2", "output.history_every=10"])
    s = simulate(deck)
    r = s["result"]
    assert r["cycles"] >= 3
    e_un = np.array(r["cycle_unloading_modulus_Pa"])
    perm = np.array(r["cycle_permanent_strain"])
    # the first unloading, well before the peak, is elastic: the loading modulus
    assert e_un[0] == pytest.approx(r["young_modulus_Pa"], rel=0.1)
    assert np.all(np.diff(e_un) < 0)  # damage grows cycle by cycle
    assert perm[-1] > 5 * abs(perm[0]) and perm[-1] > 0
    v = np.array([x["platen_velocity_m_per_s"] for x in s["history"]])
    assert (v > 0).any() and (v < 0).any()  # the platen did go back
