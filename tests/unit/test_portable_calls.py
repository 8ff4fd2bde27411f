"""No CPU-dependent arithmetic in the modules that compute results (docs/architecture.md,
"Determinism"), read from the sources with ``ast``:

- no numpy function with CPU-specific loops (transcendentals, ``power``, ``hypot``), no BLAS or
  LAPACK (``@``, ``dot``, ``einsum``, ``linalg`` but the row norm with ``axis``, a plain sum of
  squares; ``polyfit``);
- no C-library transcendental (``math.exp``, ``math.log``, ``math.tan``, ...: glibc picks an FMA
  or an SSE2 variant by CPU, and they differ in the last bit), no ``**`` on floats (Python's and
  numpy's scalar ``**`` call the C library's ``pow``, even for ``x ** 2``);
- no random draw that goes through them (``rng.normal``, ``rng.weibull``, ...).

They go through ``sdec_cli.portable`` (scalars) and ``sdec_cli.kernels.portable_kernels`` (arrays)
instead.  Compiled kernels may raise to an integer literal power (numba multiplies).  Figures
are exempt.  ``test_the_rule_finds_each_kind`` shows the rule can fail."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "sdec_cli"
EXEMPT = {"portable.py", "portable_kernels.py", "plot.py", "calibrate/report.py"}
NUMPY = {"exp", "log", "log1p", "expm1", "log2", "log10", "exp2", "power", "float_power", "sin",
         "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh", "cbrt",
         "hypot", "dot", "vdot", "inner", "matmul", "einsum", "tensordot", "polyfit", "lstsq",
         "cross", "cov", "corrcoef", "convolve", "correlate", "outer_product", "kron"}
MATH = {"exp", "log", "log1p", "expm1", "log2", "log10", "pow", "sin", "cos", "tan", "asin",
        "acos", "atan", "atan2", "sinh", "cosh", "tanh", "gamma", "lgamma", "erf", "erfc",
        "hypot", "cbrt", "exp2", "dist"}
DRAWS = {"normal", "standard_normal", "lognormal", "weibull", "exponential",
         "standard_exponential", "gamma", "standard_gamma", "beta", "poisson", "laplace",
         "logistic", "gumbel", "rayleigh", "vonmises", "wald", "pareto", "power",
         "multivariate_normal", "binomial", "negative_binomial", "geometric", "standard_cauchy",
         "standard_t", "chisquare", "noncentral_chisquare", "f", "noncentral_f", "dirichlet",
         "hypergeometric", "logseries", "zipf", "triangular", "multinomial",
         "multivariate_hypergeometric"}
NUMPY_NAMES = ("np", "numpy")


def _compiled(fn: ast.FunctionDef) -> bool:
    for d in fn.decorator_list:
        name = d.func if isinstance(d, ast.Call) else d
        name = name.attr if isinstance(name, ast.Attribute) else getattr(name, "id", "")
        if "jit" in name:
            return True
    return False


def _int_const(e) -> bool:
    if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub):
        e = e.operand
    return isinstance(e, ast.Constant) and type(e.value) is int


def offences(source: str, name: str = "<src>") -> list[str]:
    tree = ast.parse(source)
    compiled = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef) and _compiled(fn):
            compiled.update(id(n) for n in ast.walk(fn))
    out = []
    for node in ast.walk(tree):
        line = f"{name}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.MatMult):
            out.append(f"{line} uses @")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            if _int_const(node.left) and _int_const(node.right):
                continue  # an integer
            if id(node) in compiled and _int_const(node.right):
                continue  # numba: repeated multiplication
            out.append(f"{line} uses ** (C pow)")
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            mod, attr = node.value.id, node.attr
            if mod in NUMPY_NAMES and attr in NUMPY:
                out.append(f"{line} calls np.{attr}")
            elif mod == "math" and attr in MATH:
                out.append(f"{line} calls math.{attr}")
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute) and \
                isinstance(node.value.value, ast.Name) and node.value.value.id == "np" and \
                node.value.attr == "linalg" and node.attr not in ("norm", "LinAlgError"):
            out.append(f"{line} calls np.linalg.{node.attr}")
        if isinstance(node, ast.ImportFrom) and node.module in ("math", "numpy", "cmath") and \
                any(a.name in MATH | NUMPY | {"*"} for a in node.names):
            out.append(f"{line} imports a CPU-dependent function from {node.module}")
        if isinstance(node, ast.Import) and any(a.name == "math" and a.asname for a in node.names):
            out.append(f"{line} renames math (the rule reads math.*)")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                node.func.id == "pow":
            out.append(f"{line} calls pow (C pow)")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            f = node.func
            if f.attr == "norm" and not any(k.arg == "axis" for k in node.keywords):
                out.append(f"{line} calls norm without axis (BLAS dot)")
            if f.attr == "dot" and not (isinstance(f.value, ast.Name) and f.value.id == "portable"):
                out.append(f"{line} calls .dot (BLAS)")
            if f.attr in DRAWS and not (isinstance(f.value, ast.Name) and f.value.id == "portable_kernels"):
                out.append(f"{line} draws .{f.attr} (C library inside)")
            if f.attr == "argsort" and not any(
                    k.arg == "kind" and isinstance(k.value, ast.Constant) and
                    k.value.value == "stable" for k in node.keywords):
                out.append(f"{line} argsort without kind=\"stable\" (ties in a CPU's order)")
    return out


def test_no_cpu_dependent_arithmetic_in_the_result_path():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel not in EXEMPT:
            found += offences(path.read_text(), rel)
    assert not found, "CPU-dependent arithmetic (use sdec_cli.portable):\n" + "\n".join(found)


def test_the_rule_finds_each_kind():
    for src in ("y = a @ b", "y = np.exp(x)", "y = np.linalg.inv(m)", "y = np.linalg.norm(v)",
                "y = radius ** 3", "y = x ** 2", "y = np.polyfit(x, y, 1)", "y = math.tan(a)",
                "y = rng.weibull(3.0, 10)", "y = np.hypot(a, b)", "from math import exp",
                "y = pow(x, 2)", "y = a.dot(b)", "y = np.random.default_rng(1).normal()",
                "y = numpy.exp(x)", "y = np.argsort(x)", "y = np.cov(x)", "import math as m"):
        assert offences(src), src
    for src in ("y = x * x", "y = np.linalg.norm(d, axis=1)", "y = 2 ** 31 - 1",
                "y = math.sqrt(3.0)", "y = rng.random(3)", "y = np.argsort(x, kind=\"stable\")",
                "y = portable_kernels.weibull(rng, 3.0, 10)", "from math import sqrt, isfinite",
                "@njit\ndef f(a):\n    return a[0] ** 2\n"):
        assert not offences(src), src
