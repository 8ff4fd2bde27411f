"""The programme registry is the one list of programmes: deck, templates, docs and CLI agree."""

from dataclasses import fields

from sdec_cli.deck import Loading, template
from sdec_cli.programmes import make_programme  # noqa: F401  (the registry's consumer)
from sdec_cli.programmes.registry import REGISTRY
from sdec_cli.programmes import _module


def test_every_declared_key_is_a_loading_key_and_every_key_has_a_reader():
    names = {f.name for f in fields(Loading)}
    used = set()
    for entry in REGISTRY.values():
        assert set(entry.keys) <= names, (entry.name, set(entry.keys) - names)
        used |= set(entry.keys)
    assert names - used == {"programme"}


def test_every_entry_resolves_to_a_class():
    for name, entry in REGISTRY.items():
        module, cls = entry.target.split(":")
        assert hasattr(_module(name), cls), name


def test_templates_show_only_their_programmes_keys():
    for name, entry in REGISTRY.items():
        text = template(name)
        loading = text.split("[loading]")[1].split("\n[")[0]
        keys = {line.lstrip("# ").split(" =")[0] for line in loading.splitlines()[1:]
                if " =" in line}
        for f in fields(Loading):
            shown = f.name in keys
            assert shown == (f.name == "programme" or f.name in entry.keys), (name, f.name)
