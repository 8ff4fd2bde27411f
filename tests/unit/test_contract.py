"""Proof by use of the programme contract (programmes/base.py): a new programme is its module
and its registry entry, nothing else.  A toy programme (both platens pressed together at a
constant speed for ``loading.squeeze_time``) is put in ``sdec_cli/programmes/`` from a
temporary folder and registered in a fresh interpreter; with no other edit its key is in the
deck's schema, its template and docs/deck.md, its rule refuses a bad deck, the estimate
knows its duration, and it runs to its summary and result line."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

TOY = '''
from sdec_cli.errors import Problem
from sdec_cli.programmes.base import DAMPING, STRAIN_RATE, Key, Programme
from sdec_cli.state import BOTTOM, TOP

SQUEEZE_TIME = Key(float, 1e-5, "toy: how long both platens approach", "s", gt=0, le=1)


class Squeeze(Programme):
    name = "squeeze"
    keys = {"strain_rate": STRAIN_RATE, "damping": DAMPING, "squeeze_time": SQUEEZE_TIME}
    columns = ("time_s", "step", "force_top_N")
    strength_name = "squeeze strength"

    @classmethod
    def physics(cls, deck):
        if deck.loading.squeeze_time * deck.loading.strain_rate > 0.01:
            return [Problem("loading.squeeze_time", "squeezes the specimen by more than 1 %")]
        return []

    @classmethod
    def physical_duration(cls, deck):
        return deck.loading.squeeze_time

    def __init__(self, deck, sim, spec):
        super().__init__(deck, sim, spec)
        v = 0.5 * deck.loading.strain_rate * spec.height
        sim.ramp_to(BOTTOM, v, 0.0)
        sim.ramp_to(TOP, -v, 0.0)

    def observe(self):
        return dict(time_s=self.sim.time, step=self.sim.step,
                    force_top_N=float(self.sim.group_force(TOP)[2]))

    def update(self, row):
        return "squeezed" if row["time_s"] >= self.deck.loading.squeeze_time else ""

    def summary(self, rows):
        return {"programme": self.name, "peak_stress_Pa": max(r["force_top_N"] for r in rows),
                "strain_at_peak": 0.0}
'''

SCRIPT = '''
import json, sys
sys.path.insert(0, {root!r})
import sdec_cli.programmes as programmes
from sdec_cli.programmes import registry
programmes.__path__.append({folder!r})  # the new module, as if in sdec_cli/programmes/
entry = registry.Entry("squeeze", "toy:Squeeze", "a toy: both platens pressed together")
registry.REGISTRY["squeeze"] = entry
registry.NAMES = registry.NAMES + ("squeeze",)  # the registry line

from sdec_cli.deck import load_deck, reference_markdown, template
from sdec_cli.errors import DeckError
from sdec_cli.estimate import estimate
from sdec_cli.commands.runner import result_line, simulate

out = {{"template": template("squeeze"), "docs": reference_markdown()}}
tiny = {root!r} + "/decks/tiny.toml"
try:
    load_deck(tiny, ["loading.programme=squeeze", "loading.squeeze_time=0.01"])
except DeckError as exc:
    out["refused"] = str(exc)
deck = load_deck(tiny, ["loading.programme=squeeze", "loading.squeeze_time=2e-6",
                        "output.history_every=5"])
out["estimate_steps"] = estimate(deck).steps
res = simulate(deck)["result"]
out["result"] = {{k: v for k, v in res.items() if k != "history"}}
out["line"] = result_line(res)
print(json.dumps(out))
'''


@pytest.mark.slow  # an interpreter of its own, a short run
def test_a_new_programme_is_a_module_and_a_registry_line(tmp_path):
    (tmp_path / "toy.py").write_text(textwrap.dedent(TOY))
    script = SCRIPT.format(root=str(ROOT), folder=str(tmp_path))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "squeeze_time = 1e-5" in out["template"]
    assert "strain_rate" in out["template"] and "stop_strain" not in out["template"]
    assert "`squeeze_time`" in out["docs"] and "*(read by: squeeze)*" in out["docs"]
    assert "loading.squeeze_time" in out["refused"] and "more than 1 %" in out["refused"]
    assert out["estimate_steps"] > 0
    assert out["result"]["programme"] == "squeeze"
    assert out["result"]["stop_reason"] == "squeezed"
    assert "(squeeze strength)" in out["line"]
