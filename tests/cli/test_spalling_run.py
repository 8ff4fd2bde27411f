"""`sdec new spalling`, `sdec run` and `sdec plot` of a small spalling test end to end, and a
run stopped by its step limit that resumes to the same summary (the planes' tension series
goes through the checkpoint)."""

import csv
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli
from sdec_cli.programmes.spalling import COLUMNS

ROOT = Path(__file__).resolve().parents[2]
DECK = """
title = "small spalling test"
[specimen]
diameter = 0.006
height = 0.030
radius_min = 0.3e-3
radius_max = 0.6e-3
elements = 1200
compacity = 0.57
[material]
interaction_range = 1.4
stiffness_ratio = 0.18090558243332502
energy_factor = 0.474196723187686
softening_factor = 9.860473851891118
internal_friction = 4.0
tensile_strength = 3e6
cohesion = 8e6
[loading]
programme = "spalling"
pulse_stress = 20e6
pulse_rise_time = 2e-6
pulse_duration = 10e-6
duration = 40e-6
bar_diameter = 0.006
[output]
history_every = 4
snapshot_every = 0
"""


def cli_run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


@pytest.fixture(scope="module")
def deck(tmp_path_factory):
    path = tmp_path_factory.mktemp("deck") / "spall.toml"
    path.write_text(DECK)
    return path


@pytest.fixture(scope="module")
def done(deck, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "spall"
    r = cli_run(["run", str(deck), "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_template_is_a_spalling_deck():
    r = cli_run(["new", "spalling"])
    assert r.exit_code == 0
    loading = tomllib.loads(r.output)["loading"]
    assert loading["programme"] == "spalling" and "pulse_stress" in loading
    assert "strain_rate" not in loading and "bars" not in loading  # only the keys it reads


def test_run_writes_the_history_and_the_summary(done):
    out, output = done
    with open(out / "history.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS
    res = tomllib.loads((out / "summary.toml").read_text())["result"]
    for key in ("wave_speed_m_per_s", "pull_back_velocity_m_per_s", "spall_strength_Pa",
                "spall_plane_stress_Pa", "spall_plane_strain_rate_per_s", "spall_planes",
                "spall_plane_depths_m", "fragments", "nominal_strain_rate_per_s"):
        assert key in res, key
    assert res["spall_strength_Pa"] == pytest.approx(
        0.5 * 2500.0 * res["wave_speed_m_per_s"] * res["pull_back_velocity_m_per_s"])
    assert "spall strength" in output and "spall plane" in output and "fragment" in output


def test_plot_draws_the_rear_velocity(done):
    pytest.importorskip("matplotlib")
    out, _ = done
    r = cli_run(["plot", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "rear_velocity.png").stat().st_size > 0


@pytest.mark.slow
def test_a_run_stopped_by_the_step_limit_resumes_to_the_same_summary(deck, done, tmp_path):
    out = tmp_path / "limited"
    r = cli_run(["run", str(deck), "-o", str(out), "--quiet", "--set", "run.max_steps=200"])
    assert r.exit_code == 0, r.output
    r = cli_run(["run", str(deck), "-o", str(out), "--quiet", "--resume"])
    assert r.exit_code == 0, r.output
    ref = done[0]
    assert (out / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    a = tomllib.loads((out / "summary.toml").read_text())["result"]
    b = tomllib.loads((ref / "summary.toml").read_text())["result"]
    assert a == b
