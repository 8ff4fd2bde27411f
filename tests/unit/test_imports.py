"""The import graph of sdec_cli, read from the sources with ``ast`` (nothing is imported): no
cycle among the modules, and every rule of the "must not import" column of
docs/architecture.md's module table, read from the doc itself (each word of the column has one
meaning here; a word it does not know fails), and a row for every module.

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
    assert "sdec_cli.calibrate" in edges["sdec_cli.commands.jobs"]  # a function-level import
    assert "sdec_cli.commands.runner" in edges["sdec_cli.calibrate.samples"]
    assert "numba" in external["sdec_cli._jit"]


def test_no_import_cycle():
    edges, _ = import_graph()
    cycle = find_cycle(edges)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


# --------------------------------------------------------------------------------------------
# the "must not import" column of docs/architecture.md's module table, read and checked row by
# row: the doc and the test cannot drift apart

DOC = PACKAGE.parent / "docs" / "architecture.md"
# what a word of the column forbids: third-party packages (or stdlib modules) by top-level name
IO_PACKAGES = {"h5py", "meshio", "tomli_w", "tomllib", "csv", "json", "pickle", "shutil",
               "click", "matplotlib"}
IO_MODULES = {"io"}  # the package: writers, runlog, folders, integrity, cracks, plot
PHYSICS_MODULES = {"simulation", "observables", "kernel_shares", "governor", "loop",
                   "specimen", "commands.runner", "commands.batch", "programmes", "calibrate"}


def _doc_names(cell: str) -> list[str]:
    """The module names of a table cell: `a.py`, `pkg/` (a package), `pkg/b.py`."""
    names = []
    for ref in re.findall(r"`([^`]+)`", cell):
        ref = ref.strip()
        if ref.endswith(".py") or ref.endswith("/"):
            name = ref.removesuffix(".py").removesuffix("/").replace("/", ".")
            name = name.removesuffix(".__init__")
            names.append(name if name.split(".")[0] == "sdec_cli" else f"sdec_cli.{name}")
    return names


def module_table(text: str | None = None) -> list[tuple[list[str], bool, str]]:
    """(module names, kernel?, "must not import" cell) of every row of the table "Modules"."""
    text = DOC.read_text() if text is None else text
    section = text.split("\n## Modules\n", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`"):
            continue
        rows.append((_doc_names(cells[0]), "[kernel]" in cells[0], cells[2]))
    return rows


def _members(name: str, modules) -> set[str]:
    """``name`` and, for a package, all its submodules."""
    return {m for m in modules if m == name or m.startswith(name + ".")}


def forbidden(cell: str, rows, modules) -> tuple[set[str], set[str]]:
    """(third-party or stdlib top-level names, sdec_cli modules) that ``cell`` forbids; a
    word it does not know is an error (so that the column holds only what is checked)."""
    kernels = set().union(*(_members(n, modules) for names, k, _ in rows if k for n in names))
    cell = re.sub(r"\([^)]*\)", "", cell)  # a parenthesis explains, it forbids nothing more
    external: set[str] = set()
    internal: set[str] = set()
    for word in (w.strip() for w in cell.split(",")):
        if word in ("—", ""):
            continue
        if word.startswith("as `"):  # as another row
            (other,) = _doc_names(word)
            (same,) = [c for names, _, c in rows if other in names]
            e, i = forbidden(same, rows, modules)
            external |= e
            internal |= i
        elif word in ("numba", "click", "h5py", "meshio", "matplotlib"):
            external.add(word)
        elif word in ("numba kernels directly", "the numba kernels directly"):
            internal |= kernels
        elif word == "deck":
            internal.add("sdec_cli.deck")
        elif word == "I/O":
            external |= IO_PACKAGES
            internal |= set().union(*(_members(f"sdec_cli.{m}", modules) for m in IO_MODULES))
        elif word == "physics":
            internal |= kernels | set().union(*(_members(f"sdec_cli.{m}", modules)
                                                for m in PHYSICS_MODULES))
        elif word in ("anything of sdec", "anything"):
            internal |= set(modules)
            if word == "anything":  # pure data: the standard library's dataclasses at most
                external.add("*")
        elif re.fullmatch(r"`[\w/.]+`", word):
            (name,) = _doc_names(word) or [f"sdec_cli.{word.strip('`')}"]
            internal |= _members(name, modules)
        else:
            raise AssertionError(f"docs/architecture.md: 'must not import' word {word!r} "
                                 "has no meaning in tests/unit/test_imports.py")
    return external, internal


ALLOWED_PURE = {"__future__", "dataclasses", "typing"}  # what "anything (pure data)" allows


def table_violations(rows, edges, external) -> dict[str, list[str]]:
    modules = set(edges)
    # the most specific row of a module decides (calibrate/samples.py over calibrate/)
    owner: dict[str, tuple[int, str]] = {}
    for names, _, cell in rows:
        for name in names:
            for m in _members(name, modules):
                if m not in owner or len(name) > owner[m][0]:
                    owner[m] = (len(name), cell)
    bad = {}
    for m, (_, cell) in sorted(owner.items()):
        packages, internal = forbidden(cell, rows, modules)
        internal = internal - {"sdec_cli"}  # the root package: Python imports it first anyway
        if "*" in packages:
            wrong = sorted((external[m] - ALLOWED_PURE) | (edges[m] & internal - {m}))
        else:
            wrong = sorted((external[m] & packages) | (edges[m] & internal - {m}))
        if wrong:
            bad[m] = wrong
    return bad


def test_every_module_has_a_row():
    rows = module_table()
    modules = set(package_modules())
    covered = set().union(*(_members(n, modules) for names, _, _ in rows for n in names))
    named = {n for names, _, _ in rows for n in names}
    assert not named - modules, f"rows for modules that do not exist: {sorted(named - modules)}"
    assert not modules - covered, ("modules without a row in docs/architecture.md's table: "
                                   f"{sorted(modules - covered)}")


def test_every_must_not_import_rule_of_the_table_holds():
    rows = module_table()
    assert len(rows) > 30
    edges, external = import_graph()
    bad = table_violations(rows, edges, external)
    assert not bad, f"forbidden imports (docs/architecture.md, 'must not import'): {bad}"


def test_the_table_reader_can_fail():
    """A hand-made table and graph: each kind of word of the column catches its import."""
    text = ("x\n## Modules\n\n| module | owns | must not import |\n|---|---|---|\n"
            "| `a.py` | | numba, `b` |\n| `k.py` [kernel] | | I/O, deck |\n"
            "| `b.py` | | numba kernels directly |\n| `p/` | | physics |\n"
            "| `p/q.py` | | as `a.py` |\n| `e.py` | | anything of sdec |\n"
            "| `deck.py` | | — |\n| `r.py` | | anything (pure data) |\n\n## Next\n")
    rows = module_table(text)
    assert [r[0] for r in rows][:2] == [["sdec_cli.a"], ["sdec_cli.k"]] and rows[1][1]
    mods = ["a", "k", "b", "p", "p.q", "e", "deck", "r", "io", "io.writers"]
    edges = {f"sdec_cli.{m}": set() for m in mods}
    external = {f"sdec_cli.{m}": set() for m in mods}
    assert table_violations(rows, edges, external) == {}
    edges["sdec_cli.a"] = {"sdec_cli.b"}
    edges["sdec_cli.k"] = {"sdec_cli.deck", "sdec_cli.io.writers"}
    external["sdec_cli.k"] = {"h5py", "numpy"}
    edges["sdec_cli.b"] = {"sdec_cli.k"}
    edges["sdec_cli.p"] = {"sdec_cli.k"}
    external["sdec_cli.p.q"] = {"numba"}
    edges["sdec_cli.e"] = {"sdec_cli.deck"}
    external["sdec_cli.r"] = {"dataclasses", "numpy"}
    assert table_violations(rows, edges, external) == {
        "sdec_cli.a": ["sdec_cli.b"],
        "sdec_cli.k": ["h5py", "sdec_cli.deck", "sdec_cli.io.writers"],
        "sdec_cli.b": ["sdec_cli.k"], "sdec_cli.p": ["sdec_cli.k"], "sdec_cli.p.q": ["numba"],
        "sdec_cli.e": ["sdec_cli.deck"], "sdec_cli.r": ["numpy"]}
    with pytest.raises(AssertionError, match="no meaning"):
        forbidden("numba, whatever else", rows, set(edges))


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

KERNEL_MODULES = {m for m in package_modules() if m.startswith("sdec_cli.kernels.")} | {
    "sdec_cli._jit"}


def _modules(*names: str) -> list[str]:
    """The sdec_cli modules called ``names``, a package with all its submodules."""
    mods = package_modules()
    return sorted(m for m in mods for n in names
                  if m == f"sdec_cli.{n}" or m.startswith(f"sdec_cli.{n}."))


def test_programmes_import_no_kernel_module():
    edges, external = import_graph()
    mods = _modules("programmes")
    assert len(mods) >= 6
    bad = {m: sorted(edges[m] & KERNEL_MODULES) for m in mods if edges[m] & KERNEL_MODULES}
    assert not bad, f"programmes importing kernel modules: {bad}"
    # the rule can fail: integrate is a kernel module the Simulation imports
    assert "sdec_cli.kernels.integrate" in edges["sdec_cli.simulation"] & KERNEL_MODULES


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
ALLOWED = {("sdec_cli.io.cracks", "tension"): "a crack's mode (cracks.MODE_NAMES), not a programme"}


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
    code = ("import sys\nimport sdec_cli.deck, sdec_cli.io.plot, sdec_cli.estimate\n"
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
