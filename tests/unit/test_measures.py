"""The fracture measures of programmes/measures.py on synthetic histories worked out by hand."""

import math

import numpy as np
import pytest

from sdec_cli.programmes import measures as m


def bilinear(n=101, peak=5e6, e1=33e9, e2=20e9, knee=0.15, nu=0.2):
    """A rise to the peak: stiffness e1 up to knee x peak, then e2 (tension damage)."""
    load = np.linspace(0.0, peak, n)
    eps_knee = knee * peak / e1
    strain = np.where(load <= knee * peak, load / e1, eps_knee + (load - knee * peak) / e2)
    radial = -nu * strain  # lateral contraction in tension
    return strain, load, radial


def test_elastic_moduli_fit_the_elastic_branch_only():
    strain, load, radial = bilinear()
    rise = np.arange(len(load))
    got = m.elastic_moduli(strain, load, radial, rise, load[-1])
    # 2-10 % of the peak: rows 2..10, all on the e1 branch
    assert got["elastic_fit_points"] == 9
    assert got["young_modulus_elastic_Pa"] == pytest.approx(33e9, rel=1e-12)
    assert got["poisson_ratio_elastic"] == pytest.approx(0.2, rel=1e-12)
    # the 10-40 % window of the old fit straddles the knee: a lower modulus (can fail)
    old = m.elastic_moduli(strain, load, radial, rise, load[-1], fit_range=(0.10, 0.40))
    assert old["young_modulus_elastic_Pa"] < 0.8 * 33e9


def test_elastic_moduli_in_compression_and_with_too_few_rows():
    strain, load, _ = bilinear()
    radial = 0.2 * strain  # compression: the specimen expands, the signed axial strain < 0
    got = m.elastic_moduli(strain, load, radial, np.arange(len(load)), load[-1], sign=-1.0)
    assert got["poisson_ratio_elastic"] == pytest.approx(0.2, rel=1e-12)
    few = m.elastic_moduli(strain[::20], load[::20], radial[::20], np.arange(6), load[-1])
    assert few["elastic_fit_points"] == 0 and "young_modulus_elastic_Pa" not in few


def test_work_of_fracture_is_the_area_under_stress_against_gauge_opening():
    # rises linearly to 5 MPa at 2 um, falls linearly to 0 at 12 um: 0.5 x 5e6 x 12e-6 = 30 J/m2
    w = np.arange(13) * 1e-6
    s = np.where(w <= 2e-6, 5e6 * w / 2e-6, 5e6 * (12e-6 - w) / 10e-6)
    got = m.work_of_fracture(w, s, 5e6)
    assert got["work_of_fracture_J_per_m2"] == pytest.approx(30.0, rel=1e-12)
    assert got["work_of_fracture_end_over_peak"] == pytest.approx(0.0, abs=1e-12)
    assert m.work_of_fracture(w[:1], s[:1], 5e6) == {}


def row(**kw):
    base = dict(softening_J=0.0, rupture_J=0.0, slip_J=0.0, damping_J=0.0, compaction_J=0.0,
                elastic_J=0.0, kinetic_J=0.0, external_work_J=0.0)
    base.update(kw)
    return base


def test_energy_split_per_section():
    pk = row(softening_J=2.0, rupture_J=1.0, slip_J=0.5, damping_J=0.25, elastic_J=4.0,
             external_work_J=8.0)
    end = row(softening_J=5.0, rupture_J=4.0, slip_J=1.5, damping_J=2.25, compaction_J=0.5,
              elastic_J=0.2, kinetic_J=0.05, external_work_J=13.5)
    got = m.energy_split(pk, end, section=0.5)
    assert got["split_bulk_J_per_m2"] == 6.0            # (2 + 1) / 0.5
    assert got["split_crack_J_per_m2"] == 12.0          # (9 - 3) / 0.5
    assert got["split_sliding_J_per_m2"] == 3.0
    assert got["split_damping_J_per_m2"] == 4.5
    assert got["split_damping_after_peak_J_per_m2"] == 4.0
    assert got["split_compaction_J_per_m2"] == 1.0
    assert got["split_stored_at_end_J_per_m2"] == pytest.approx(0.5)
    assert got["external_work_J_per_m2"] == 27.0
    parts = sum(v for k, v in got.items() if k.startswith("split_") and "after" not in k)
    assert parts == pytest.approx(got["external_work_J_per_m2"])  # the books close here


def post_peak(load, controlled=None, kinetic=None, elastic=1.0):
    load = np.asarray(load, float)
    n = len(load)
    c = np.arange(n, dtype=float) if controlled is None else np.asarray(controlled, float)
    k = np.zeros(n) if kinetic is None else np.asarray(kinetic, float)
    return m.followed(c, load, k, elastic, int(np.argmax(load)), float(load.max()))


def test_followed_to_the_stop():
    got = post_peak([0.5, 1.0, 0.8, 0.5, 0.2, 0.02])
    assert got["followed"] is True
    assert got["followed_down_to_over_peak"] == pytest.approx(0.02)
    assert got["not_followed_reason"] == ""


def test_a_drop_through_zero_is_not_followed():
    """The old measure (lowest stress after the peak below 5 % of it) took this as followed."""
    load = [0.5, 1.0, 0.9, -0.77, 0.01]
    got = post_peak(load)
    assert got["followed"] is False
    assert got["followed_down_to_over_peak"] == pytest.approx(0.9)
    assert "through zero" in got["not_followed_reason"]
    assert min(load[1:]) / max(load) <= 0.05  # what the old measure saw


def test_kinetic_energy_over_one_percent_is_a_dynamic_drop():
    got = post_peak([0.5, 1.0, 0.9, 0.6, 0.1, 0.02], kinetic=[0, 0, 0.001, 0.03, 0.0, 0.0])
    assert got["followed"] is False and got["not_followed_kind"] == "dynamic"
    assert got["followed_down_to_over_peak"] == pytest.approx(0.9)
    assert got["kinetic_max_after_peak_over_elastic_at_peak"] == pytest.approx(0.03)
    assert m.post_peak_class(got, np.arange(6.0), 1) == "dynamic drop"


def test_a_controlled_quantity_going_back_is_not_followed():
    # after the peak (row 1) the gauge rises by 9 in all; it goes back by 0.5 (5.6 % > 2 %)
    c = [0.0, 1.0, 2.0, 1.5, 4.0, 10.0]
    got = post_peak([0.5, 1.0, 0.8, 0.6, 0.2, 0.02], controlled=c)
    assert got["followed"] is False and got["not_followed_kind"] == "not followed"
    assert got["controlled_setback_over_rise"] == pytest.approx(0.5 / 9)
    assert got["followed_down_to_over_peak"] == pytest.approx(0.8)
    # by 0.1 (1.1 %): still monotone within the tolerance
    c2 = [0.0, 1.0, 2.0, 1.9, 4.0, 10.0]
    assert post_peak([0.5, 1.0, 0.8, 0.6, 0.2, 0.02], controlled=c2)["followed"] is True


def test_no_post_peak():
    got = post_peak([0.1, 0.5, 1.0])
    assert got["followed"] is False
    assert m.post_peak_class(got, np.arange(3.0), 2) == "not reached"
    assert post_peak([0.5, 1.0, 0.99, 0.98])["followed"] is False  # the stress did not fall


def test_post_peak_class_on_the_platen_strain():
    got = post_peak([0.5, 1.0, 0.8, 0.5, 0.2, 0.02])
    assert m.post_peak_class(got, np.array([1.0, 2.0, 2.5, 3.0, 3.5, 4.0]), 1) == "I"
    # the platen strain goes back from 2.5 to 1.8 (0.35 of the strain at the peak): class II
    snap = np.array([1.0, 2.0, 2.5, 2.0, 1.8, 2.2])
    assert m.post_peak_class(got, snap, 1) == "II"
    text = m.post_peak_text("II", got, "gauge")
    assert text.startswith("class II") and "snap-back" in text and "0.02" in text
    assert "sudden drop" not in text


def test_uniaxial_servo_run_is_judged_on_the_gauge():
    """A gauge-controlled tension history, class II: the gauge opens monotonically while the
    platen moves back; the old sentence said 'snap-back (sudden drop)' from the platen."""
    stress = [0.0, 2.5e6, 5e6, 4e6, 2e6, 0.5e6, 0.1e6]
    strain = [0.0, 0.8e-4, 1.6e-4, 1.5e-4, 1.4e-4, 1.5e-4, 1.6e-4]
    gauge = [0.0, 0.2e-6, 0.4e-6, 2e-6, 5e-6, 8e-6, 10e-6]
    rows = [row(axial_stress_Pa=s, axial_strain=e, radial_strain=-0.2 * e, gauge_opening_m=g,
                elastic_J=1.0) for s, e, g in zip(stress, strain, gauge)]
    got = m.uniaxial(rows, 1.0, np.arange(3), 0.0, "gauge", "tension", 1.0, False)
    assert got["followed"] is True and got["post_peak_class"] == "II"
    assert got["post_peak"].startswith("class II")
    # the area under stress against gauge opening, trapezoids by hand (J/m2, section 1)
    by_hand = (0.5 * 2.5e6 * 0.2e-6 + 0.5 * 7.5e6 * 0.2e-6 + 0.5 * 9e6 * 1.6e-6
               + 0.5 * 6e6 * 3e-6 + 0.5 * 2.5e6 * 3e-6 + 0.5 * 0.6e6 * 2e-6)
    assert got["work_of_fracture_J_per_m2"] == pytest.approx(by_hand, rel=1e-12)
    assert got["work_of_fracture_end_over_peak"] == pytest.approx(0.02)
    # platen control: the platen strain is the controlled quantity, and it went back; the
    # sentence stays the programme's (not overwritten here)
    plat = m.uniaxial(rows, 1.0, np.arange(3), 0.0, "platen", "tension", 1.0, False)
    assert "post_peak" not in plat and plat["post_peak_class"] == "not followed"
    assert "platen strain went back" in plat["not_followed_reason"]
    assert "followed" not in m.uniaxial(rows, 1.0, np.arange(3), 0.0, "gauge", "tension", 1.0,
                                        True)  # cycles: no post-peak judgement


def test_weighted_mean_and_elastic_ratio():
    assert m.weighted_mean([1.0, 3.0], [1.0, 3.0]) == 2.5
    assert m.weighted_mean([], []) == 0.0
    # measured = 0.35 nominal up to 20 % of the peak, then damage: the elastic ratio is 0.35
    load = np.linspace(0.0, 1.0, 51)
    nominal = 2.0 * load
    measured = np.where(load <= 0.2, 0.35 * nominal, 0.35 * 0.4 + 0.1 * (nominal - 0.4))
    got = m.elastic_ratio(nominal, measured, load, 1.0)
    assert got["points"] == 5  # loads 0.02..0.10
    assert got["ratio"] == pytest.approx(0.35, rel=1e-12)


def test_brazilian_centre_stress_at_the_peak():
    load = np.linspace(0.0, 1000.0, 51)
    nominal = 3.0 * load
    rows = [{"load_N": p, "splitting_stress_Pa": s, "centre_stress_x_weighted_Pa": 0.9 * s}
            for p, s in zip(load, nominal)]
    got = m.brazilian(rows, 3000.0)
    assert got["centre_stress_x_over_nominal_elastic"] == pytest.approx(0.9, rel=1e-12)
    assert got["centre_stress_x_at_peak_elastic_Pa"] == pytest.approx(2700.0, rel=1e-12)
    assert m.brazilian([{"load_N": 1.0}], 1.0) == {}
    assert math.isfinite(got["elastic_fit_points"])


def test_the_elastic_discs_centre_region_mean():
    """The Brazilian programme's elastic reference for its centre region (the elements within
    D/8 of the axis): the closed-form stresses of a disc under two opposite line loads
    (Hertz), averaged over that circle numerically, against the constants it uses."""
    from sdec_cli.programmes import brazilian

    r = 1.0
    a = 2 * brazilian.CENTRE_RADIUS * r
    xs = np.linspace(-a, a, 1601)
    x, y = np.meshgrid(xs, xs)
    inside = x * x + y * y <= a * a
    x, y = x[inside], y[inside]
    r1 = x * x + (r - y) ** 2
    r2 = x * x + (r + y) ** 2
    scale = 2.0 / math.pi  # 2P/(pi t), P = t = 1
    sx = -scale * (x * x * (r - y) / r1 ** 2 + x * x * (r + y) / r2 ** 2 - 1 / (2 * r))
    sz = -scale * ((r - y) ** 3 / r1 ** 2 + (r + y) ** 3 / r2 ** 2 - 1 / (2 * r))
    nominal = 2.0 / (math.pi * 2 * r)
    assert sx.mean() / nominal == pytest.approx(brazilian.CENTRE_ELASTIC_X, abs=2e-5)
    assert sz.mean() / nominal == pytest.approx(brazilian.CENTRE_ELASTIC_Z, abs=2e-5)
    assert brazilian.CENTRE_ELASTIC_X == pytest.approx(15 / 16, rel=1e-15)


def test_result_lines_say_what_each_number_is():
    res = {"young_modulus_elastic_Pa": 32.94e9, "poisson_ratio_elastic": 0.1951,
           "elastic_fit_range_of_peak": [0.02, 0.1], "work_of_fracture_J_per_m2": 38.91,
           "work_of_fracture_end_over_peak": -0.001, "split_bulk_J_per_m2": 7.5,
           "split_crack_J_per_m2": 21.4, "split_sliding_J_per_m2": 10.2,
           "split_damping_J_per_m2": 6.9}
    assert m.result_lines(res) == [
        "elastic range: E = 32.9 GPa, nu = 0.195 (fit over 2-10 % of the peak)",
        "work of fracture 38.9 J/m2 (stress against gauge opening, to 0.00 of the peak); split: "
        "bulk 7.5, crack 21.4, sliding 10.2, damping 6.9 J/m2"]
    assert m.result_lines({}) == []


def test_size_effect_fit_recovers_bazants_law_from_synthetic_strengths():
    """sigma_N = B f_t / sqrt(1 + d / d_0) at three sizes, three 'seeds' each with a scatter
    of +-1 %: B, d_0, the brittleness numbers and R^2 come back; without the scatter exactly;
    one size, or strengths growing with size, give no fit."""
    from sdec_cli.programmes import bending as bd

    ft, b, d0 = 5e6, 1.2, 0.025
    sizes = np.array([0.01, 0.02, 0.04])
    exact = b * ft / np.sqrt(1.0 + sizes / d0)
    fit = m.size_effect_fit(sizes, exact, tensile_strength=ft)
    assert fit["B"] == pytest.approx(b, rel=1e-9)
    assert fit["d0_m"] == pytest.approx(d0, rel=1e-9)
    assert fit["brittleness"] == pytest.approx(list(sizes / d0), rel=1e-9)
    assert fit["r_squared"] == pytest.approx(1.0, abs=1e-12)
    depth = np.repeat(sizes, 3)
    noisy = np.repeat(exact, 3) * np.tile([0.99, 1.0, 1.01], 3)
    fit = m.size_effect_fit(depth, noisy, tensile_strength=ft)
    assert fit["points"] == 9 and fit["sizes_m"] == list(sizes)
    assert fit["B"] == pytest.approx(b, rel=0.02)
    assert fit["d0_m"] == pytest.approx(d0, rel=0.1)
    assert 0.95 < fit["r_squared"] < 1.0
    # the G_f the fit implies: g(alpha) / (E C), C = (1 + 0) / ((B f_t)^2 d_0) here
    young, alpha = 30e9, 1.0 / 3.0
    exact_fit = m.size_effect_fit(sizes, exact)
    assert exact_fit["slope_per_Pa2_m"] == pytest.approx(1.0 / ((b * ft) ** 2 * d0), rel=1e-9)
    g = math.pi * alpha * bd.srawley_f(alpha) ** 2
    assert bd.lefm_shape(alpha) == pytest.approx(g)
    assert bd.size_effect_fracture_energy(exact_fit, alpha, young) == pytest.approx(
        g * (b * ft) ** 2 * d0 / young, rel=1e-9)
    assert "note" in m.size_effect_fit([0.02, 0.02], [3e6, 3.1e6])
    assert "note" in m.size_effect_fit(sizes, exact[::-1])
