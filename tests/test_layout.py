"""The import rules of the layout (README, "Layout"): the science imports no MAVLink and no
UI, the link no science beyond its data types, the SITL nothing of the ground station.

Every ``import`` statement counts, at any depth (a lazy import inside a function too).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
#: The science: what the planner and the analysis are made of (and their figures).
SCIENCE = {
    "errors", "progress", "jsonfile", "geo", "spec", "plan", "flow", "pod", "reconstruct",
    "sensing", "trajectory", "ordering", "planner", "planner_process", "analysis", "sweep", "viz",
    "hermite", "interrupt", "retime",
}  # fmt: skip
FRONT_ENDS = {"cli", "tui", "mavproxy"}
#: Third-party libraries of the vehicle link and of the user interfaces.
LINK_LIBRARIES = {"pymavlink", "mavsdk", "MAVProxy"}
UI_LIBRARIES = {"textual", "rich", "MAVProxy"}
#: What each part may import of ours: dcs_gcs subpackages (or "sitl"); None: anything.
ALLOWED: dict[str, set[str] | None] = {
    **{name: SCIENCE for name in SCIENCE},
    "link": {"errors", "progress", "jsonfile", "geo", "spec", "plan", "flow", "mission"},
    "mission": {"errors", "jsonfile", "geo", "spec", "plan", "flow", "sitl"},
    "cli": None,
    "tui": SCIENCE | {"link", "mission", "sitl", "tui"},
    "mavproxy": SCIENCE | {"link", "mission", "mavproxy"},
    "sitl": {"errors", "flow", "geo"},
}
FORBIDDEN_LIBRARIES = {
    **{name: LINK_LIBRARIES | UI_LIBRARIES for name in SCIENCE},
    "link": UI_LIBRARIES,
    "mission": UI_LIBRARIES | {"mavsdk"},
    "sitl": UI_LIBRARIES | {"mavsdk"},
    "tui": {"MAVProxy", "mavsdk"},
    "mavproxy": {"textual", "rich"},
    "cli": {"MAVProxy", "textual", "rich"},
}


def _part(path: Path) -> str:
    """``flow``, ``link``, ... for a module of dcs_gcs; ``sitl`` for the SITL."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return "sitl" if parts[0] == "sitl" else parts[1]


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every absolute import in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
    return out


def _target(module: str) -> str | None:
    """The part of ours ``module`` is in (None: not ours)."""
    parts = module.split(".")
    if parts[0] == "sitl":
        return "sitl"
    if parts[0] == "dcs_gcs":
        return parts[1] if len(parts) > 1 else "dcs_gcs"
    return None


MODULES = sorted(
    p for p in [*(ROOT / "dcs_gcs").rglob("*.py"), *(ROOT / "sitl").rglob("*.py")]
    if p != ROOT / "dcs_gcs" / "__init__.py"
)  # fmt: skip


def test_every_part_has_rules():
    parts = {_part(p) for p in MODULES}
    assert parts <= set(ALLOWED) and parts <= set(FORBIDDEN_LIBRARIES), parts - set(ALLOWED)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_follow_the_layout(path):
    part = _part(path)
    allowed, forbidden = ALLOWED[part], FORBIDDEN_LIBRARIES[part]
    for line, module in _imports(path):
        where = f"{path.relative_to(ROOT)}:{line} imports {module}"
        target = _target(module)
        if target is None:
            top = module.split(".")[0]
            assert top in sys.stdlib_module_names or top not in forbidden, where
        elif target not in ("dcs_gcs", part) and allowed is not None:
            assert target in allowed, where


def test_the_rules_can_fail(tmp_path):
    """A science module that imported pymavlink, or a SITL module the planner, would break
    them (the checks above are not vacuous)."""
    assert "pymavlink" in FORBIDDEN_LIBRARIES["analysis"]
    assert "planner" not in ALLOWED["sitl"] and "analysis" not in ALLOWED["link"]
    fake = tmp_path / "x.py"
    fake.write_text("def f():\n    from dcs_gcs.planner import plan_mission\n")
    assert _imports(fake) == [(2, "dcs_gcs.planner")] and _target("dcs_gcs.planner") == "planner"
