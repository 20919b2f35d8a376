"""The import graph of the ``jwnn`` package, read with ``ast``: no cycle (module-level and
function-level imports alike), and no underscore name imported across modules (jwnn's own and the
experiments')."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jwnn"


def modules() -> dict[str, tuple[Path, bool]]:
    """``{dotted name: (file, is a package)}`` of every module of jwnn."""
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (p, is_pkg)
    return out


def absolute(module: str, is_pkg: bool, level: int, name: str | None) -> str:
    """The module a ``from ... import`` names, its relative dots resolved against ``module``."""
    if not level:
        return name or ""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    assert base, f"{module}: a relative import above the top package"
    return ".".join(base + ([name] if name else []))


def imports(tree: ast.AST, module: str = "", is_pkg: bool = False, known=()) -> list[tuple[int, str, str | None]]:
    """Every jwnn import anywhere in ``tree`` (module level, functions, classes) as
    ``(line, module imported, name taken from it or None)``; ``from pkg import sub`` names the
    submodule ``pkg.sub`` when it is one."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, None) for a in node.names if a.name.split(".")[0] == "jwnn"]
        elif isinstance(node, ast.ImportFrom):
            target = absolute(module, is_pkg, node.level, node.module)
            if target.split(".")[0] != "jwnn":
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.append((node.lineno, sub, None) if sub in known else (node.lineno, target, a.name))
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    g = {}
    for name, (path, is_pkg) in mods.items():
        found = imports(ast.parse(path.read_text()), name, is_pkg, mods)
        g[name] = {m for _, m, _ in found if m != name}
        unknown = g[name] - set(mods)
        assert not unknown, f"{name} imports modules that do not exist: {sorted(unknown)}"
    return g


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``g`` (``[a, b, ..., a]``) or None (iterative depth-first search)."""
    state = {}  # 1: on the current path, 2: done
    for root in sorted(g):
        if root in state:
            continue
        path, stack = [root], [iter(sorted(g[root]))]
        state[root] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(g[nxt])))
    return None


def test_the_walker_sees_every_kind_of_import():
    src = ("import jwnn.metrics\nfrom jwnn.track import config\nfrom . import ram\nfrom ..clips import Clip\n"
           "def f():\n    from jwnn.cli.common import parse_box\nclass C:\n    import jwnn.viz as v\n"
           "import numpy\nfrom os import path\n")
    known = {"jwnn.metrics", "jwnn.track", "jwnn.track.config", "jwnn.track.ram", "jwnn.clips", "jwnn.cli.common",
             "jwnn.viz"}
    got = {(m, n) for _, m, n in imports(ast.parse(src), "jwnn.track.x", False, known)}
    assert got == {("jwnn.metrics", None), ("jwnn.track.config", None), ("jwnn.track.ram", None),
                   ("jwnn.clips", "Clip"), ("jwnn.cli.common", "parse_box"), ("jwnn.viz", None)}
    assert absolute("jwnn.track", True, 1, "config") == "jwnn.track.config"
    assert absolute("jwnn.track.tracking", False, 2, None) == "jwnn"
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycle():
    g = graph()
    assert {"jwnn.cli", "jwnn.cli.common", "jwnn.settings", "jwnn.track.tracker"} <= set(g)
    assert "jwnn.cli.common" in g["jwnn.cli.track"]  # function-level imports are edges too
    cycle = find_cycle(g)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def private_uses(path: Path, module: str = "", is_pkg: bool = False, known=()) -> list[str]:
    """Underscore names ``path`` takes from jwnn modules: ``from jwnn.x import _y``, a private
    module ``jwnn._x``, or ``m._y`` on a name bound by a jwnn import."""
    tree = ast.parse(path.read_text())
    bad, bound = [], set()
    for line, mod, name in imports(tree, module, is_pkg, known):
        if any(p.startswith("_") and not p.startswith("__") for p in mod.split(".")):
            bad.append(f"{path.name}:{line}: {mod}")
        if name is not None and name.startswith("_") and not name.startswith("__"):
            bad.append(f"{path.name}:{line}: {name} from {mod}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bound |= {(a.asname or a.name).split(".")[0] for a in node.names if a.name.split(".")[0] == "jwnn"}
        elif isinstance(node, ast.ImportFrom):
            if absolute(module, is_pkg, node.level, node.module).split(".")[0] == "jwnn":
                bound |= {a.asname or a.name for a in node.names}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in bound:
                bad.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return bad


def test_private_uses_are_found(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from jwnn.evaluate import report\nfrom jwnn.track.follow import _events\nimport jwnn.cli\n"
                 "report._fmt(1, 'auc')\njwnn.cli.common._x\nreport.format_metric(1, 'auc')\nobj._y\n")
    assert sorted(private_uses(f)) == ["x.py:2: _events from jwnn.track.follow", "x.py:4: report._fmt",
                                       "x.py:5: jwnn.cli.common._x"]


def test_no_private_name_crosses_a_module():
    mods = modules()
    bad = []
    for name, (path, is_pkg) in mods.items():
        bad += private_uses(path, name, is_pkg, mods)
    for path in sorted((ROOT / "experiments").glob("*.py")):  # experiments use public names only
        bad += private_uses(path, known=mods)
    assert not bad, "private names used across modules:\n" + "\n".join(bad)
