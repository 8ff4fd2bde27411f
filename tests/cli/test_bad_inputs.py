"""The corpus tests/bad_inputs/: each broken input, the message it must give, exit 2, nothing
written.  A deck's first line `# expect: a | b` lists fragments of the message; `# set: k=v`
lines are passed as --set overrides.  Hostile checkpoints (state.h5 with impossible
content) follow at the end."""

import shutil
from pathlib import Path

import numpy as np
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


# --------------------------------------------------------------------------------------------
# hostile checkpoints: state.h5 rewritten by sdec's own writer (a valid checksum), its content
# impossible for a run; --resume must refuse it (exit 2, nothing changed)

TINY = CORPUS.parents[1] / "decks" / "tiny.toml"
SHORT = ["--set", "run.max_steps=200", "--set", "run.checkpoint_every=100",
         "--set", "output.history_every=50", "--quiet"]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("state") / "run"
    r = CliRunner().invoke(cli, ["run", str(TINY), "-o", str(out)] + SHORT,
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return out


def _negative_masses(a, at):
    a["elements/mass"] = -np.ones_like(a["elements/mass"])


def _negative_step(a, at):
    at["step"], at["time"] = -5, -5 * at["dt"]


def _nan_position(a, at):
    a["elements/pos"][3, 1] = np.nan


def _clock_off(a, at):
    at["time"] = 2.0 * at["time"]


def _history_rows(a, at):
    at["history_rows"] = 1


def _link_to_nowhere(a, at):
    a["links/j"][0] = len(a["elements/radius"]) + 7


def _contact_to_nowhere(a, at):
    a["contacts/i"] = np.array([0], np.int32)
    a["contacts/j"] = np.array([-2], np.int32)
    for name, shape in (("fs", (1, 3)), ("fn", (1,)), ("slip_work", (1,)), ("fvec", (1, 3))):
        a[f"contacts/{name}"] = np.zeros(shape)


def _broken_in_future(a, at):
    a["links/broken_step"][0] = at["step"] + 1000
    a["links/state"][0] = 2


def _bad_code(a, at):
    a["links/state"][0] = 7


def _masses_of_another_build(a, at):
    a["elements/mass"] = a["elements/mass"] * 2.0


HOSTILE_STATES = {
    _negative_masses: "elements/mass must be > 0 everywhere, got (-1 at index 0)",
    _negative_step: "step -5 is negative",
    _nan_position: "elements/pos holds a non-finite number (nan at index 10)",
    _clock_off: "is not step x time step",
    _history_rows: "history_rows 1 cannot be made in 200 steps; expected 5 to 201",
    _link_to_nowhere: "links pair 0 joins elements",
    _contact_to_nowhere: "contacts pair 0 joins elements 0 and -2",
    _broken_in_future: "links/broken_step holds a step outside -1..200",
    _bad_code: "links/state holds codes outside 0..2 (7 at index 0)",
    _masses_of_another_build: "elements/mass differs from the specimen this deck builds",
}


@pytest.mark.parametrize("edit", list(HOSTILE_STATES), ids=[f.__name__[1:] for f in HOSTILE_STATES])
def test_hostile_state(edit, short_run, tmp_path):
    from sdec_cli.io.writers import read_state_h5, write_state_h5

    out = tmp_path / "run"
    shutil.copytree(short_run, out)
    arrays, attrs = read_state_h5(out / "state.h5")
    edit(arrays, attrs)
    write_state_h5(out / "state.h5", arrays, attrs)
    before = {p: p.stat().st_mtime_ns for p in sorted(out.rglob("*"))}
    r = CliRunner().invoke(cli, ["run", str(TINY), "-o", str(out), "--resume", "--set",
                                 "run.max_steps=400"] + SHORT[2:], catch_exceptions=False)
    assert r.exit_code == 2, r.output
    assert "state.h5" in r.output and HOSTILE_STATES[edit] in r.output, r.output
    assert "Traceback" not in r.output
    assert {p: p.stat().st_mtime_ns for p in sorted(out.rglob("*"))} == before


def test_the_state_of_a_run_resumes(short_run, tmp_path):
    """The checks refuse nothing a run writes (the same file rewritten unchanged)."""
    from sdec_cli.io.writers import read_state_h5, write_state_h5

    out = tmp_path / "run"
    shutil.copytree(short_run, out)
    write_state_h5(out / "state.h5", *read_state_h5(out / "state.h5"))
    r = CliRunner().invoke(cli, ["run", str(TINY), "-o", str(out), "--resume", "--set",
                                 "run.max_steps=400"] + SHORT[2:], catch_exceptions=False)
    assert r.exit_code == 0, r.output
