"""The package layout: no import cycles, and data flows down the converter's stages.

Read from the source with ``ast`` (every import counts: module level, inside functions and under
``TYPE_CHECKING``), so a lazy import that closes a cycle is caught as well as a top-level one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lerobot_handshadow"

STAGES = ("depth", "recording", "hands", "lift", "camera_pose", "retarget", "dataset", "sample")
"""The converter's stage folders in data-flow order: a stage imports only the stages before it."""

SHARED = ("lerobot_handshadow.types", "lerobot_handshadow.console", "lerobot_handshadow.camera",
          "lerobot_handshadow.robot", "lerobot_handshadow.convert.errors")
"""What every stage may use: shared types, the console's logging, camera geometry, the robot, the
conversion's errors."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """Every module of the package → the package modules it imports."""
    graph: dict[str, set[str]] = {}
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:  # `from pkg import module` names a module
                    full = f"{node.module}.{alias.name}"
                    targets.add(full if full in modules else node.module)
            elif isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def _stage(module: str) -> int | None:
    parts = module.split(".")
    if parts[:2] == ["lerobot_handshadow", "convert"] and len(parts) > 2 and parts[2] in STAGES:
        return STAGES.index(parts[2])
    return None


def test_no_import_cycles() -> None:
    graph = _imports()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                cycles.append([*stack[stack.index(target):], target])
            elif target not in state:
                visit(target, [*stack, target])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_stages_import_only_earlier_stages_and_shared_code() -> None:
    wrong = []
    for module, targets in _imports().items():
        stage = _stage(module)
        if stage is None:
            continue
        for target in targets:
            target_stage = _stage(target)
            allowed = (target_stage is not None and target_stage <= stage) or target.startswith(SHARED)
            if not allowed:
                wrong.append(f"{module} imports {target}")
    assert not wrong, "stage imports against the data flow:\n" + "\n".join(sorted(wrong))


@pytest.mark.parametrize("stage", STAGES)
def test_every_stage_says_what_it_takes_and_gives(stage: str) -> None:
    init = PACKAGE / "convert" / stage / "__init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    assert "Takes" in doc and "gives" in doc.lower(), f"{init}: say what it takes and gives"


def test_only_the_plugin_entry_imports_live_mode() -> None:
    """``live`` sits on top (it imports the converter and the robot package); nothing in the package
    imports it back (the plugin entry ``lerobot_teleoperator_handshadow`` is outside it)."""
    wrong = [f"{m} imports {t}" for m, ts in _imports().items() if not m.startswith("lerobot_handshadow.live")
             for t in ts if t.startswith("lerobot_handshadow.live")]
    assert not wrong, "\n".join(wrong)


def test_shared_packages_do_not_import_the_converter_or_preview() -> None:
    shared = ("lerobot_handshadow.types", "lerobot_handshadow.console", "lerobot_handshadow.camera",
              "lerobot_handshadow.robot")
    above = ("lerobot_handshadow.convert", "lerobot_handshadow.preview")
    wrong = [f"{m} imports {t}" for m, ts in _imports().items() if m.startswith(shared)
             for t in ts if t.startswith(above)]
    assert not wrong, "\n".join(wrong)
