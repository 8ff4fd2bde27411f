"""A first contact that shows concrete: the README's two fresh-machine commands, its main job
(the calibrated specimen), and a result line that says what each number is."""

import re
import tomllib
from pathlib import Path

from click.testing import CliRunner

from sdec_cli.cli import cli
from sdec_cli.commands.runner import result_line

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")


def quick_start() -> str:
    readme = (ROOT / "README.md").read_text()
    return readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]


def fenced_commands(text: str) -> list[str]:
    return re.findall(r"```sh\n(.*?)\n```", text, re.S)


def test_the_readme_installs_and_runs_the_calibrated_specimen_then_the_tests():
    commands = fenced_commands(quick_start())
    fresh = "python3 -m venv .venv && . .venv/bin/activate && pip install "
    assert commands[0] == fresh + ". && sdec run decks/compression-calibrated.toml"
    assert commands[1] == fresh + "'.[test]' && pytest -q"
    assert "sdec run decks/compression.toml" in commands  # the paper's Table 1, one further
    for deck in ("compression-calibrated.toml", "compression.toml"):
        r = CliRunner().invoke(cli, ["check", "--no-build", str(ROOT / "decks" / deck)])
        assert r.exit_code == 0, r.output


def test_the_readme_quotes_what_the_main_deck_is():
    deck = tomllib.loads((ROOT / "decks" / "compression-calibrated.toml").read_text())
    assert deck["loading"]["programme"] == "compression"
    assert deck["material"]["young_modulus"] == 30e9
    text = quick_start()
    # the result line it shows is the one sdec prints
    assert "E = 29.6 GPa (Young's modulus, fit over 10-40 % of the peak)" in text
    assert "peak stress 50.9 MPa (compressive strength)" in text


SUMMARY = {"programme": "compression", "peak_stress_Pa": 49.84e6, "strain_at_peak": 0.0022714,
           "fit_range_of_peak": [0.1, 0.4], "young_modulus_Pa": 30.06e9,
           "poisson_ratio": 0.2704, "post_peak": "softening"}


def test_the_result_line_says_what_each_number_is():
    line = result_line(SUMMARY)
    assert line == ("E = 30.1 GPa (Young's modulus, fit over 10-40 % of the peak), nu = 0.270 "
                    "(Poisson's ratio, same fit); peak stress 49.8 MPa (compressive strength) "
                    "at strain 2.27e-03; post-peak: softening")
    tension = dict(SUMMARY, programme="tension", peak_stress_Pa=5.0e6, young_modulus_Pa=3e10)
    assert "E = 30.0 GPa" in result_line(tension)
    assert "peak stress 5.00 MPa (tensile strength)" in result_line(tension)
    few = {k: v for k, v in SUMMARY.items() if k not in ("young_modulus_Pa", "poisson_ratio")}
    assert result_line(dict(few, fit_points=1)).startswith(
        "E and nu not measured (1 history rows within 10-40 % of the peak, 3 needed: lower "
        "output.history_every); peak stress 49.8 MPa")
    bare = {"programme": "hopkinson", "peak_stress_Pa": 123.4e6, "strain_at_peak": 0.004}
    assert result_line(bare) == ("peak stress 123 MPa (dynamic compressive strength) at strain "
                                 "4.00e-03")


def test_a_run_prints_the_result_line(tmp_path):
    r = CliRunner().invoke(cli, ["run", TINY, "-o", str(tmp_path / "run"), "--set",
                                 "output.snapshot_every=0"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    res = tomllib.loads((tmp_path / "run" / "summary.toml").read_text())["result"]
    line = result_line(res)
    assert line in r.stdout.splitlines()  # on stdout, as it is in run.log
    assert line in (tmp_path / "run" / "run.log").read_text().splitlines()
    assert "(Young's modulus, fit over 10-40 % of the peak)" in line
    assert "(compressive strength)" in line
