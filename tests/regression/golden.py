"""The golden regression tier: what each reference deck gives, recorded from a known tree.

``python tests/regression/golden.py`` rewrites ``golden.json`` (do it only deliberately, when a
change of results is intended, and say so in the commit); ``--add`` records only the cases
that are not in it yet (a new feature's reference run).  For each case it stores the
history (every column, full precision), a SHA-256 of its bits, and the summary values;
:mod:`test_golden` compares a fresh in-memory run against it: to the bit wherever the versions
of Python, numpy and numba are those recorded (any x86-64 CPU), within 1e-3 (so a 1 % shift
fails) with other versions.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
GOLDEN = HERE / "golden.json"

# (name, deck, overrides): short enough for the test suite, long enough to cross each branch
# (elastic, softening, rupture, post-peak; the Hopkinson pulse through the specimen)
CASES = [
    ("tiny-compression", "decks/tiny.toml", []),
    ("tiny-tension", "decks/tiny.toml", ["loading.programme=\"tension\"",
                                          "loading.stop_strain=0.002",
                                          "loading.stop_post_peak=0.3"]),
    ("compression", "decks/compression.toml", []),
    ("tension-calibrated", "decks/compression-calibrated.toml",
     ["loading.programme=\"tension\"", "run.max_steps=7500"]),
    ("hopkinson", "decks/hopkinson.toml", ["specimen.elements=1500", "run.max_steps=600"]),
    ("hopkinson-bars", "decks/hopkinson.toml", ["specimen.elements=1500", "run.max_steps=600",
                                                "loading.bars=true"]),
    ("tiny-compression-2-threads", "decks/tiny.toml", ["run.threads=2"]),
    # recorded later, with the features they check (python tests/regression/golden.py --add)
    ("fracture-tension-gauge", "decks/fracture.toml",
     ["loading.programme=\"tension\"", "loading.control=\"gauge\"", "run.max_steps=4000"]),
    ("fracture-compression", "decks/fracture.toml", ["run.max_steps=6000"]),
    ("tiny-triaxial", "decks/tiny.toml", ["loading.programme=\"triaxial\"",
                                          "loading.confining_pressure=5e6",
                                          "run.max_steps=8000"]),
    ("tiny-cyclic", "decks/tiny.toml", ["loading.cycle_strain=0.0005", "run.max_steps=8000"]),
    ("brazilian", "decks/brazilian.toml", ["specimen.elements=1500", "run.max_steps=4000"]),
    # the kernel variants (integrate.variant): free rotations, the tail law, both
    ("tiny-free-rotations", "decks/tiny.toml", ["material.rotations=\"free\""]),
    ("tiny-tension-tail", "decks/tiny.toml", ["loading.programme=\"tension\"",
                                              "material.softening_law=\"bilinear\"",
                                              "loading.stop_strain=0.002",
                                              "loading.stop_post_peak=0.3"]),
    ("tiny-free-tail", "decks/tiny.toml", ["material.rotations=\"free\"",
                                           "material.softening_law=\"bilinear\""]),
    ("spalling", "decks/spalling.toml", []),
    ("spalling-rate-law", "decks/spalling.toml", ["material.rate_law=\"power\"",
                                                  "material.rate_filter_time=1e-6",
                                                  "loading.pulse_duration=13.9e-6"]),
]

SUMMARY_KEYS = ("peak_stress_Pa", "strain_at_peak", "young_modulus_Pa", "poisson_ratio",
                "dissipated_J", "damping_dissipated_J", "broken_links_final",
                "spall_strength_Pa", "spall_plane_stress_Pa")


def machine() -> str:
    """What the bits depend on: the architecture and the versions of Python, numpy and numba.

    Not the CPU model: the results go through no CPU-dispatched code (docs/architecture.md,
    "Determinism"), so every x86-64 machine with these versions gives the recorded bits."""
    import numba

    py = ".".join(platform.python_version_tuple()[:2])
    return f"{platform.machine()} python {py} numpy {np.__version__} numba {numba.__version__}"


def run_case(deck_rel: str, overrides: list[str]) -> tuple[dict, dict]:
    from sdec_cli.deck import load_deck
    from sdec_cli.commands.runner import simulate

    deck = load_deck(str(ROOT / deck_rel), overrides)
    summary = simulate(deck)
    rows = summary.pop("history")
    cols = list(rows[0])
    hist = {c: [float(r[c]) for r in rows] for c in cols}
    return hist, summary["result"]


def digest(hist: dict) -> str:
    h = hashlib.sha256()
    for c in hist:
        h.update(c.encode())
        h.update(np.asarray(hist[c], np.float64).tobytes())
    return h.hexdigest()


def main(add_only: bool = False) -> None:
    """Record every case, or with ``add_only`` only those not in golden.json yet."""
    out = {"machine": machine(), "cases": {}}
    if add_only:
        out = json.loads(GOLDEN.read_text())
        if out["machine"] != machine():
            sys.exit(f"golden.json was recorded on {out['machine']}: record new cases there")
    for name, deck, over in CASES:
        if name in out["cases"]:
            continue
        hist, res = run_case(deck, over)
        out["cases"][name] = {
            "deck": deck, "overrides": over, "sha256": digest(hist), "history": hist,
            "summary": {k: res[k] for k in SUMMARY_KEYS if k in res}}
        print(name, len(hist["step"]), "rows", out["cases"][name]["summary"], file=sys.stderr)
    GOLDEN.write_text(json.dumps(out, indent=0))


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main(add_only="--add" in sys.argv[1:])
