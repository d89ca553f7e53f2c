"""The package layering (README): data flows one way, no package imports back up.

Every ``.py`` under ``awp_console/`` and ``sim/`` (installed as ``awp_console.sim``: package
``sim``) is parsed; every import counts, top-level, function-local and ``TYPE_CHECKING`` alike.
A package is ``awp_console.<first component>`` (a subpackage or a top-level module).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "awp_console"


def _module_of(path: Path) -> tuple[str, list[str]]:
    """(package, the module's dotted parts as installed) of a source file."""
    rel = path.relative_to(ROOT).with_suffix("")
    if rel.parts[0] == "sim":
        return "sim", ["awp_console", "sim", *rel.parts[1:]]
    return rel.parts[1], list(rel.parts)


def _package_of(module: str) -> str | None:
    """The package of an imported module name, None outside awp_console (or the package root)."""
    parts = module.split(".")
    if parts[0] != "awp_console" or len(parts) < 2:
        return None
    name = parts[1]
    if name == "sim" or (PKG / name).is_dir() or (PKG / f"{name}.py").is_file():
        return name
    return None  # a name defined in awp_console/__init__.py (e.g. __version__)


def _imports(path: Path) -> list[tuple[str, int]]:
    """(absolute module name, line) of every import in the file, relative ones resolved."""
    _, parts = _module_of(path)
    package = parts[:-1]  # a module's package; for an __init__ its own
    out: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((module, node.lineno))
            out += [(f"{module}.{a.name}", node.lineno) for a in node.names]  # `from awp_console import x`
    return out


def _sources() -> list[Path]:
    return sorted(p for d in (PKG, ROOT / "sim") for p in d.rglob("*.py") if "__pycache__" not in p.parts)


@cache
def package_graph() -> dict[str, dict[str, list[str]]]:
    """{package: {imported package: ["file:line", ...]}} between awp_console's packages and sim."""
    graph: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for path in _sources():
        src, _ = _module_of(path)
        seen = set()
        for module, line in _imports(path):
            dst = _package_of(module)
            if dst is not None and dst != src and (dst, line) not in seen:
                seen.add((dst, line))
                graph[src][dst].append(f"{path.relative_to(ROOT)}:{line}")
    return graph


def find_cycle(graph: dict[str, dict[str, list[str]]]) -> list[str] | None:
    """One cycle (its packages, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, {})):
            if state.get(w) == 1:
                return stack[stack.index(w) :] + [w]
            if w not in state and (c := visit(w)) is not None:
                return c
        stack.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state and (c := visit(v)) is not None:
            return c
    return None


def _describe(graph: dict[str, dict[str, list[str]]], cycle: list[str]) -> str:
    return (
        " -> ".join(cycle)
        + "\n"
        + "\n".join(f"  {a} -> {b}: {', '.join(graph[a][b])}" for a, b in zip(cycle, cycle[1:], strict=False))
    )


def test_the_graph_is_read():
    g = package_graph()
    # a few edges the code certainly has: the parser sees top-level, lazy and relative imports
    assert "signals" in g["sim"] and "config" in g["sim"]
    assert "control" in g["runtime"] and "link" in g["runtime"]
    assert "sim" in g["link"]  # link/twin.py imports the plant lazily


def test_find_cycle_finds_one():
    g = {"a": {"b": ["x:1"]}, "b": {"c": ["y:2"]}, "c": {"a": ["z:3"]}, "d": {"a": ["w:4"]}}
    assert find_cycle(g) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b": []}, "b": {}}) is None


def test_no_package_cycle():
    g = package_graph()
    cycle = find_cycle(g)
    assert cycle is None, "package cycle: " + _describe(g, cycle)


def test_signals_is_a_leaf():
    assert dict(package_graph().get("signals", {})) == {}


def _external(package_dir: Path) -> dict[str, list[str]]:
    """{top-level or awp_console.<pkg> name: [file:line]} imported by the files under a directory."""
    out: dict[str, list[str]] = defaultdict(list)
    for path in sorted(package_dir.rglob("*.py")):
        for module, line in _imports(path):
            parts = module.split(".")
            key = ".".join(parts[:2]) if parts[0] == "awp_console" else parts[0]
            where = f"{path.relative_to(ROOT)}:{line}"
            if where not in out[key]:
                out[key].append(where)
    return out


def test_sim_imports_no_link_console_control_or_io():
    used = _external(ROOT / "sim")
    banned = ["awp_console.link", "awp_console.console", "awp_console.control", "viser", "can", "cantools"]
    bad = {k: used[k] for k in banned if k in used}
    assert not bad, f"sim/ imports {bad}"


def test_control_imports_no_link_console_or_runtime():
    used = _external(PKG / "control")
    banned = ["awp_console.link", "awp_console.console", "awp_console.runtime"]
    bad = {k: used[k] for k in banned if k in used}
    assert not bad, f"control/ imports {bad}"
