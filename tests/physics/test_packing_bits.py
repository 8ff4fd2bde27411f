"""The packings of existing decks do not change: SHA-256 of positions, radii and groups (and of
the quality report), re-recorded when the packing stopped using CPU-dispatched arithmetic
(sdec_cli/portable.py).  Every golden result and every cached packing depends on these bits.
Compared to the bit on every x86-64 machine with the recorded versions of Python, numpy and
numba (the CPU model does not matter); everywhere, the parallel kernels must give the bits of
the serial ones."""

import hashlib
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numba
import pytest

from sdec_cli.kernels import grow
from sdec_cli.deck import load_deck
from sdec_cli.specimen.growth import build_packing

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "regression"))
from golden import machine  # noqa: E402

RECORDED_ON = "x86_64 python 3.11 numpy 2.4.6 numba 0.68.1"

BOX = dict(shape="box", diameter=None, width=0.010, depth=0.008, height=0.010, radius_min=0.5e-3,
           radius_max=1e-3, size_law="uniform", elements=400, compacity=0.55)
FULLER = dict(shape="cylinder", diameter=0.02, width=None, depth=None, height=0.02,
              radius_min=0.45e-3, radius_max=2.35e-3, size_law="fuller", elements=1200,
              compacity=0.6)
# name: (arrays, quality)
RECORDED = {
    "tiny": ("1e909d8f78b185ac237b921006fd8bf65511428518dcaac0b3d2bdc986754dd2",
             "9d8918b3e64e53753f0180bb3ab65b8fae8e729f574dca1fc64856387a7554b4"),
    "box": ("d15ede0dcc29692f5f5c730e01b7c7175e4efa5bda35cbb4ae214b5fa2820878",
            "be6d3ea9e2cd4afb318f04cbdbbf0f42acbbac31b09b6c1e37b8acace75a399e"),
    "fuller": ("005bb1ada741e49d587f820bfedac4753d56bda2b2d8ec88bf69c5315bf6bf2c",
               "cd66855f9fd39b2d8e87f9d8b57f0f05f658b620bf0205914037497dffbc3684"),
}


def digest(p):
    h = hashlib.sha256()
    for a in (p.pos, p.radius, p.group):
        h.update(a.tobytes())
    q = hashlib.sha256(json.dumps(sorted((k, repr(v)) for k, v in p.quality.items())).encode())
    return h.hexdigest(), q.hexdigest()


def build(name):
    if name == "tiny":  # as `sdec run decks/tiny.toml` builds it
        deck = load_deck(ROOT / "decks" / "tiny.toml")
        return build_packing(deck.specimen, deck.run.seed, gamma=deck.material.interaction_range)
    return build_packing(SimpleNamespace(**(BOX if name == "box" else FULLER)), seed=3)


@pytest.fixture(scope="module")
def serial():
    return {name: digest(build(name)) for name in RECORDED}


@pytest.mark.parametrize("name", list(RECORDED))
def test_packing_bits_unchanged(serial, name):
    if machine() != RECORDED_ON:
        pytest.skip(f"recorded on {RECORDED_ON}, this is {machine()}: bits may differ")
    assert serial[name] == RECORDED[name], f"{name}: the packing (or its quality report) changed"


def test_parallel_kernels_give_the_serial_bits(serial, monkeypatch):
    """The growth on two threads (forced below grow.SERIAL_BELOW) gives the one-thread bits."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has a single thread here")
    monkeypatch.setattr(grow, "SERIAL_BELOW", 0)
    old = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        for name in ("tiny", "fuller"):
            assert digest(build(name)) == serial[name], name
    finally:
        numba.set_num_threads(old)
