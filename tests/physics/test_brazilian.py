"""The Brazilian splitting test: the disc on its side, its loading strips, the elastic field at
the centre and a run past the peak (a 600-element disc of decks/brazilian.toml)."""

import math
from pathlib import Path

import numpy as np
import pytest

from sdec_cli.specimen import assembly
from sdec_cli.deck import load_deck
from sdec_cli.observables import element_stress
from sdec_cli.programmes.brazilian import STRIP_HALF_WIDTH, Brazilian
from sdec_cli.commands.runner import simulate

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["specimen.elements=600", "specimen.compacity=0.55", "output.snapshot_every=0"]
ELASTIC = ["material.tensile_strength=1e15", "material.cohesion=1e15"]


def small_deck(*extra):
    return load_deck(ROOT / "decks" / "brazilian.toml", SMALL + list(extra))


@pytest.fixture(scope="module")
def built():
    deck = small_deck()
    cached, _ = assembly.get_packing(deck)
    before = cached.pos.copy()
    tested, _, sim = assembly.build_simulation(deck)
    return deck, cached, before, tested, sim


def test_disc_lies_on_its_side_between_two_loading_strips(built):
    deck, cached, before, tested, sim = built
    d, t = deck.specimen.diameter, deck.specimen.height
    n = sim.n_spec
    e = sim.state.elements
    p = e.pos0[:n]
    # the packing (cache) is untouched; its platens are whole end faces along z
    again, origin = assembly.get_packing(deck)
    assert origin == "cache" and np.array_equal(again.pos, before)
    assert np.array_equal(cached.pos, before)
    q = cached.pos[cached.group == 0]
    # the specimen: rotated, axis along y, loaded diameter along z
    assert np.allclose(p, np.column_stack([q[:, 0], t / 2 - q[:, 2], d / 2 + q[:, 1]]))
    assert np.ptp(p[:, 1]) < t < 0.8 * np.ptp(p[:, 2])
    assert np.all(np.hypot(p[:, 0], p[:, 2] - d / 2) <= d / 2 + 1e-12)
    # masses still from the nominal disc volume pi D^2 t / 4
    vol = float(np.sum(4 / 3 * math.pi * e.radius[:n] ** 3))
    assert sim.phi_g == pytest.approx(vol / (math.pi * d * d * t / 4), rel=1e-12)
    # the new platens: narrow strips along y, tangent below and above the disc
    rp = float(e.radius[:n].mean())
    for g, z in ((1, -rp), (2, d + rp)):
        pl = e.group == g
        assert pl.sum() >= 6
        assert np.allclose(e.pos0[pl, 2], z)
        assert np.all(np.abs(e.pos0[pl, 0]) <= STRIP_HALF_WIDTH * rp * (1 + 1e-9))
        assert np.all(np.abs(e.pos0[pl, 1]) <= t / 2 * (1 + 1e-9))
    assert len(tested.radius) == n + int(np.sum(e.group != 0))


def test_only_elements_near_the_loaded_generatrices_link_to_the_platens(built):
    deck, _, _, _, sim = built
    d = deck.specimen.diameter
    e, lk = sim.state.elements, sim.state.links
    for g, z in ((1, 0.0), (2, d)):
        on = (e.group[lk.i] == g) | (e.group[lk.j] == g)
        assert on.sum() >= 5
        spec = np.where(e.group[lk.i[on]] == 0, lk.i[on], lk.j[on])
        assert np.all(e.group[spec] == 0)
        x, zs = e.pos0[spec, 0], e.pos0[spec, 2]
        assert np.all(np.abs(x) < d / 6)
        assert np.all(np.abs(zs - z) < d / 8)
    assert not np.any(lk.breakable[(e.group[lk.i] != 0) | (e.group[lk.j] != 0)])  # glued


def test_elastic_centre_stress_is_tensile_and_equilibrium_holds():
    deck = small_deck(*ELASTIC)
    _, _, sim = assembly.build_simulation(deck)
    prog = Brazilian(deck, sim, deck.specimen)
    rows = [prog.observe()]
    for _ in range(12):
        sim.advance(400)
        rows.append(prog.observe())
    load = np.array([r["load_N"] for r in rows])
    disp = np.array([r["platen_displacement_m"] for r in rows])
    assert np.all(np.diff(load[2:]) > 0) and np.polyfit(disp[2:], load[2:], 1)[0] > 0
    last = rows[-1]
    assert last["links_broken"] == 0 and last["force_imbalance"] < 0.05
    # the element stresses (eq. 19) carry the load: int sigma_zz dV = -P D, int sigma_xx = 0
    n = sim.n_spec
    sig = element_stress(sim.state, sim.phi_g)[:n]
    vol = 4 / 3 * math.pi * sim.state.elements.radius[:n] ** 3 / sim.phi_g
    total = np.einsum("i,ijk->jk", vol, sig)
    p, d = last["load_N"], deck.specimen.diameter
    assert total[2, 2] == pytest.approx(-p * d, rel=0.03)
    assert abs(total[0, 0]) < 0.03 * p * d
    # at the centre: sigma_x tensile, sigma_z compressive.  The elastic disc gives 1 and -3 times
    # 2P/(pi D t); this DEM disc gives 0.37 and -2.2 (measured: 600 and 4000 elements, seeds 1-3,
    # strip width 0.15-0.2 D; it falls with the stiffness ratio xi: 0.10 at xi = 0.6)
    ratio_x = last["centre_stress_x_Pa"] / last["splitting_stress_Pa"]
    ratio_z = last["centre_stress_z_Pa"] / last["splitting_stress_Pa"]
    assert 0.25 < ratio_x < 0.55, ratio_x
    assert -3.0 < ratio_z < -1.6, ratio_z
    assert last["horizontal_opening_m"] > 0
    # the centre stress weighted by the element volumes (R^3), worked out here from eq. 19
    r3 = sim.state.elements.radius[prog.centre] ** 3
    sx = sig[prog.centre, 0, 0]
    assert last["centre_stress_x_weighted_Pa"] == pytest.approx(np.sum(r3 * sx) / np.sum(r3),
                                                                rel=1e-12)
    assert last["centre_stress_x_weighted_Pa"] != pytest.approx(last["centre_stress_x_Pa"],
                                                                rel=1e-6)


@pytest.mark.slow
def test_a_run_past_the_peak_splits_the_disc_along_the_loaded_diameter():
    out = simulate(small_deck("loading.stop_post_peak=0.6"))
    res = out["result"]
    # f_ct = 2 P / (pi D t) with P the largest load of the history (not the summary's own peak)
    p_max = max(r["load_N"] for r in out["history"])
    assert res["splitting_strength_Pa"] == pytest.approx(2 * p_max / (math.pi * 0.032 * 0.016),
                                                         rel=1e-9)
    assert 2e6 < res["splitting_strength_Pa"] < 2e7
    assert res["quasistatic"]
    assert res["lowest_load_after_peak_over_peak"] < 0.95  # past the peak
    assert res["broken_links_final"] > 50
    # most cracks within D/8 of the loaded diameter, normals leaning to x (isotropic: 57 deg)
    assert res["broken_fraction_near_loaded_diameter"] > 0.6
    assert res["mean_normal_angle_to_x_deg"] < 52
    # the elastic centre stress (volume-weighted, 2-10 % of the peak) beside 2P/(pi D t)
    assert res["elastic_fit_points"] >= 3
    assert 0.2 < res["centre_stress_x_over_nominal_elastic"] < 0.6
    assert res["centre_stress_x_at_peak_elastic_Pa"] == pytest.approx(
        res["centre_stress_x_over_nominal_elastic"] * res["splitting_strength_Pa"], rel=1e-12)
    # and beside the elastic disc's mean over the same region (15/16 of the nominal)
    assert res["centre_region_elastic_solution_x_over_nominal"] == 15 / 16
    assert res["centre_stress_x_over_elastic_solution_elastic"] == pytest.approx(
        res["centre_stress_x_over_nominal_elastic"] * 16 / 15, rel=1e-12)


def test_the_template_checks_and_a_box_is_refused(tmp_path):
    import tomllib

    from click.testing import CliRunner

    from sdec_cli.cli import cli

    r = CliRunner().invoke(cli, ["new", "brazilian"], catch_exceptions=False)
    assert r.exit_code == 0
    deck = tomllib.loads(r.output)
    assert deck["loading"]["programme"] == "brazilian"
    assert (deck["specimen"]["diameter"], deck["specimen"]["height"]) == (0.032, 0.016)
    path = tmp_path / "brazilian.toml"
    path.write_text(r.output)
    r = CliRunner().invoke(cli, ["check", "--no-build", str(path)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["run", str(path), "-o", str(tmp_path / "out"), "--set",
                                 'specimen.shape="box"', "--set", "specimen.width=0.03",
                                 "--set", "specimen.depth=0.03"], catch_exceptions=False)
    assert r.exit_code == 2 and "specimen.shape" in r.output, r.output
    assert not (tmp_path / "out").exists()
