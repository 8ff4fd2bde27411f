"""The programme registry is the one list of programmes: deck, templates, docs and CLI agree,
and every programme follows the contract of programmes/base.py."""

from dataclasses import fields

import pytest

from sdec_cli.deck import Loading, template
from sdec_cli.programmes import loading_keys, programme_class, programme_classes
from sdec_cli.programmes.base import Key, Programme
from sdec_cli.programmes.registry import REGISTRY


def test_every_declared_key_is_a_loading_key_and_every_key_has_a_reader():
    names = {f.name for f in fields(Loading)}
    used = set()
    for cls in programme_classes():
        assert set(cls.keys) <= names, (cls.name, set(cls.keys) - names)
        used |= set(cls.keys)
    assert names - used == {"programme"}


def test_every_entry_resolves_to_a_programme_of_its_name():
    for name in REGISTRY:
        cls = programme_class(name)
        assert issubclass(cls, Programme) and cls.name == name, name
        assert all(isinstance(k, Key) for k in cls.keys.values()), name


def test_the_loading_schema_is_the_programmes_declarations():
    """Each [loading] field carries the default and metadata of its programme's Key."""
    keys = loading_keys()
    for f in fields(Loading):
        if f.name == "programme":
            continue
        assert f.default == keys[f.name].default and dict(f.metadata) == keys[f.name].metadata()


def test_a_key_declared_twice_differently_is_refused(monkeypatch):
    cls = programme_class("brazilian")
    loading_keys.cache_clear()
    other = Key(float, 2.0, "another strain rate", "1/s")
    monkeypatch.setattr(cls, "keys", dict(cls.keys, strain_rate=other))
    try:
        with pytest.raises(TypeError, match="strain_rate"):
            loading_keys()
    finally:
        monkeypatch.undo()
        loading_keys.cache_clear()


def test_templates_show_only_their_programmes_keys():
    for name in REGISTRY:
        reads = programme_class(name).keys
        text = template(name)
        loading = text.split("[loading]")[1].split("\n[")[0]
        keys = {line.lstrip("# ").split(" =")[0] for line in loading.splitlines()[1:]
                if " =" in line}
        for f in fields(Loading):
            shown = f.name in keys
            assert shown == (f.name == "programme" or f.name in reads), (name, f.name)
