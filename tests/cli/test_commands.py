"""The commands as a user meets them: templates, every deck, docs, the run folder."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from sdec_cli.programmes.registry import NAMES as PROGRAMME_NAMES
from click.testing import CliRunner

from sdec_cli import __version__
from sdec_cli.cli import cli
from sdec_cli.deck import reference_markdown

ROOT = Path(__file__).resolve().parents[2]
DECKS = sorted((ROOT / "decks").glob("*.toml"))


def run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_version_and_module_entry_point():
    r = run(["--version"])
    assert r.exit_code == 0 and __version__ in r.output
    p = subprocess.run([sys.executable, "-m", "sdec_cli", "--version"], capture_output=True,
                       text=True)
    assert p.returncode == 0 and __version__ in p.stdout


@pytest.mark.parametrize("programme", PROGRAMME_NAMES)
def test_templates_pass_check(tmp_path, programme):
    r = run(["new", programme])
    assert r.exit_code == 0
    path = tmp_path / f"{programme}.toml"
    path.write_text(r.output)
    assert tomllib.loads(r.output)["loading"]["programme"] == programme
    r = run(["check", "--no-build", str(path)])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("deck", DECKS, ids=[d.name for d in DECKS])
def test_every_deck_passes_check(deck):
    r = run(["check", "--no-build", str(deck)])
    assert r.exit_code == 0, r.output
    assert "# resolved deck" in r.output


def test_required_decks_exist():
    names = {d.name for d in DECKS}
    assert {"compression.toml", "tension.toml", "hopkinson.toml", "tiny.toml"} <= names


def test_deck_reference_is_current():
    doc = (ROOT / "docs" / "deck.md").read_text()
    assert doc == reference_markdown(), "docs/deck.md is stale: run python -m sdec_cli.deck"


def test_every_command_has_help_and_is_in_readme():
    readme = (ROOT / "README.md").read_text()
    for name, command in cli.commands.items():
        assert command.help, name
        assert f"sdec {name}" in readme, f"README does not document `sdec {name}`"
        r = run([name, "--help"])
        assert r.exit_code == 0


def test_readme_states_exit_codes_and_run_folder():
    readme = (ROOT / "README.md").read_text()
    for item in ("deck.resolved.toml", "run.log", "history.csv", "snapshots.pvd",
                 "summary.toml", "state.h5", "Exit codes"):
        assert item in readme, item
