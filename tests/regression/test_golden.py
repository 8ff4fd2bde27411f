"""Golden regression tier: the reference decks give what the recorded tree gave.

To the bit on every x86-64 machine with the recorded versions of Python, numpy and numba
(the CPU model does not matter: docs/architecture.md, "Determinism"); with other versions
within a relative 1e-3 of each summary value and of the stress history up to the peak, so a
1 % shift fails.  Regenerate only deliberately: ``python
tests/regression/golden.py``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from golden import CASES, GOLDEN, SUMMARY_KEYS, digest, machine, run_case

DATA = json.loads(GOLDEN.read_text())


@pytest.fixture(scope="module", params=[c[0] for c in CASES])
def case(request):
    name = request.param
    ref = DATA["cases"][name]
    hist, res = run_case(ref["deck"], ref["overrides"])
    return name, ref, hist, res


def test_same_bits_with_the_recorded_versions(case):
    name, ref, hist, _ = case
    if machine() != DATA["machine"]:
        pytest.skip(f"recorded with {DATA['machine']}, this is {machine()}: bits may differ")
    missing = [c for c in ref["history"] if c not in hist]
    assert not missing, f"history columns gone: {missing}"
    # columns added since the recording are not part of the golden bits
    assert digest({c: hist[c] for c in ref["history"]}) == ref["sha256"], (
        f"{name}: history differs from the golden bits")


def test_within_a_tenth_of_a_percent(case):
    name, ref, hist, res = case
    for k in SUMMARY_KEYS:
        if k in ref["summary"]:
            assert res[k] == pytest.approx(ref["summary"][k], rel=1e-3, abs=1e-12), (name, k)
    col = next(c for c in ("axial_stress_Pa", "stress_Pa", "splitting_stress_Pa",
                                 "max_tension_Pa") if c in hist)
    stress = np.asarray(ref["history"][col])
    got = np.asarray(hist[col])
    ipk = int(np.argmax(np.abs(stress)))
    assert len(got) > ipk
    scale = np.abs(stress).max()
    np.testing.assert_allclose(got[:ipk + 1], stress[:ipk + 1], rtol=0, atol=1e-3 * scale)


def test_a_one_percent_shift_fails():
    """The comparison above can fail: a 1 % change of a summary value is caught."""
    ref = DATA["cases"]["tiny-compression"]["summary"]["peak_stress_Pa"]
    assert 1.01 * ref != pytest.approx(ref, rel=1e-3)
