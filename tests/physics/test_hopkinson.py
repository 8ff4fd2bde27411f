"""Split Hopkinson pressure bar programme (docs/model.md, eqs. 22-27) on small specimens.

Prescribed velocities from a CSV (round trip, interpolation, the platen moves with it), every
malformed CSV refused with the key named, the bar-coupled formulas step by step, the impedance
limits, the elastic wave speed against the 1-D bar estimate sqrt(E_V / rho), and `sdec run` end
to end.
"""

import csv
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.kernels import integrate
from sdec_cli.cli import cli
from sdec_cli.deck import parse_deck
from sdec_cli.errors import DeckError
from sdec_cli.specimen.assembly import build_simulation
from sdec_cli.programmes import make_programme, validate_inputs
from sdec_cli.programmes.hopkinson import (BAR_COLUMNS, COLUMNS, bar_properties, pulse_shape,
                                           read_table_csv, wave_arrival)

SMALL = {"diameter": 0.010, "height": 0.024, "radius_min": 0.3e-3, "radius_max": 0.9e-3,
         "elements": 500, "compacity": 0.56}
ELASTIC = {"tensile_strength": 1e12, "cohesion": 1e12}  # nothing breaks
RHO = 2500.0


def make_deck(loading=None, material=None, specimen=None):
    raw = {"specimen": dict(SMALL, **(specimen or {})),
           "material": dict(ELASTIC, **(material or {})),
           "loading": dict({"programme": "hopkinson", "duration": 20e-6}, **(loading or {}))}
    return parse_deck(raw)


def make(loading=None, material=None, specimen=None):
    deck = make_deck(loading, material, specimen)
    _, _, sim = build_simulation(deck)
    return deck, sim, make_programme(deck, sim, deck.specimen)


def write_csv(path: Path, header, rows) -> str:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return str(path)


def run_rows(sim, prog, t_end, every=1):
    rows = [prog.observe()]
    while sim.time < t_end:
        sim.advance(every)
        rows.append(prog.observe())
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


# ---------------------------------------------------------------------------------------------
# prescribed velocities

def test_velocity_csv_round_trip_and_the_platens_follow_it(tmp_path):
    times = [0.0, 2e-6, 5e-6, 30e-6]
    v_in = [0.0, 0.4, 0.4, -0.1]
    v_out = [0.0, 0.0, 0.1, 0.1]
    path = write_csv(tmp_path / "v.csv", ["time_s", "v_input_m_per_s", "v_output_m_per_s"],
                     zip(times, v_in, v_out))
    table = read_table_csv(path, ("time_s", "v_input_m_per_s", "v_output_m_per_s"),
                           "loading.velocity_file", 20e-6)
    np.testing.assert_array_equal(table, np.column_stack([times, v_in, v_out]))
    deck, sim, prog = make({"velocity_file": path})
    assert list(sim.bc.kind[1:]) == [integrate.TABLE, integrate.TABLE]
    e = sim.state.elements
    bot = slice(sim.n_spec, sim.n_spec + sim.n_bottom)
    top = slice(sim.n_spec + sim.n_bottom, None)
    z_bot, z_top = e.pos[bot, 2].copy(), e.pos[top, 2].copy()
    h = run_rows(sim, prog, 8e-6)
    # the applied velocity is the table at the middle of each step (linear interpolation)
    t_mid = h["time_s"][1:] - 0.5 * sim.dt
    np.testing.assert_allclose(h["v_input_m_per_s"][1:], np.interp(t_mid, times, v_in),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(h["v_output_m_per_s"][1:], np.interp(t_mid, times, v_out),
                               rtol=0, atol=1e-12)
    # the platens moved by the integral of the table (exact for the leapfrog drift)
    steps = sim.step
    mids = (np.arange(steps) + 0.5) * sim.dt
    d_in = sim.dt * np.interp(mids, times, v_in).sum()
    d_out = sim.dt * np.interp(mids, times, v_out).sum()
    np.testing.assert_allclose(e.pos[bot, 2] - z_bot, d_in, rtol=1e-9)
    np.testing.assert_allclose(e.pos[top, 2] - z_top, d_out, rtol=1e-9)
    # eqs. 26 and its integral
    l_s = deck.specimen.height
    assert h["strain"][-1] == pytest.approx((d_out - d_in) / l_s, rel=1e-9)
    np.testing.assert_allclose(h["strain_rate_per_s"],
                               (h["v_output_m_per_s"] - h["v_input_m_per_s"]) / l_s)
    # compression positive: the input face pushes, the specimen pushes back
    assert h["force_input_N"][-1] > 0 and h["stress_Pa"][-1] > 0 and h["strain"][-1] < 0


def test_synthetic_pulse_shape():
    p = pulse_shape(3.0, 1e-6, 10e-6, 20e-6)
    t = np.array([0, 0.5e-6, 1e-6, 5e-6, 9e-6, 9.5e-6, 10e-6, 15e-6])
    np.testing.assert_allclose(np.interp(t, p[:, 0], p[:, 1]),
                               [0, 1.5, 3, 3, 3, 1.5, 0, 0], atol=1e-12)
    p = pulse_shape(3.0, 1e-6, 0.0, 20e-6)
    assert np.interp(19e-6, p[:, 0], p[:, 1]) == 3.0 and p[-1, 0] > 20e-6


HEADER = "time_s,v_input_m_per_s,v_output_m_per_s\n"
MALFORMED = [
    ("", "is empty"),
    ("time_s,v_input_m_per_s\n0,0\n1e-4,1\n", "missing column(s) v_output_m_per_s"),
    ("t,vin,vout\n0,0,0\n1e-4,1,0\n", "missing column(s) time_s"),
    (HEADER + "0,0,0\n5e-5,fast,0\n1e-4,1,0\n", "'fast' is not a number"),
    (HEADER + "0,0,0\n1e-4,nan,0\n", "not a finite number"),
    (HEADER + "0,0,0\n", "expected at least 2"),
    (HEADER, "expected at least 2"),
    (HEADER + "0,0,0\n5e-5,1,0\n4e-5,1,0\n1e-4,1,0\n", "must increase strictly"),
    (HEADER + "0,0,0\n0,1,0\n1e-4,1,0\n", "must increase strictly"),
    (HEADER + "0,0,0\n1e-5,1,0\n", "shorter than the run"),
    (HEADER + "1e-6,0,0\n1e-4,1,0\n", "shorter than the run"),
    (HEADER + "0,0,0\n1e-4,1\n", "row 3 has 2 fields"),
]


@pytest.mark.parametrize("text,fragment", MALFORMED)
def test_malformed_velocity_csv_is_a_deck_error(tmp_path, text, fragment):
    path = tmp_path / "v.csv"
    path.write_text(text)
    deck = make_deck({"velocity_file": str(path), "duration": 50e-6})
    with pytest.raises(DeckError) as exc:
        validate_inputs(deck)
    assert exc.value.problems[0].key == "loading.velocity_file"
    assert fragment in str(exc.value), str(exc.value)
    assert str(path) in str(exc.value)


def test_malformed_incident_csv_and_bad_combinations(tmp_path):
    path = tmp_path / "eps.csv"
    path.write_text("time_s,strain\n0,0\n1,1e-4\n")
    with pytest.raises(DeckError, match="incident_strain") as exc:
        validate_inputs(make_deck({"bars": True, "incident_strain_file": str(path)}))
    assert exc.value.problems[0].key == "loading.incident_strain_file"
    good = tmp_path / "v.csv"
    good.write_text(HEADER + "0,0,0\n1,1,0\n")
    with pytest.raises(DeckError) as exc:
        validate_inputs(make_deck({"bars": True, "velocity_file": str(good)}))
    assert exc.value.problems[0].key == "loading.velocity_file"
    with pytest.raises(DeckError) as exc:
        validate_inputs(make_deck({"incident_strain_file": str(path)}))
    assert exc.value.problems[0].key == "loading.incident_strain_file"
    with pytest.raises(DeckError) as exc:
        validate_inputs(make_deck({"pulse_rise_time": 10e-6, "pulse_duration": 15e-6}))
    assert exc.value.problems[0].key == "loading.pulse_duration"


# ---------------------------------------------------------------------------------------------
# elastic specimen, prescribed step: wave speed and impedance

@pytest.fixture(scope="module")
def elastic_step():
    """Input face ramped to v0 in 2 us, output face fixed; every step recorded."""
    rise = 2e-6
    deck, sim, prog = make({"strain_rate": 10.0, "pulse_rise_time": rise})
    c1 = math.sqrt(sim.report.voigt_young_modulus / RHO)
    h = run_rows(sim, prog, 2.6 * deck.specimen.height / c1)
    return deck, sim, h, c1, rise


def _half_time(t, f, level):
    i = int(np.flatnonzero(f >= level)[0])
    return t[i - 1] + (level - f[i - 1]) / (f[i] - f[i - 1]) * (t[i] - t[i - 1])


def test_elastic_wave_speed_matches_the_bar_estimate(elastic_step):
    deck, sim, h, c1, rise = elastic_step
    l_s = deck.specimen.height
    t, f_in, f_out = h["time_s"], h["force_input_N"], h["force_output_N"]
    transit = l_s / c1
    # before the front can arrive, the output face feels nothing
    early = t < 0.5 * transit
    assert np.all(np.abs(f_out[early]) < 1e-3 * f_in.max())
    # half-amplitude times of the input front and of the front arriving at the output face
    p_in = np.median(f_in[(t > 1.5 * rise) & (t < 1.6 * transit)])
    p_out = np.median(f_out[(t > transit + 2.5 * rise) & (t < 2 * transit)])
    speed = l_s / (_half_time(t, f_out, 0.5 * p_out) - _half_time(t, f_in, 0.5 * p_in))
    assert speed == pytest.approx(c1, rel=0.10), (speed, c1)
    # a rigid output face doubles the force of the arriving wave
    assert p_out / p_in == pytest.approx(2.0, rel=0.05)
    # the summary's estimate (front extrapolated to its foot) agrees too
    w = wave_arrival(t, f_in, f_out, l_s)
    assert w["wave_speed_m_per_s"] == pytest.approx(c1, rel=0.10)


def test_input_face_force_is_the_specimen_impedance_times_velocity(elastic_step):
    deck, sim, h, c1, rise = elastic_step
    t = h["time_s"]
    l_s = deck.specimen.height
    v0 = deck.loading.strain_rate * l_s
    section = math.pi * deck.specimen.diameter ** 2 / 4
    plateau = np.median(h["force_input_N"][(t > 1.5 * rise) & (t < 1.6 * l_s / c1)])
    assert plateau == pytest.approx(RHO * c1 * section * v0, rel=0.05)
    # energy: undamped, unbroken: external work = kinetic + elastic (to the bookkeeping)
    work = h["external_work_J"][-1]
    assert h["kinetic_J"][-1] + h["elastic_J"][-1] == pytest.approx(work, rel=0.02)
    assert h["links_broken"][-1] == 0


# ---------------------------------------------------------------------------------------------
# bar-coupled mode

def test_bar_coupled_velocities_follow_the_formulas_step_by_step():
    deck, sim, prog = make({"bars": True, "strain_rate": 200.0, "pulse_rise_time": 2e-6})
    bar = bar_properties(deck)
    assert bar["impedance"] == pytest.approx(
        deck.loading.bar_density * math.sqrt(deck.loading.bar_young_modulus
                                             / deck.loading.bar_density)
        * math.pi * deck.loading.bar_diameter ** 2 / 4)
    assert list(sim.bc.kind[1:]) == [integrate.BAR_INPUT, integrate.BAR_OUTPUT]
    assert tuple(prog.columns) == COLUMNS + BAR_COLUMNS
    z = bar["impedance"]
    c1 = math.sqrt(sim.report.voigt_young_modulus / RHO)
    amp = deck.loading.strain_rate * deck.specimen.height / (2 * bar["celerity"])
    transit = deck.specimen.height / c1
    n_before = 0
    while sim.time < 0.5 * transit:
        f_in_prev = -sim.group_force(1)[2]
        f_out_prev = sim.group_force(2)[2]
        t_mid = sim.time + 0.5 * sim.dt
        sim.advance(1)
        f_i = bar["rigidity"] * amp * min(t_mid / deck.loading.pulse_rise_time, 1.0)
        assert sim.group_speed(1) == pytest.approx((2 * f_i - f_in_prev) / z,
                                                            rel=1e-9, abs=1e-15)
        assert sim.group_speed(2) == pytest.approx(f_out_prev / z, rel=1e-9, abs=1e-15)
        row = prog.observe()
        # the wave has not reached the output face: no force there, the output bar is still
        assert abs(row["force_output_N"]) <= 1e-4 * abs(row["force_input_N"])
        assert row["eps_transmitted"] == row["force_output_N"] / bar["rigidity"]
        assert row["eps_reflected"] == pytest.approx(
            (row["force_input_N"] - row["force_incident_N"]) / bar["rigidity"], rel=1e-12)
        n_before += 1
    assert n_before > 10 and row["force_input_N"] > 0
    # eq. 22 holds with the recorded strains (up to the half-step lag of the velocity)
    v22 = bar["celerity"] * (row["eps_incident"] - row["eps_reflected"])
    assert row["v_input_m_per_s"] == pytest.approx(v22, rel=0.05)
    # the wave reaches the output face later: the output bar starts to move
    while sim.time < 2.0 * transit:
        sim.advance(10)
    row = prog.observe()
    assert row["force_output_N"] > 0 and row["v_output_m_per_s"] > 0
    assert row["eps_transmitted"] > 0


def test_soft_specimen_sees_twice_the_incident_particle_velocity():
    """A specimen much softer than the bars (impedance ratio ~1e-3): F_input << F_I, so
    V_input -> 2 F_I / Z."""
    deck, sim, prog = make({"bars": True, "strain_rate": 200.0, "pulse_rise_time": 1e-6,
                            "bar_diameter": 0.1}, material={"young_modulus": 3e9})
    bar = bar_properties(deck)
    while sim.time < 3e-6:
        sim.advance(5)
    row = prog.observe()
    v_free = 2 * row["force_incident_N"] / bar["impedance"]
    assert row["force_input_N"] < 0.01 * row["force_incident_N"]
    assert row["v_input_m_per_s"] == pytest.approx(v_free, rel=0.01)
    # the target strain rate of the synthetic pulse is reached in this limit (eq. 26)
    assert -row["strain_rate_per_s"] == pytest.approx(deck.loading.strain_rate, rel=0.02)
    # the reflected wave is the incident one, in tension
    assert row["eps_reflected"] == pytest.approx(-row["eps_incident"], rel=0.02)


def test_bar_energy_balance_on_an_elastic_specimen():
    """Energy given by the bars = what the specimen holds (no damping, nothing breaks)."""
    deck, sim, prog = make({"bars": True, "strain_rate": 200.0, "pulse_rise_time": 2e-6})
    h = run_rows(sim, prog, 12e-6, every=5)
    work = h["external_work_J"][-1]
    held = h["kinetic_J"][-1] + h["elastic_J"][-1]
    assert work > 0 and held == pytest.approx(work, rel=0.02)
    # the work is the net power of the two faces: int F_in V_in - F_out V_out dt
    p = h["force_input_N"] * h["v_input_m_per_s"] - h["force_output_N"] * h["v_output_m_per_s"]
    assert np.trapezoid(p, h["time_s"]) == pytest.approx(work, rel=0.05)
    # a rigid-specimen bound: the specimen never takes more than the incident wave brings
    incident = np.trapezoid(h["force_incident_N"] ** 2, h["time_s"]) / bar_properties(deck)[
        "impedance"]
    assert work < incident


# ---------------------------------------------------------------------------------------------
# a dynamic run with fracture does not depend on how it is cut into kernel calls

def test_fracturing_run_does_not_depend_on_the_call_size():
    out = {}
    for chunk in (1, 7):
        deck, sim, prog = make({"strain_rate": 700.0, "pulse_rise_time": 5e-6},
                               material={"tensile_strength": 7e6, "cohesion": 3.5e6})
        while sim.step < 400:
            sim.advance(min(chunk, 400 - sim.step))
        out[chunk] = (sim.rebuilds, sim.state.elements.pos.copy())
    assert out[1][0] > 0 and int(sim.acc[integrate.BROKEN_COUNT]) > 0
    assert out[1][0] == out[7][0]
    np.testing.assert_array_equal(out[1][1], out[7][1])


# ---------------------------------------------------------------------------------------------
# the command line

def test_sdec_run_hopkinson_writes_history_summary_and_cut(tmp_path):
    deck_path = tmp_path / "hop.toml"
    deck_path.write_text(
        '[specimen]\ndiameter = 0.008\nheight = 0.012\nradius_min = 0.3e-3\nradius_max = 0.7e-3\n'
        'elements = 300\ncompacity = 0.56\n'
        '[loading]\nprogramme = "hopkinson"\nstrain_rate = 500.0\npulse_rise_time = 4e-6\n'
        'duration = 16e-6\n[output]\nhistory_every = 5\nsnapshot_every = 50\n')
    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["run", str(deck_path), "-o", str(out), "-q",
                                 "--set", "output.axial_cut=1.5e-3"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    with open(out / "history.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS
    assert float(rows[-1]["time_s"]) >= 16e-6 - 1e-12
    assert max(float(x["stress_Pa"]) for x in rows) > 1e6
    res = tomllib.loads((out / "summary.toml").read_text())["result"]
    assert res["programme"] == "hopkinson" and "duration" in res["stop_reason"]
    for k in ("peak_stress_Pa", "strain_at_peak", "mean_strain_rate_before_peak_per_s",
              "face_force_ratio_at_peak", "broken_fraction_at_peak"):
        assert k in res, k
    assert res["peak_stress_Pa"] > 0 and res["strain_at_peak"] > 0
    assert 0 < res["mean_strain_rate_before_peak_per_s"] < 1.2 * 500
    cuts = sorted((out / "snapshots").glob("cut_*.vtu"))
    assert len(cuts) >= 2 and (out / "cut.pvd").is_file()
    assert len(sorted((out / "snapshots").glob("*.vtu"))) > len(cuts)
    # sdec plot makes the hopkinson figures
    pytest.importorskip("matplotlib")
    r = CliRunner().invoke(cli, ["plot", str(out)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    for name in ("forces.png", "stress_strain.png", "energy.png"):
        assert (out / name).is_file(), name
