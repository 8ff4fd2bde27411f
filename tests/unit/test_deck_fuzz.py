"""Property tests: random decks and --set values never produce anything but a Deck or a
DeckError (so the CLI never shows a traceback), and nothing is evaluated."""

import tomllib
from dataclasses import fields

import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sdec_cli.cli import cli
from sdec_cli.deck import Deck, apply_overrides, parse_deck, _SECTION_TYPES
from sdec_cli.errors import DeckError

KNOWN = {name: [f.name for f in fields(cls)] for name, cls in _SECTION_TYPES.items()}
scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                    st.booleans(), st.text(max_size=12),
                    st.sampled_from(["cylinder", "box", "uniform", "fuller", "paper", "affine",
                                     "compression", "tension", "hopkinson", ""]))
values = st.one_of(scalars, st.lists(scalars, max_size=3),
                   st.dictionaries(st.text(max_size=5), scalars, max_size=2))


@st.composite
def decks(draw):
    raw = {}
    for section, names in KNOWN.items():
        if draw(st.booleans()):
            keys = draw(st.lists(st.one_of(st.sampled_from(names), st.text(max_size=8)),
                                 max_size=5))
            raw[section] = {k: draw(values) for k in keys}
    if draw(st.booleans()):
        raw[draw(st.text(max_size=8))] = draw(values)
    return raw


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(decks())
def test_random_decks_give_a_deck_or_a_deck_error(raw):
    try:
        deck = parse_deck(raw, "fuzz.toml")
    except DeckError as exc:
        assert exc.problems and all(str(p) for p in exc.problems)
    else:
        assert isinstance(deck, Deck)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.text(max_size=40), max_size=4))
def test_random_overrides_never_crash(items):
    try:
        raw = apply_overrides({}, items)
        parse_deck(raw)
    except DeckError:
        pass


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=200))
def test_random_files_through_the_cli(tmp_path, data):
    path = tmp_path / "deck.toml"
    path.write_bytes(data)
    r = CliRunner().invoke(cli, ["check", "--no-build", str(path)])
    assert r.exit_code in (0, 2), r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(decks())
def test_random_toml_decks_through_the_cli(tmp_path, raw):
    try:
        text = tomli_w.dumps(raw)
    except (TypeError, ValueError):
        return
    tomllib.loads(text)
    path = tmp_path / "deck.toml"
    path.write_text(text)
    r = CliRunner().invoke(cli, ["check", "--no-build", str(path)])
    assert r.exit_code in (0, 2), r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
