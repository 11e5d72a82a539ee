"""python/aifm has no import cycle: the graph of every import (function-local ones too) has
one strongly connected component per module, and no module imports the package root."""

from __future__ import annotations

import ast
from pathlib import Path

import aifm

PACKAGE = Path(aifm.__file__).resolve().parent


def module_names(root: Path) -> dict[str, Path]:
    """Dotted name → file of every module of the package at ``root`` (``aifm._core``, the
    compiled extension, is a leaf)."""
    out = {"aifm._core": root / "_core.pyi"}
    for f in sorted(root.rglob("*.py")):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module → the package modules it imports (``from x import y`` counts as importing
    ``x.y`` when that is a module, else ``x``)."""
    mods = module_names(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        if mod == "aifm._core":
            continue
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    origin = ".".join(base + ([node.module] if node.module else []))
                else:
                    origin = node.module or ""
                targets = [
                    f"{origin}.{a.name}" if f"{origin}.{a.name}" in mods else origin
                    for a in node.names
                ]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_package_has_no_import_cycle() -> None:
    cycles = [c for c in strongly_connected(import_graph(PACKAGE)) if len(c) > 1]
    assert cycles == []


def test_no_module_imports_the_package_root() -> None:
    graph = import_graph(PACKAGE)
    assert sorted(m for m, deps in graph.items() if "aifm" in deps) == []


def test_the_graph_sees_function_local_and_relative_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "aifm"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("from .. import a\n")
    graph = import_graph(pkg)
    assert graph["aifm.a"] == {"aifm.sub.b"} and graph["aifm.sub.b"] == {"aifm.a"}
    assert ["aifm.a", "aifm.sub.b"] in strongly_connected(graph)
