"""Three-point bending (sdec_cli/programmes/bending.py): the beam, its notch, supports and
nose; the CMOD on a displacement field made by hand; the handbook formulas against numbers
worked by hand; a small beam run end to end from the CLI."""

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli
from sdec_cli.deck import load_deck, parse_deck
from sdec_cli.specimen.links import build_links
from sdec_cli.specimen.geometry import Packing
from sdec_cli.programmes import bending as bd
from sdec_cli.state import BOTTOM, SPECIMEN, TOP

ROOT = Path(__file__).resolve().parents[2]


def _deck(**loading):
    raw = {"specimen": {"shape": "box", "width": 0.054, "depth": 0.006, "height": 0.012,
                        "radius_min": 0.45e-3, "radius_max": 0.5e-3, "elements": 0},
           "material": {"platen_links": "none"},
           "loading": {"programme": "bending", **loading}}
    return parse_deck(raw)


def _grid_packing(deck, r=0.5e-3):
    """A simple cubic packing of touching spheres filling the deck's box (not grown)."""
    s = deck.specimen
    xs = np.arange(-s.width / 2 + r, s.width / 2 - r + 1e-12, 2 * r)
    ys = np.arange(-s.depth / 2 + r, s.depth / 2 - r + 1e-12, 2 * r)
    zs = np.arange(r, s.height - r + 1e-12, 2 * r)
    pos = np.array([(x, y, z) for x in xs for y in ys for z in zs])
    n = len(pos)
    # the packing's own platens (whole faces), dropped by the programme
    pos = np.concatenate([pos, [[0.0, 0.0, -r]], [[0.0, 0.0, s.height + r]]])
    group = np.concatenate([np.zeros(n, np.int8), [BOTTOM], [TOP]]).astype(np.int8)
    return Packing(pos=pos, radius=np.full(len(pos), r), group=group, seed=1)


def test_the_beam_its_notch_supports_and_nose():
    deck = _deck(notch_to_depth=0.5)
    g = bd.beam(deck)
    assert g.span == pytest.approx(4 * 0.012) and g.notch == pytest.approx(0.006)
    assert g.notch_width == pytest.approx(1.05 * 2 * 1.4 * 0.5e-3)
    pk = _grid_packing(deck)
    out = bd.prepare_packing(deck, pk)
    spec = out.group == SPECIMEN
    p = out.pos[spec]
    # the notch is empty, the rest kept in its order and in place
    assert not np.any((np.abs(p[:, 0]) < g.notch_width / 2) & (p[:, 2] < g.notch))
    orig = pk.pos[pk.group == SPECIMEN]
    kept = ~((np.abs(orig[:, 0]) < g.notch_width / 2) & (orig[:, 2] < g.notch))
    assert np.array_equal(p, orig[kept]) and out.quality["notch_elements_removed"] == int(
        (~kept).sum()) > 0
    # groups ordered: specimen, supports (bottom), nose (top)
    n = int(spec.sum())
    assert np.all(out.group[:n] == SPECIMEN)
    sup = out.pos[out.group == BOTTOM]
    nose = out.pos[out.group == TOP]
    assert np.all(np.diff(out.group[n:]) >= 0)
    assert set(np.round(np.unique(np.sign(sup[:, 0])), 0)) == {-1.0, 1.0}
    for side in (-1, 1):
        x = sup[np.sign(sup[:, 0]) == side, 0]
        assert np.abs(x - side * g.span / 2).max() <= bd.STRIP_HALF_WIDTH * 0.5e-3 + 1e-12
    assert np.abs(nose[:, 0]).max() <= bd.STRIP_HALF_WIDTH * 0.5e-3 + 1e-12
    assert sup[:, 1].min() < -0.002 and sup[:, 1].max() > 0.002  # across the width
    # tangent: no overlap with the beam, and touching it (the grid's bottom is at z = 0)
    r = out.radius
    for grp, z, below in ((BOTTOM, -0.5e-3, True), (TOP, 0.012 + 0.5e-3, False)):
        idx = np.flatnonzero(out.group == grp)
        zs = out.pos[idx, 2]
        assert np.all(zs == zs[0])  # a rigid strip
        assert (zs[0] >= z - 1e-12 and zs[0] < 0.0) if below else (zs[0] <= z + 1e-12
                                                                    and zs[0] > 0.012)
        d = np.linalg.norm(out.pos[idx][:, None, :] - p[None, :, :], axis=2)
        gap = d - (r[idx][:, None] + r[:n][None, :])
        assert gap.min() > -1e-12 and gap.min() < 1e-9
    # no link to the supports or the nose (contact only)
    links, _, rep = build_links(out.pos, out.radius, out.group, deck.material, 0.054 * 0.006
                                * 0.012)
    assert rep.platen_links == 0
    assert np.all(out.group[links.i] == SPECIMEN) and np.all(out.group[links.j] == SPECIMEN)
    # none crosses the notch
    xi, xj = out.pos[links.i, 0], out.pos[links.j, 0]
    low = (out.pos[links.i, 2] < g.notch) & (out.pos[links.j, 2] < g.notch)
    assert not np.any(low & (xi * xj < 0))
    # the same packing with glued platen links would link them: the option is what removes them
    glued = replace(deck.material, platen_links="glued")
    assert build_links(out.pos, out.radius, out.group, glued, 1e-6)[2].platen_links > 0


def test_cmod_on_a_displacement_field_made_by_hand():
    rng = np.random.default_rng(3)
    g = bd.Beam(length=0.09, width=0.01, depth=0.02, span=0.08, notch=0.02 / 3,
                notch_width=0.003)
    pos0 = np.column_stack([rng.uniform(-0.045, 0.045, 20000), rng.uniform(-0.005, 0.005, 20000),
                            rng.uniform(0.0, 0.02, 20000)])
    pos0 = pos0[~((np.abs(pos0[:, 0]) < 0.0015) & (pos0[:, 2] < g.notch))]
    radius = np.full(len(pos0), 0.5e-3)
    left, right = bd.mouth_windows(pos0, radius, g)
    assert len(left) > 5 and len(right) > 5
    assert np.all(pos0[left, 0] < 0) and np.all(pos0[right, 0] > 0)
    assert np.all(pos0[np.concatenate([left, right]), 2] < 3 * 0.5e-3)
    # a rigid translation, the two halves turning about the notch tip by +-theta (the
    # mouth opens by 2 theta a_0), and noise away from the windows
    theta = 1e-4
    u = np.zeros_like(pos0)
    u[:] = (2e-6, -1e-6, -5e-6)
    side = np.sign(pos0[:, 0])
    u[:, 0] += side * theta * (g.notch - pos0[:, 2])
    u[:, 2] += side * theta * pos0[:, 0] * 0.0
    far = np.ones(len(pos0), bool)
    far[left] = far[right] = False
    u[far] += rng.normal(0, 1e-5, (int(far.sum()), 3))
    mean_lever = 0.5 * ((g.notch - pos0[right, 2]).mean() + (g.notch - pos0[left, 2]).mean())
    cmod = bd.cmod_of(pos0 + u, pos0, left, right)
    assert cmod == pytest.approx(2 * theta * mean_lever, rel=1e-9)
    assert cmod == pytest.approx(2 * theta * g.notch, rel=0.15)  # the mouth, within the window
    assert bd.cmod_of(pos0 + np.array([1e-3, 0, 0]), pos0, left, right) == pytest.approx(0.0,
                                                                                        abs=1e-15)


def test_handbook_formulas_against_numbers_worked_by_hand():
    # V_1(0) = 0.76 + 0.66; V_1(0.5) = 0.76 - 1.14 + 0.9675 - 0.255 + 2.64
    assert bd.tpi_v1(0.0) == pytest.approx(1.42, rel=1e-12)
    assert bd.tpi_v1(0.5) == pytest.approx(2.9725, rel=1e-12)
    # F(0) = 1.99 / sqrt(pi); at 0.5 the ASTM E399 factor f = 1.5 sqrt(pi alpha) F = 2.66
    assert bd.srawley_f(0.0) == pytest.approx(1.99 / math.sqrt(math.pi), rel=1e-12)
    assert 1.5 * math.sqrt(math.pi * 0.5) * bd.srawley_f(0.5) == pytest.approx(2.66, abs=0.005)
    g = bd.Beam(length=0.09, width=0.01, depth=0.02, span=0.08, notch=0.01, notch_width=0.003)
    # I = 0.01 x 0.02^3 / 12 = 6.667e-9; S^3/(48 E I) = 5.333e-8; S/(4 (5/6) G b d) = 1e-8
    assert bd.timoshenko_compliance(g, 30e9, 0.25) == pytest.approx(6.3333e-8, rel=1e-4)
    # 6 S a_0 V_1 / (E b d^2) = 6 x 0.08 x 0.01 x 2.9725 / (30e9 x 0.01 x 4e-4)
    assert bd.cmod_compliance(g, 30e9) == pytest.approx(1.189e-7, rel=1e-4)
    assert bd.nominal_strength(100.0, g) == pytest.approx(3e6, rel=1e-12)
    assert bd.nominal_strength(100.0, g, ligament=True) == pytest.approx(12e6, rel=1e-12)
    # the notch compliance: Simpson against a dense trapezoid of the same integral
    x = np.linspace(0.0, 0.5, 200001)
    f = np.array([bd.srawley_f(v) for v in x[::100]])
    xs = x[::100]
    integral = float(np.sum(0.5 * (xs[1:] * f[1:] ** 2 + xs[:-1] * f[:-1] ** 2) * np.diff(xs)))
    want = 4.5 * math.pi * 0.08 ** 2 * integral / (30e9 * 0.01 * 0.02 ** 2)
    assert bd.notch_compliance(g, 30e9) == pytest.approx(want, rel=1e-5)
    assert bd.notch_compliance(replace(g, notch=0.0), 30e9) == 0.0
    # work of fracture: a triangle 0 -> 100 N -> 0 over 2 mm
    assert bd.work_of_fracture([0.0, 100.0, 0.0], [0.0, 1e-3, 2e-3]) == pytest.approx(0.1)


TINY_BEAM = ["--set", "specimen.width=0.04", "--set", "specimen.depth=0.006",
             "--set", "specimen.height=0.008", "--set", "specimen.radius_min=0.3e-3",
             "--set", "specimen.radius_max=0.7e-3", "--set", "specimen.compacity=0.56",
             "--set", "loading.strain_rate=2.0",
             "--set", "loading.control=platen", "--set", "loading.stop_strain=0.004",
             "--set", "loading.stop_post_peak=0.0", "--set", "output.history_every=20",
             "--set", "run.max_steps=6000", "--quiet"]


TINY_SETS = [TINY_BEAM[k + 1] for k in range(0, len(TINY_BEAM) - 1, 2)]


@pytest.mark.slow
def test_a_small_beam_end_to_end(tmp_path):
    out = tmp_path / "beam"
    r = CliRunner().invoke(cli, ["run", str(ROOT / "decks" / "bending.toml"), "-o", str(out)]
                           + TINY_BEAM, catch_exceptions=False)
    assert r.exit_code == 0, r.output
    res = tomllib.loads((out / "summary.toml").read_text())["result"]
    assert res["programme"] == "bending"
    assert res["peak_load_N"] > 0 and res["cmod_at_peak_m"] > 0
    assert res["nominal_strength_Pa"] == pytest.approx(
        1.5 * res["peak_load_N"] * 0.032 / (0.006 * 0.008 ** 2))
    assert res["fit_points"] >= 3 and res["deflection_compliance_m_per_N"] > 0
    # the paper's blocked rotations: the elements take the moment as couples, the beam is
    # far stiffer than the handbook's (docs/bending.md); a model that carries the moment by
    # its links' axial forces would change these
    assert 0.0 < res["cmod_over_handbook_deck"] < 0.2
    assert 0.0 < res["yoke_over_timoshenko_with_notch_deck"] < 0.5
    assert 0.0 < res["section_moment_share_elastic"] < 0.1
    g = bd.beam(load_deck(ROOT / "decks" / "bending.toml", TINY_SETS))
    assert res["cmod_over_yoke_deflection_handbook"] == pytest.approx(
        bd.cmod_compliance(g, 1.0)
        / (bd.timoshenko_compliance(g, 1.0, 0.2) + bd.notch_compliance(g, 1.0)))
    head = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert {"load_N", "deflection_m", "cmod_m", "yoke_deflection_m"} <= set(head)
    assert "peak load" in r.output or "peak load" in (out / "run.log").read_text()
    assert res["stop_reason"]
    pytest.importorskip("matplotlib")
    r = CliRunner().invoke(cli, ["plot", str(out)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    for name in ("load_cmod.png", "load_deflection.png", "energy.png"):
        assert (out / name).stat().st_size > 1000, name


def test_section_moment_of_a_couple_made_by_hand():
    """Two links across x = 0 at z_c -+ h pulling and pushing by F: a sagging moment 2 F h,
    whichever end of a link is on the left."""
    from types import SimpleNamespace

    h, zc, f = 0.004, 0.01, 50.0
    pos0 = np.array([[-0.001, 0, zc - h], [0.001, 0, zc - h], [0.001, 0, zc + h],
                     [-0.001, 0, zc + h], [-0.003, 0, zc], [-0.002, 0, zc]])
    # link 0: i left, j right, bottom, the left part pulls the right one to the left;
    # link 1: i right, j left, top: the force of i (right) on j (left) is -x, so the left
    # part pushes the right one to +x; link 2 does not cross
    links = SimpleNamespace(i=np.array([0, 2, 4]), j=np.array([1, 3, 5]),
                            fvec=np.array([[-f, 0, 0], [-f, 0, 0], [7.0, 0, 0]]))
    sec = bd.section_links(pos0, links, 0.0)
    assert list(sec[0]) == [0, 1] and list(sec[1]) == [1.0, -1.0]
    assert bd.section_moment(pos0, links, sec, zc) == pytest.approx(2 * f * h)


def _cmod_args(steps):
    sets = [a for a in TINY_BEAM if a != "--quiet"]
    k = sets.index("loading.control=platen")
    sets[k] = "loading.control=cmod"
    return sets + ["--set", "loading.ramp_time=1e-4", "--set", "loading.strain_rate=0.5",
                   "--set", f"run.max_steps={steps}",
                   "--set", "run.checkpoint_every=0", "--quiet"]


@pytest.mark.slow
def test_cmod_control_follows_its_rate_and_resumes_to_the_bit(tmp_path):
    """The servo holds the CMOD to control_rate x d after the ramp; the run stopped at a step
    limit and resumed (the rollers' own boundary group included) writes the history of the
    uninterrupted run, byte for byte."""
    deck = str(ROOT / "decks" / "bending.toml")
    full, part = tmp_path / "full", tmp_path / "part"
    r = CliRunner().invoke(cli, ["run", deck, "-o", str(full)] + _cmod_args(4000),
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["run", deck, "-o", str(part)] + _cmod_args(2000),
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["run", deck, "-o", str(part), "--resume"] + _cmod_args(4000),
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert (part / "history.csv").read_bytes() == (full / "history.csv").read_bytes()
    lines = (full / "history.csv").read_text().splitlines()
    head = lines[0].split(",")
    rows = [dict(zip(head, map(float, ln.split(",")))) for ln in lines[1:]]
    rate = 0.5 * 0.008  # strain_rate x d, m/s of CMOD
    late = [r for r in rows if 1.5e-4 < r["time_s"] < 3.3e-4]  # after the ramp, to the peak
    assert len(late) >= 5
    for row in late:
        target = rate * (row["time_s"] - 0.5e-4)
        assert row["cmod_m"] == pytest.approx(target, rel=0.12), row["step"]


def _rows(table):
    """History rows from (step, time_s, load_N, force_imbalance) tuples."""
    return [dict(step=s, time_s=t, load_N=p, force_imbalance=f, deflection_m=0.0, cmod_m=0.0)
            for s, t, p, f in table]


# the start of a free-rotation run of decks/bending.toml under CMOD control before the
# start-up guard (time step 9.5e-8 s, half the first flexural period 9.7e-5 s): the nose's
# first contact makes a load of its own, the supports bearing nothing, and the load falls to
# nothing by step 1000
STARTUP = [(0, 0.0, 0.0, 0.0), (200, 1.9e-5, 20.98, 1.0), (400, 3.8e-5, 15.17, 1.0),
           (600, 5.7e-5, 8.854, 1.0), (800, 7.6e-5, 3.2, 1.0), (1000, 9.5e-5, 0.2342, 0.931)]
# then the beam bends, peaks and softens
BENDING = [(6000, 5.7e-4, 30.0, 0.05), (8000, 7.6e-4, 90.0, 0.02), (10000, 9.5e-4, 60.0, 0.1),
           (12000, 1.14e-3, 4.0, 0.2)]


SETTLE = 9.7e-5  # half the first flexural period of decks/bending.toml's beam, s


def _programme(**loading):
    prog = object.__new__(bd.Bending)
    prog.deck = _deck(ramp_time=5e-4, stop_post_peak=0.05, **loading)
    prog.peak, prog.peak_row = 0.0, None
    prog.control_mode, prog.g = "cmod", bd.beam(prog.deck)
    prog.settle = SETTLE
    return prog


def test_the_start_up_transient_is_not_the_peak():
    """The post-peak stop and the summary's peak skip the start-up (before half the first
    flexural period, or while the supports bear under half the nose's load): the run of the
    table stopped at step 1000 with its "peak" of 21 N; it now goes on to the beam's peak and
    stops after it."""
    prog = _programme()
    stops = [prog.update(r) for r in _rows(STARTUP)]
    assert not any(stops) and prog.peak_row is None
    # the plain peak tracking (every row counts) stops at step 1000: what the guard changes
    plain = _programme()
    plain.peak_counts = lambda row: True
    assert [bool(plain.post_peak_stop(r)) for r in _rows(STARTUP)][-1]
    # after the peak, the nose off the beam (no load at all) and back onto it (the supports
    # not bearing yet) is not the post-peak
    off = BENDING[:2] + [(8400, 8e-4, 0.0, 1.0), (8600, 8.2e-4, 3.0, 0.96)] + BENDING[2:]
    stops = [prog.update(r) for r in _rows(off)]
    assert stops[:5] == [""] * 5 and "below 0.05 of the peak" in stops[5]
    assert prog.peak == 90.0 and prog.peak_row["step"] == 8000
    rows = _rows(STARTUP + BENDING)
    assert bd.peak_index(rows, SETTLE) == 7
    assert bd.peak_index(_rows(STARTUP), SETTLE) == 1  # none past the start-up: all rows
    # a row whose supports bear under half the nose's load does not count, nor one too early
    assert not bd.past_startup(dict(time_s=1e-3, force_imbalance=0.6), SETTLE)
    assert bd.past_startup(dict(time_s=1e-3, force_imbalance=0.4), SETTLE)
    assert not bd.past_startup(dict(time_s=5e-5, force_imbalance=0.0), SETTLE)
    deck = load_deck(ROOT / "decks" / "bending.toml")
    assert bd.Bending.settle_time(deck) == pytest.approx(SETTLE, rel=0.01)


def test_the_elastic_fit_takes_the_quasistatic_rows_past_the_start_up():
    """Of the rising rows within 10-40 % of the peak, those of the start-up or of a beam
    vibrating (supports and nose out of balance by over 10 %) are left out."""
    table = STARTUP + [(6000, 5.7e-4, 12.0, 0.05), (7000, 6.6e-4, 20.0, 0.3),
                       (8000, 7.6e-4, 30.0, 0.02), (9000, 8.6e-4, 50.0, 0.01),
                       (10000, 9.5e-4, 100.0, 0.0), (11000, 1.05e-3, 30.0, 0.0)]
    rows = _rows(table)
    ipk = bd.peak_index(rows, SETTLE)
    assert ipk == 10
    # rows 1 (21 N, the start-up) and 7 (20 N, imbalance 0.3) are in the load window too
    assert list(bd.fit_rows(rows, ipk, SETTLE)) == [6, 8]
