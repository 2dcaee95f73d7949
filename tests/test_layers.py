"""The package's layers, checked from the source: every import (function-level ones included) goes down.

errors, progress < motion (numpy) < io (file formats) < model (torch networks) < diffusion (DDIM, predictors)
< transfer | eval | train < pipeline (one module per command) < cli. A module imports its own package or a lower
layer; packages of one layer do not import each other; no two modules import each other, however indirectly.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "momo_tools"
LAYERS = {
    "": 0,
    "errors": 0,
    "progress": 0,
    "assets": 0,
    "motion": 1,
    "io": 2,
    "model": 3,
    "diffusion": 4,
    "transfer": 5,
    "eval": 5,
    "train": 5,
    "pipeline": 6,
    "cli": 7,
}
TORCH_FREE = ("motion",)  # besides the convert path, which test_convert runs with torch absent


def module_name(path: Path) -> str:
    parts = ("momo_tools",) + path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in PACKAGE.rglob("*.py")}


def imports(name: str) -> set[str]:
    """Every momo_tools module `name` imports anywhere in its source (a `from package import module` names the
    module, a `from module import thing` the module)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base)
    return {module for module in found if module in MODULES and module != name}


def layer_of(name: str) -> tuple[str, int]:
    part = name.split(".")[1] if name.count(".") else ""
    return part, LAYERS[part]


def test_every_package_has_a_layer() -> None:
    assert {layer_of(name)[0] for name in MODULES} <= set(LAYERS)
    assert {path.name for path in PACKAGE.iterdir() if path.is_dir() and (path / "__init__.py").exists()} == {
        part for part in LAYERS if part and (PACKAGE / part).is_dir()
    }


def test_no_import_goes_up_or_sideways() -> None:
    wrong = []
    for name in MODULES:
        package, layer = layer_of(name)
        for target in imports(name):
            target_package, target_layer = layer_of(target)
            if target_package != package and target_layer >= layer and target_layer > 0:
                wrong.append(f"{name} -> {target}")
    assert not wrong, "imports against the layers:\n" + "\n".join(sorted(wrong))


def test_no_import_cycle() -> None:
    graph = {name: imports(name) for name in MODULES}
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    cycles = []

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for target in sorted(graph[name]):
            if state.get(target) == 1:
                cycles.append(" -> ".join(path[path.index(target) :] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_motion_math_never_imports_torch() -> None:
    for name, path in MODULES.items():
        if layer_of(name)[0] in TORCH_FREE:
            tree = ast.parse(path.read_text())
            names = {
                alias.name.split(".")[0]
                for node in ast.walk(tree)
                if isinstance(node, ast.Import)
                for alias in node.names
            }
            names |= {(node.module or "").split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
            assert "torch" not in names, name
