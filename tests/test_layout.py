"""The package's shape, checked from its source with ``ast``: no function over 80 lines and no module
over 400, the tracker's layer (``jwnn.track``) imports nothing from the evaluation's
(``jwnn.evaluate``), and the module-level imports between jwnn's modules form no cycle."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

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


def imported(name: str, tree: ast.Module, top_level: bool):
    """The jwnn modules ``name`` imports (every import, or only those run when it is imported:
    statements outside functions and classes)."""
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    nodes = ast.walk(tree) if not top_level else _top_level(tree.body)
    for node in nodes:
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


def _top_level(body):
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        yield node
        for field in ("body", "orelse", "finalbody", "handlers"):  # if / try at module level
            inner = getattr(node, field, None)
            if isinstance(inner, list):
                yield from _top_level(inner)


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
                  for t in imported(name, tree, top_level=False) if t.startswith("jwnn.evaluate")})
    assert not bad, f"jwnn.track imports jwnn.evaluate: {bad}"


def import_graph() -> dict:
    """Module -> the jwnn modules it imports when imported. A submodule importing its own package's
    ``__init__`` (names the package re-exports) is left out: Python runs the package first."""
    graph = {}
    for name, _, tree in trees():
        graph[name] = {t for t in imported(name, tree, top_level=True) if not name.startswith(t + ".")}
    return graph


def find_cycle(graph: dict):
    """One cycle of ``graph`` as a list of nodes, or None."""
    state = {}  # 1: on the stack, 2: done

    def visit(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt, stack)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node, [])
            if found:
                return found
    return None


def test_the_import_graph_has_no_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("graph, cyclic", [({"a": {"b"}, "b": {"c"}, "c": set()}, False),
                                           ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True),
                                           ({"a": {"a"}}, True)])
def test_find_cycle_finds_cycles(graph, cyclic):
    assert (find_cycle(graph) is not None) == cyclic


def test_the_checks_see_the_package():
    graph = import_graph()
    assert "jwnn.track.rollout" in graph and "jwnn.track.tracker" in graph["jwnn.track.rollout"]
    assert "jwnn.evaluate.lanes" in graph["jwnn.evaluate.batch"]
