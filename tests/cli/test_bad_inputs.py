"""The corpus tests/bad_inputs/: each broken input, the message it must give, exit 2, nothing
written.  A deck's first line `# expect: a | b` lists fragments of the message; `# set: k=v`
lines are passed as --set overrides."""

from pathlib import Path

import pytest
from click.testing import CliRunner

from sdec_cli.cli import cli

CORPUS = Path(__file__).resolve().parents[1] / "bad_inputs"
SPECIAL = {"empty.toml": ["is empty"], "binary.toml": ["binary"], "latin1.toml": ["UTF-8"]}
DECKS = sorted(CORPUS.glob("*.toml"))


def expectations(path: Path):
    if path.name in SPECIAL:
        return SPECIAL[path.name], []
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# expect: "), path
    frags = [f.strip() for f in lines[0][len("# expect: "):].split("|")]
    sets = [l[len("# set: "):].strip() for l in lines if l.startswith("# set: ")]
    return frags, sets


def test_corpus_is_large_enough():
    assert len(DECKS) >= 40


@pytest.mark.parametrize("path", DECKS, ids=[p.stem for p in DECKS])
def test_bad_input(path, tmp_path):
    frags, sets = expectations(path)
    args = [a for s in sets for a in ("--set", s)]
    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["run", str(path), "-o", str(out), "--quiet"] + args,
                           catch_exceptions=False)
    assert r.exit_code == 2, r.output
    for frag in frags:
        assert frag in r.output, (frag, r.output)
    assert "Traceback" not in r.output
    assert not out.exists(), "a rejected input must not write anything"
