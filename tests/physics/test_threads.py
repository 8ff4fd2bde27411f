"""The step gives the same bits on 1, 2, 16 and 64 threads (no race, one order for every sum:
sdec_cli.kernels.integrate.advance, sdec_cli.kernels.partition.incidence), and the same deck gives the same
result twice, also when thread 0 goes on alone (a busy machine, forced here).  numba allows
more threads than cores: a subprocess with NUMBA_NUM_THREADS=64."""

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

PROBE = """
import json, sys
sys.path[:0] = [{root!r}, {here!r}]
import numba
import numpy as np
from sdec_cli.kernels import integrate
from sdec_cli.deck import load_deck
from sdec_cli.commands.runner import simulate
from test_engine import digest, make_sim



def branches(threads, solo=False):
    # links soften and break, broken links touch again, never-linked pairs collide
    rng = np.random.default_rng(5)
    n = 200
    r = rng.uniform(0.3e-3, 0.9e-3, n)
    pos = rng.uniform(0, 0.01, (n, 3))
    sim = make_sim(pos, r, np.zeros(n), material={{"interaction_range": 1.0,
                                                  "tensile_strength": 3e7,
                                                  "cohesion": 6e7}})
    sim.state.elements.vel[:] = rng.standard_normal((n, 3)) * 2.0
    if solo:  # thread 0 goes on alone at the first meeting of every call
        sim.law = sim.law._replace(solo_share=-1.0, solo_after=0)
    numba.set_num_threads(threads)
    touched = 0
    for _ in range(40):
        sim.advance(50)
        touched = max(touched, int(sim.acc[integrate.TOUCHING]))
    states = np.bincount(sim.state.links.state, minlength=3).tolist()
    return digest(sim.state_arrays()), touched, states, sim.alone_steps


out = {{}}
for k in (1, 2, 16, 64, 64):
    deck = load_deck({deck!r}, [f"run.threads={{k}}", "loading.stop_strain=0.002"])
    s = simulate(deck)
    state, touched, states, _ = branches(k)
    out.setdefault(str(k), []).append({{
        "threads": s["run"]["threads"], "history": json.dumps(s["history"]),
        "broken": s["history"][-1]["links_broken"], "state": state, "touched": touched,
        "link_states": states}})
for k in (2, 16):
    state, _, _, alone = branches(k, solo=True)
    out["solo"] = out.get("solo", []) + [{{"threads": k, "state": state, "alone": alone}}]
print(json.dumps(out))
"""


@pytest.mark.slow
def test_1_2_16_and_64_threads_give_the_same_bits():
    code = PROBE.format(root=str(ROOT), here=str(HERE), deck=str(ROOT / "decks" / "tiny.toml"))
    env = dict(os.environ, NUMBA_NUM_THREADS="64")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = json.loads(done.stdout.strip().splitlines()[-1])
    ref = runs["1"][0]
    assert ref["broken"] > 0  # the run did break links (a real test)
    # every branch of the law ran: intact, softening and broken links, touching contacts
    assert ref["touched"] > 0 and all(c > 0 for c in ref["link_states"]), ref
    solo = runs.pop("solo")
    for row in solo:  # thread 0 alone after the first meeting: the same bits
        assert row["state"] == ref["state"], f"{row['threads']} threads, solo: another state"
        if platform.machine().lower() in ("x86_64", "amd64"):  # the team's clock
            assert row["alone"] == 2000, row
    for k, rows in runs.items():
        for row in rows:
            assert row["threads"] == int(k)
            assert row["history"] == ref["history"], f"{k} threads: another history"
            assert row["state"] == ref["state"], f"{k} threads: another state"
    assert len(runs["64"]) == 2  # and 64 threads twice: repeatable
