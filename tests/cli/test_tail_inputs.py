"""Inputs of the tail law refused by the commands that cannot use them (the deck's own checks
are in tests/bad_inputs/): exit 2, one message naming the key, nothing written."""

from pathlib import Path

from click.testing import CliRunner

from sdec_cli.cli import cli

TINY = Path(__file__).resolve().parents[2] / "decks" / "tiny.toml"


def test_calibrate_refuses_the_bilinear_law(tmp_path):
    out = tmp_path / "cal"
    r = CliRunner().invoke(cli, ["calibrate", str(TINY), "--samples", "2", "-o", str(out),
                                 "--set", "material.softening_law=bilinear"],
                           catch_exceptions=False)
    assert r.exit_code == 2, r.output
    assert "material.softening_law" in r.output and '"bilinear"' in r.output
    assert "by hand" in r.output and "Traceback" not in r.output
    assert not out.exists()
