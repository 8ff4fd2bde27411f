"""A run compiles the variant of the step kernel its deck needs (sdec_cli.kernels.integrate.variant):
in a fresh process, after a short run, the step kernel has one compiled signature, whose markers
are None for the passes the deck does not use; and in the kernel's source every pass that a
marker selects is called only under that marker's `is not None` test (the test numba prunes
before typing: a pass called otherwise would be compiled in every variant)."""

import ast
import inspect

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = str(ROOT / "decks" / "tiny.toml")

CHILD = """
import json, sys
from sdec_cli.cli import main
try:
    main(sys.argv[2:])
except SystemExit as e:
    assert not e.code, e.code
from sdec_cli.kernels import integrate
print(json.dumps([[str(t) for t in sig[-3:]] for sig in integrate.advance_variant.signatures]))
"""


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="nothing compiles")
@pytest.mark.parametrize("sets, markers", [
    ([], ["none", "none", "bool"]),
    (["material.rotations=free"], ["bool", "none", "bool"]),
    (["material.softening_law=bilinear"], ["none", "bool", "none"]),
    (["material.rotations=free", "material.softening_law=bilinear"], ["bool", "bool", "none"]),
])
def test_a_run_compiles_only_its_variant(tmp_path, sets, markers):
    args = ["run", TINY, "-o", str(tmp_path / "run"), "--quiet", "--set", "run.max_steps=20"]
    for s in sets:
        args += ["--set", s]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", CHILD, "-"] + args, capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=900)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [markers]


# the passes each marker selects (spin, mixed, paper: integrate.Variant)
SELECTED = {"spin": {"spin_elements", "spin_link_leaves", "spin_contact_leaves"},
            "mixed": {"law_leaves"}, "paper": {"link_leaves"}}


def guarded_calls(tree):
    """{called function name: the markers of the `if m is not None` tests around the call}"""
    found = {}

    def walk(node, guards):
        if isinstance(node, ast.If):
            t = node.test
            g = guards
            if (isinstance(t, ast.Compare) and isinstance(t.left, ast.Name)
                    and isinstance(t.ops[0], ast.IsNot)
                    and isinstance(t.comparators[0], ast.Constant)
                    and t.comparators[0].value is None):
                g = guards | {t.left.id}
            walk(t, guards)
            for n in node.body:
                walk(n, g)
            for n in node.orelse:
                walk(n, guards)
            return
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            found.setdefault(node.func.id, []).append(guards)
        for child in ast.iter_child_nodes(node):
            walk(child, guards)

    walk(tree, frozenset())
    return found


def test_every_selected_pass_is_called_under_its_marker():
    from sdec_cli.kernels import integrate

    kernel = integrate.advance_variant
    tree = ast.parse(inspect.getsource(getattr(kernel, "py_func", kernel)).lstrip())
    calls = guarded_calls(tree)
    for marker, passes in SELECTED.items():
        for name in passes:
            assert name in calls, name
            assert all(marker in g for g in calls[name]), (name, calls[name])
    # the check can fail: a pass called outside its marker's test is seen
    bad = ast.parse("def f(spin):\n    if spin is not None:\n        g()\n    g()\n")
    assert [frozenset({"spin"}), frozenset()] == guarded_calls(bad)["g"]
