"""The package's shape, checked from its source with ``ast``: no function over 80 lines and no module
over 400, the tracker's layer (``jwnn.track``) imports nothing from the evaluation's
(``jwnn.evaluate``). (tests/test_imports.py checks that the imports form no cycle.)"""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "jwnn"
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 400


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def trees():
    for name, path in MODULES.items():
        yield name, path, ast.parse(path.read_text(), str(path))


def imported(name: str, tree: ast.Module):
    """The jwnn modules ``name`` imports, at any level (function-level imports too)."""
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:  # "jwnn.track.tracker.build" -> the module that holds it
                t = t.rpartition(".")[0]
            if t.startswith("jwnn") and t != name:
                yield t


def test_no_function_over_80_lines_and_no_module_over_400():
    long_functions, long_modules = [], []
    for name, path, tree in trees():
        lines = len(path.read_text().splitlines())
        if lines > MAX_MODULE_LINES:
            long_modules.append(f"{name} ({lines} lines)")
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append(f"{name}.{node.name} ({n} lines)")
    assert not long_modules, f"modules over {MAX_MODULE_LINES} lines: {long_modules}"
    assert not long_functions, f"functions over {MAX_FUNCTION_LINES} lines: {long_functions}"


def test_the_tracker_layer_imports_nothing_from_the_evaluation():
    bad = sorted({(name, t) for name, _, tree in trees() if name.startswith("jwnn.track")
                  for t in imported(name, tree) if t.startswith("jwnn.evaluate")})
    assert not bad, f"jwnn.track imports jwnn.evaluate: {bad}"


def test_the_checks_see_the_package():
    tree = ast.parse(MODULES["jwnn.track.rollout"].read_text())
    assert {"jwnn.track.tracker", "jwnn.timing"} <= set(imported("jwnn.track.rollout", tree))
    assert len(MODULES) > 60 and "jwnn.evaluate.lanes" in MODULES
