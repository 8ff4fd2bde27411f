"""The import graph of sdec_cli, read from the sources with ``ast`` (nothing is imported): no
cycle among the modules, and the layering rules of the "must not import" column of
docs/architecture.md (kernels, deck, the numba-free driver modules, the calibrate package).

Every ``import`` / ``from ... import`` counts, at module level and inside functions alike: a
lazy import still ties the two modules together.  An import of ``sdec_cli.x.y`` is an edge to
that module only (not to its parent packages, which Python initialises first anyway).
"""

from __future__ import annotations

import ast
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


KERNELS = ("laws", "law_tail", "forces", "integrate", "neighbours", "grow", "partition")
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
