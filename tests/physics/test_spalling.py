"""The spalling programme (docs/spalling.md) on a small specimen.

Elastic pulse, nothing can break (issue 25's first target): the rear face moves at twice the
particle velocity of the incident pulse, within 5 %, and the front reaches it at the time of a
wave at sqrt(E / rho), within 5 %; the bar face moves as the impedances say.  Then the same
specimen with a strength: it spalls, and the summary finds the pull-back, the plane and the
fragments.  The pieces of the summary on data made by hand.
"""

import math

import numpy as np
import pytest

from sdec_cli.deck import parse_deck
from sdec_cli.programmes import make_programme
from sdec_cli.programmes.hopkinson import bar_properties
from sdec_cli.programmes.spalling import (crossing_share, face_speed, impedances,
                                          malvar_ross_dif, mc2010_dif, pull_back, summarise)
from sdec_cli.specimen.assembly import build_simulation
from sdec_cli.state import TOP

# 6 mm x 30 mm (5 diameters), about 1200 elements; the calibrated material's stiffness
SMALL = {"diameter": 0.006, "height": 0.030, "radius_min": 0.3e-3, "radius_max": 0.6e-3,
         "elements": 1200, "compacity": 0.57}
CALIBRATED = {"interaction_range": 1.4, "stiffness_ratio": 0.18090558243332502,
              "energy_factor": 0.474196723187686, "softening_factor": 9.860473851891118,
              "internal_friction": 4.0}
ELASTIC = {"tensile_strength": 1e12, "cohesion": 1e12}
RISE, PULSE = 2e-6, 10e-6  # the synthetic triangle: rise, then fall to 0 at PULSE
# the elastic target's pulse, with a plateau (a measured-pulse file): rise, plateau, fall
TRAPEZOID = ((0.0, 0.0), (3e-6, 1.0), (9e-6, 1.0), (12e-6, 0.0), (1e-3, 0.0))
BAR_STRAIN = 1e-4  # 20 MPa in the steel bar


def make_deck(material=None, loading=None, programme="spalling"):
    loading = dict({"programme": programme, "duration": 30e-6, "bar_diameter": 0.006},
                   **(loading or {}))
    if programme == "spalling" and "incident_strain_file" not in loading:
        loading.update(pulse_stress=20e6, pulse_rise_time=RISE, pulse_duration=PULSE)
    raw = {"specimen": dict(SMALL), "material": dict(CALIBRATED, **(material or {})),
           "loading": loading, "output": {"history_every": 2}}
    return parse_deck(raw)


def run(deck):
    _, _, sim = build_simulation(deck)
    prog = make_programme(deck, sim, deck.specimen)
    rows = [prog.observe()]
    while sim.time < deck.loading.duration - 0.5 * sim.dt:
        sim.advance(deck.output.history_every)
        rows.append(prog.observe())
    h = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return sim, prog, rows, h


@pytest.fixture(scope="module")
def elastic(tmp_path_factory):
    path = tmp_path_factory.mktemp("pulse") / "incident.csv"
    path.write_text("time_s,incident_strain\n"
                    + "".join(f"{t!r},{a * BAR_STRAIN!r}\n" for t, a in TRAPEZOID))
    deck = make_deck(ELASTIC, {"incident_strain_file": str(path)})
    return (deck,) + run(deck)


@pytest.fixture(scope="module")
def static_modulus():
    """E of the same packing and material in quasistatic compression (the elastic fit)."""
    from sdec_cli.commands.runner import simulate

    deck = make_deck(ELASTIC, {"strain_rate": 1.0, "stop_strain": 3e-4, "ramp_time": 2e-5},
                     programme="compression")
    return simulate(deck)["result"]["young_modulus_Pa"]


def plateau(t, v, start, end):
    sel = (t > start) & (t < end)
    assert sel.sum() >= 5
    return float(np.median(v[sel]))


def test_the_rear_face_is_free(elastic):
    deck, sim, prog, rows, h = elastic
    assert not np.any(sim.state.elements.group == TOP)
    assert sim.n_spec == len(sim.state.elements.radius) - sim.n_bottom
    # every rear-face element lies within a mean radius of the free face
    e = sim.state.elements
    assert np.all(e.pos0[prog.rear, 2] + e.radius[prog.rear] >= deck.specimen.height
                  - prog.r_mean) and len(prog.rear) > 10


def test_elastic_pulse_doubles_at_the_free_face_on_time(elastic, static_modulus):
    deck, sim, prog, rows, h = elastic
    rho, length = deck.material.density, deck.specimen.height
    c = math.sqrt(static_modulus / rho)  # the wave speed of the specimen's own modulus
    transit = length / c
    t, v_in, v_rear = h["time_s"], h["v_input_m_per_s"], h["rear_velocity_m_per_s"]
    (_, _), (up, _), (down, _), (end, _) = TRAPEZOID[:4]
    assert up + 1e-6 < down - 1e-6 < 2 * transit  # the face's plateau before any echo
    v_particle = plateau(t, v_in, up + 1e-6, down - 1e-6)
    v_free = plateau(t, v_rear, transit + up + 1.5e-6, transit + down - 1e-6)
    assert v_free == pytest.approx(2.0 * v_particle, rel=0.05), (v_free, v_particle)
    # nothing at the rear face before the front; the front's half height at L / C
    assert np.all(np.abs(v_rear[t < 0.7 * transit]) < 0.02 * v_free)
    i = int(np.flatnonzero(v_rear >= 0.5 * v_free)[0])
    j = int(np.flatnonzero(v_in >= 0.5 * v_particle)[0])
    half = lambda v, k, level: t[k - 1] + (level - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1])
    arrival = half(v_rear, i, 0.5 * v_free) - half(v_in, j, 0.5 * v_particle)
    assert arrival == pytest.approx(transit, rel=0.05), (arrival, transit)
    # the bar face: 2 F_I / (Z_B + Z_s), Z_s = rho C S with the measured C
    bar = bar_properties(deck)
    z_s = rho * c * math.pi * 0.003 ** 2
    assert v_particle == pytest.approx(2 * bar["rigidity"] * BAR_STRAIN
                                       / (bar["impedance"] + z_s), rel=0.05)
    res = prog.summary(rows)
    assert res["wave_speed_m_per_s"] == pytest.approx(c, rel=0.05)
    assert res["peak_rear_velocity_m_per_s"] == pytest.approx(2.0 * v_particle, rel=0.08)
    assert res["spall_planes"] == 0 and res["fragments"] == 1 and res["loose_elements"] == 0
    assert not res["spall_signal"] and "spall_strength_Pa" not in res
    assert "nominal_strain_rate_per_s" not in res  # a measured pulse
    # the largest tension measured on the planes, until the echo comes back to the bar: the
    # net of the pulse's fall and its echo, at most the specimen's stress amplitude rho C v
    # (then the glued bar face, stiffer than the specimen, nearly doubles it)
    early = h["max_tension_Pa"][t < 2 * transit]
    assert 0.5 * rho * c * v_particle < early.max() < 1.1 * rho * c * v_particle
    assert res["max_tension_Pa"] < 2 * rho * c * v_particle
    assert abs(res["max_abs_energy_error"]) < 0.01


def test_a_weak_specimen_spalls_and_the_summary_finds_it():
    deck = make_deck({"tensile_strength": 3e6, "cohesion": 8e6}, {"duration": 40e-6})
    sim, prog, rows, h = run(deck)
    res = prog.summary(rows)
    assert res["spall_signal"] and res["spall_strength_Pa"] > 0
    assert res["spall_planes"] >= 1 and res["fragments"] >= 2
    depth = res["spall_plane_depths_m"][0]
    assert 0 < depth < 0.5 * deck.specimen.height
    # the tension measured at the plane and its rate are there, and sensible
    assert 0 < res["spall_plane_stress_Pa"] < 2 * res["specimen_stress_amplitude_Pa"]
    assert res["spall_plane_strain_rate_per_s"] > 0
    assert res["predicted_spall_depth_m"] > 0
    assert abs(res["max_abs_energy_error"]) < 0.01


# ---------------------------------------------------------------------------------------------
# the pieces of the summary, by hand

def test_pull_back_finds_the_first_minimum_after_the_peak():
    t = np.arange(10.0)
    v = np.array([0, 1, 2, 2, 1.2, 1.0, 1.3, 1.5, 1.4, 1.5])
    pb = pull_back(t, v)
    assert pb["peak_rear_velocity_m_per_s"] == 2 and pb["spall_signal"]
    assert pb["pull_back_velocity_m_per_s"] == pytest.approx(1.0) and pb["pull_back_time_s"] == 5
    assert pb["pull_back_end"] == "minimum"
    # a shoulder: the fall slows to under SHOULDER of its steepest slope, then goes on
    v = np.array([0, 1, 2, 2, 1.0, 0.9, 0.85, 0.5, 0.2, 0.1])
    pb = pull_back(t, v)
    assert pb["spall_signal"] and pb["pull_back_end"] == "shoulder"
    assert pb["pull_back_time_s"] == 5 and pb["pull_back_velocity_m_per_s"] == pytest.approx(1.1)
    # a fall to rest, noise below the rebound threshold: no spall seen
    v = np.array([0, 1, 2, 2, 1, 0.5, 0.05, 0.0, 0.04, 0.0])
    pb = pull_back(t, v)
    assert not pb["spall_signal"] and pb["pull_back_velocity_m_per_s"] > 1.9


def test_crossing_share_counts_the_links_across_each_plane():
    zi = np.array([0.0, 0.0, 1.0, 2.0])
    zj = np.array([1.5, 0.5, 2.5, 1.0])
    broken = np.array([True, False, False, True])
    # z = 0.25: links 0 and 1 cross, one broke; z = 1.25: links 0, 2 (reversed) and 3 cross
    np.testing.assert_allclose(crossing_share(zi, zj, broken, np.array([0.25, 1.25, 3.0])),
                               [0.5, 2 / 3, 0.0])


def test_impedances_and_face_speed():
    deck = make_deck(ELASTIC)
    zb, zs = impedances(deck)
    s = math.pi * 0.003 ** 2
    assert zb == pytest.approx(7800 * math.sqrt(200e9 / 7800) * s)
    assert zs == pytest.approx(2500 * math.sqrt(30e9 / 2500) * s)
    assert face_speed(deck) == pytest.approx(2 * 20e6 * s / (zb + zs))


def test_summary_of_too_few_rows_is_short(elastic):
    deck, sim, prog, rows, h = elastic
    res = summarise(rows[:2], deck, sim, prog.rear, {}, "stopped")
    assert res["stop_reason"] == "stopped" and "spall_planes" not in res


def test_the_rate_laws_give_the_values_the_issue_quotes():
    # Malvar & Ross 1998 at f'_c = 50 MPa; fib Model Code 2010
    for rate, dif in ((1.0, 1.40), (30.0, 4.35), (60.0, 5.49), (115.0, 6.81)):
        assert malvar_ross_dif(rate) == pytest.approx(dif, abs=0.01), rate
    for rate, dif in ((30.0, 1.93), (60.0, 2.43), (115.0, 3.02)):
        assert mc2010_dif(rate) == pytest.approx(dif, abs=0.006), rate
    # continuous where the branches meet
    assert malvar_ross_dif(1.0 + 1e-9) == pytest.approx(malvar_ross_dif(1.0), rel=1e-3)
    assert mc2010_dif(10.0 + 1e-9) == pytest.approx(mc2010_dif(10.0), rel=1e-2)


def test_the_platens_a_programme_needs():
    """Spalling needs the bottom platen only; the other programmes both (assembly asks the
    programme's ``platens``)."""
    from sdec_cli.errors import DeckError
    from sdec_cli.specimen.assembly import _check_platens
    from sdec_cli.specimen.geometry import Packing

    def packing(*groups):
        g = np.array([0, 0] + list(groups), dtype=np.int8)
        return Packing(pos=np.zeros((len(g), 3)), radius=np.ones(len(g)), group=g, seed=1)

    spalling = make_deck(ELASTIC)
    hopkinson = make_deck(ELASTIC, {"bars": True}, programme="hopkinson")
    _check_platens(spalling, packing(1))
    _check_platens(hopkinson, packing(1, 2))
    with pytest.raises(DeckError, match="no platen element in the top platen"):
        _check_platens(hopkinson, packing(1))
    with pytest.raises(DeckError, match="through the bottom platen: expected"):
        _check_platens(spalling, packing(2))
