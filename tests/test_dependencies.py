"""What the code imports is declared in pyproject.toml, and what is declared is imported.

Imports are read from the source (every ``import`` statement, at any depth, so lazy imports
count too) and mapped to the distributions that provide them with
:func:`importlib.metadata.packages_distributions`.
"""

from __future__ import annotations

import ast
import importlib.metadata
import re
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
FIRST_PARTY = {"dcs_gcs", "sitl", "tests", "conftest"} | {
    p.stem
    for p in (ROOT / "tests").rglob("*.py")  # helpers a test imports from its folder
}
#: Declared but imported by no module of ours, with the reason.
USED_INDIRECTLY = {
    "netcdf4": "xarray's engine for .nc files (xarray imports it)",
    "pint": "cf_xarray.units, the unit registry flow/units.py uses, imports it",
    "ruff": "the linter, run as a command",
    "pytest-timeout": "a pytest plug-in (pyproject's timeout option)",
    "pytest-xdist": "a pytest plug-in (pytest -n)",
    "pytest-textual-snapshot": "a pytest plug-in (the snap_compare fixture)",
}


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> tuple[set[str], dict[str, set[str]]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]

    def names(requirements: list[str]) -> set[str]:
        return {_normal(re.match(r"[A-Za-z0-9_.-]+", r).group()) for r in requirements}

    extras = {k: names(v) for k, v in project.get("optional-dependencies", {}).items()}
    return names(project["dependencies"]), extras


def _imports(folders: list[str]) -> dict[str, set[str]]:
    """Top-level third-party module -> the files importing it."""
    found: dict[str, set[str]] = {}
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in FIRST_PARTY:
                        found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def _distributions(modules: dict[str, set[str]]) -> dict[str, set[str]]:
    """Distribution -> files importing it; a module no distribution provides fails."""
    provided = importlib.metadata.packages_distributions()
    out: dict[str, set[str]] = {}
    for module, files in modules.items():
        dists = provided.get(module)
        assert dists, f"{module} (imported by {sorted(files)[0]}) is not installed"
        for dist in dists:
            out.setdefault(_normal(dist), set()).update(files)
    return out


def test_the_product_imports_only_what_it_declares():
    runtime, extras = _declared()
    used = _distributions(_imports(["dcs_gcs", "sitl"]))
    for dist, files in used.items():
        allowed = runtime | (extras["mavproxy"] if dist == "mavproxy" else set())
        assert dist in allowed, f"{dist} is imported by {sorted(files)} but not declared"
        if dist == "mavproxy":  # the optional extra: only the MAVProxy module needs it
            assert all(f.startswith("dcs_gcs/mavproxy/") for f in files), sorted(files)


def test_tests_and_benchmarks_import_only_what_the_test_extra_declares():
    runtime, extras = _declared()
    used = _distributions(_imports(["tests", "bench", "docs"]))
    for dist, files in used.items():
        assert dist in runtime | extras["test"], f"{dist} ({sorted(files)[0]}) is not declared"


@pytest.mark.parametrize("group", ["dependencies", "test", "mavproxy"])
def test_what_is_declared_is_imported(group):
    runtime, extras = _declared()
    declared = runtime if group == "dependencies" else extras[group] - runtime
    folders = ["dcs_gcs", "sitl"] if group != "test" else ["dcs_gcs", "sitl", "tests", "bench"]
    used = set(_distributions(_imports(folders)))
    unused = declared - used - set(USED_INDIRECTLY)
    assert not unused, f"declared in {group} but imported nowhere: {sorted(unused)}"
