"""The packings of existing decks do not change: SHA-256 of positions, radii and groups (and of
the quality report), recorded from the tree before the packing was made faster (commit
953c264).  Every golden result and every cached packing depends on these bits.  Compared to
the bit on the machine that recorded them (the bits of numpy's and libm's functions may differ
elsewhere); everywhere, the parallel kernels must give the bits of the serial ones."""

import hashlib
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numba
import pytest

from sdec_cli import grow
from sdec_cli.deck import load_deck
from sdec_cli.packing import build_packing

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "regression"))
from golden import machine  # noqa: E402

RECORDED_ON = "x86_64 rocketlake numpy 2.4.6 numba 0.68.1"

BOX = dict(shape="box", diameter=None, width=0.010, depth=0.008, height=0.010, radius_min=0.5e-3,
           radius_max=1e-3, size_law="uniform", elements=400, compacity=0.55)
FULLER = dict(shape="cylinder", diameter=0.02, width=None, depth=None, height=0.02,
              radius_min=0.45e-3, radius_max=2.35e-3, size_law="fuller", elements=1200,
              compacity=0.6)
# name: (arrays, quality)
RECORDED = {
    "tiny": ("838b1f745d4b01978160269f430a77b4d24e99d6c87820f7f386ff8cf4ac29ad",
             "9960d7dc59b758a9fc233e9dfc8549170576620d251f23e13f3585614379a7c9"),
    "box": ("35d710c6244801d2b45242fb8ac6c66154dfa67257c2c7abfe1af21b0db615c1",
            "a0ceb4ef24545a430ccdc132a478961a3362fba6aad910369e209a09426444ff"),
    "fuller": ("92bc34470ca029c4ee0a29776ff38a667de855fab5044452d8abe3aef9c940a6",
               "4c5894e13577210482a35eda4c2c23af38d6207e54bfd9cb71d2ba693a975926"),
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
