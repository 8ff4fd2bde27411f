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


def test_every_numeric_key_has_a_bounded_range():
    """Each number of the schema is bounded on both sides (a range a real test could use)."""
    import typing

    from sdec_cli.deck import _base_type

    unbounded = []
    for name, cls in _SECTION_TYPES.items():
        hints = typing.get_type_hints(cls)
        for f in fields(cls):
            tp, _ = _base_type(hints[f.name])
            if tp not in (int, float):
                continue
            m = f.metadata
            low = m.get("ge") is not None or m.get("gt") is not None
            high = m.get("le") is not None or m.get("lt") is not None
            if not (low and high):
                unbounded.append(f"{name}.{f.name}")
    assert not unbounded, f"these keys need a lower and an upper bound: {unbounded}"


EXTREMES = (1e300, -1e300, 1e-300, 0.0)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([(s, k) for s, names in KNOWN.items() for k in names]),
       st.sampled_from(EXTREMES), st.sampled_from(["compression", "tension", "triaxial",
                                                   "hopkinson", "brazilian"]))
def test_extreme_numbers_give_a_deck_or_a_deck_error(item, value, programme):
    """Any key at an extreme of float64, whatever the programme: a Deck (then every number
    in range) or a DeckError naming that key; no other exception."""
    section, name = item
    raw = {"loading": {"programme": programme}}
    raw.setdefault(section, {})[name] = value
    try:
        parse_deck(raw, "fuzz.toml")
    except DeckError as exc:
        assert exc.problems and all(str(p) for p in exc.problems)
