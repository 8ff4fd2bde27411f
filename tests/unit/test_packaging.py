"""pyproject.toml names what exists: every package-data pattern matches a file, every
package of sdec_cli is found by the package search."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]


def test_package_data_patterns_match_files():
    missing = [f"{package}: {pattern}"
               for package, patterns in SETUPTOOLS.get("package-data", {}).items()
               for pattern in patterns
               if not any((ROOT / package.replace(".", "/")).glob(pattern))]
    assert not missing, f"pyproject.toml ships files that do not exist: {missing}"


def test_every_package_is_found():
    from setuptools import find_packages

    found = set(find_packages(ROOT, include=SETUPTOOLS["packages"]["find"]["include"]))
    packages = {".".join(p.parent.relative_to(ROOT).parts)
                for p in (ROOT / "sdec_cli").rglob("__init__.py")}
    assert packages <= found, f"not shipped: {sorted(packages - found)}"
