"""The import graph of sdec_cli, read from the sources with ``ast`` (nothing is imported): no
cycle among the modules, and the layering rules of the "must not import" column of
docs/architecture.md (kernels, deck, the numba-free driver modules, the calibrate package).

Every ``import`` / ``from ... import`` counts, at module level and inside functions alike: a
lazy import still ties the two modules together.  An import of ``sdec_cli.x.y`` is an edge to
that module only (not to its parent packages, which Python initialises first anyway).
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "sdec_cli"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imported_names(path: Path, module: str) -> set[str]:
    """Every absolute module name ``path`` imports; ``from a import b`` gives ``a.b`` too, so
    that a submodule imported that way can be recognised."""
    is_package = path.name == "__init__.py"
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = module.split(".")
                base = base[:len(base) - node.level + (1 if is_package else 0)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            names.add(source)
            names.update(f"{source}.{alias.name}" for alias in node.names)
    return names


def import_graph() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(edges between sdec_cli modules, top-level names of everything else each imports)."""
    modules = package_modules()
    edges: dict[str, set[str]] = {}
    external: dict[str, set[str]] = {}
    for module, path in modules.items():
        names = imported_names(path, module)
        targets = set()
        for name in names:
            if name == "sdec_cli" or name.startswith("sdec_cli."):
                # ``from sdec_cli.x import f`` also yields "sdec_cli.x.f": keep the longest
                # prefix that is a module
                while name not in modules:
                    name = name.rpartition(".")[0]
                if name != module:
                    targets.add(name)
        edges[module] = targets
        external[module] = {n.split(".")[0] for n in names if n and not n.startswith("sdec_cli")}
    return edges, external


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None: depth-first search with three colours."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(edges):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


def test_the_cycle_detector_finds_a_hand_made_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"x": {"y"}, "y": {"y"}}) == ["y", "y"]
    # a diamond is no cycle
    assert find_cycle({"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": set()}) is None


def test_the_graph_reader_sees_lazy_relative_and_from_imports(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("import os\nfrom . import sibling\n\ndef f():\n"
                   "    from sdec_cli.calibrate import report\n    import numba\n")
    names = imported_names(src, "sdec_cli.pkg.m")
    assert {"os", "numba", "sdec_cli.pkg.sibling", "sdec_cli.calibrate.report"} <= names
    edges, external = import_graph()
    assert "sdec_cli.calibrate" in edges["sdec_cli.jobs"]  # a function-level import
    assert "sdec_cli.runner" in edges["sdec_cli.calibrate.samples"]
    assert "numba" in external["sdec_cli._jit"]


def test_no_import_cycle():
    edges, _ = import_graph()
    cycle = find_cycle(edges)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


KERNELS = ("laws", "forces", "integrate", "neighbours", "grow", "partition")
NO_NUMBA = ("runner", "programmes", "calibrate", "plot", "jobs", "cli")


def _modules(*names: str) -> list[str]:
    """The sdec_cli modules called ``names``, a package with all its submodules."""
    mods = package_modules()
    return sorted(m for m in mods for n in names
                  if m == f"sdec_cli.{n}" or m.startswith(f"sdec_cli.{n}."))


RULES = [  # (modules, third-party packages, sdec_cli modules they must not import directly)
    pytest.param(_modules(*KERNELS), {"click", "h5py", "meshio"}, {"sdec_cli.deck"},
                 id="kernels: no click, h5py, meshio, deck"),
    pytest.param(_modules("deck"), {"numba", "click", "h5py", "meshio"}, set(),
                 id="deck: no numba, click, h5py, meshio"),
    pytest.param(_modules(*NO_NUMBA), {"numba"}, set(),
                 id="runner, programmes, calibrate, plot, jobs, cli: no numba"),
    pytest.param(_modules("calibrate"), set(),
                 {"sdec_cli.jobs", "sdec_cli.cli"} | {f"sdec_cli.{k}" for k in KERNELS},
                 id="calibrate: no jobs, cli, kernels"),
]


@pytest.mark.parametrize("modules, packages, internal", RULES)
def test_must_not_import(modules, packages, internal):
    assert modules
    edges, external = import_graph()
    bad = {m: sorted((external[m] & packages) | (edges[m] & internal)) for m in modules}
    bad = {m: v for m, v in bad.items() if v}
    assert not bad, f"forbidden imports: {bad}"


def test_lammps_is_for_the_benchmark_only():
    """The optional extra `lammps` serves benchmarks/bench_lammps.py; no sdec module and no
    test may import it (the tests run without it)."""
    tests = Path(__file__).resolve().parents[1]
    users = [str(p) for root in (PACKAGE, tests) for p in sorted(root.rglob("*.py"))
             if any(n.split(".")[0] == "lammps" for n in imported_names(p, "x"))]
    assert users == []
    bench = PACKAGE.parent / "benchmarks" / "bench_lammps.py"
    assert any(n.split(".")[0] == "lammps" for n in imported_names(bench, "x"))  # it can fail


# --------------------------------------------------------------------------------------------
# the programme contract (programmes/base.py): programmes drive the Simulation through its
# named methods and import no kernel; nothing outside programmes/ knows a programme's name

KERNEL_MODULES = {f"sdec_cli.{k}" for k in KERNELS + ("team", "_jit")}


def test_programmes_import_no_kernel_module():
    edges, external = import_graph()
    mods = _modules("programmes")
    assert len(mods) >= 6
    bad = {m: sorted(edges[m] & KERNEL_MODULES) for m in mods if edges[m] & KERNEL_MODULES}
    assert not bad, f"programmes importing kernel modules: {bad}"
    # the rule can fail: integrate is a kernel module the Simulation imports
    assert "sdec_cli.integrate" in edges["sdec_cli.simulation"] & KERNEL_MODULES


def _bc_uses(path: Path) -> list[int]:
    """Lines where ``path`` reaches into a Simulation's boundary arrays (``x.bc``)."""
    return [n.lineno for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Attribute) and n.attr == "bc"]


def test_programmes_set_motions_through_simulation_methods_only():
    mods = package_modules()
    bad = {m: _bc_uses(mods[m]) for m in _modules("programmes") if _bc_uses(mods[m])}
    assert not bad, f"programmes writing sim.bc (use Simulation.set_speed, hold...): {bad}"
    assert _bc_uses(mods["sdec_cli.simulation"])  # the check sees it where it is


WORDS = re.compile(r"\b(triaxial|hopkinson|brazilian)\b", re.I)  # no other meaning
# string constants outside programmes/ equal to a programme name, and why they may be
ALLOWED = {("sdec_cli.cracks", "tension"): "a crack's mode (cracks.MODE_NAMES), not a programme"}


def programme_names_in(path: Path, module: str, names) -> list[tuple[int, str]]:
    """(line, text) of the string constants of ``path`` that name a programme: equal to a
    name, or (not a docstring) holding one of the names with no other meaning as a word."""
    tree = ast.parse(path.read_text())
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                    ast.AsyncFunctionDef))
                  and n.body and isinstance(n.body[0], ast.Expr)
                  and isinstance(n.body[0].value, ast.Constant)}
    out = []
    for n in ast.walk(tree):
        if not (isinstance(n, ast.Constant) and isinstance(n.value, str)):
            continue
        if n.value in names and (module, n.value) not in ALLOWED:
            out.append((n.lineno, n.value))
        elif id(n) not in docstrings and WORDS.search(n.value):
            out.append((n.lineno, n.value[:40]))
    return out


def test_no_programme_name_outside_programmes():
    from sdec_cli.programmes.registry import NAMES

    mods = package_modules()
    outside = [m for m in mods if not m.startswith("sdec_cli.programmes")]
    bad = {m: found for m in outside if (found := programme_names_in(mods[m], m, NAMES))}
    assert not bad, f"programme names outside sdec_cli/programmes/: {bad}"


def test_the_name_scan_finds_a_name(tmp_path):
    src = tmp_path / "m.py"
    src.write_text('"""A docstring may say hopkinson."""\n\nif p == "tension":\n'
                   '    msg = f"the triaxial test {p}"\n')
    assert programme_names_in(src, "m", ("tension",)) == [(3, "tension"),
                                                          (4, "the triaxial test ")]


@pytest.mark.slow  # two interpreters
def test_the_declarations_import_no_numba():
    """deck, plot and every programme's class (its keys, checks, figures) load without numba:
    `sdec new`, `sdec check --no-build` and `sdec plot` stay light."""
    code = ("import sys\nimport sdec_cli.deck, sdec_cli.plot, sdec_cli.estimate\n"
            "from sdec_cli.programmes import programme_classes\n"
            "assert len(programme_classes()) >= 5\n"
            "print('numba' in sys.modules)\n")
    env = dict(os.environ, PYTHONPATH=str(PACKAGE.parent))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)
    assert out.stdout.strip() == "False", out.stderr
    out = subprocess.run([sys.executable, "-c", "import sys, sdec_cli.observables\n"
                          "print('numba' in sys.modules)"], capture_output=True, text=True,
                         env=env, check=True)
    assert out.stdout.strip() == "True"  # the probe sees numba when it is there
