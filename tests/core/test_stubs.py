"""The ``_core.pyi`` stubs describe the compiled module: same names, same parameters."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import aifm._core as core

STUB = Path(core.__file__).with_name("_core.pyi")


def _stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text())


def _params(fn: ast.FunctionDef) -> list[str]:
    return [a.arg for a in fn.args.args if a.arg != "self"]


def test_every_public_name_is_stubbed_and_exists() -> None:
    tree = _stub_tree()
    stubbed = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    public = {n for n in dir(core) if not n.startswith("_")}
    assert stubbed == public


def test_stubbed_signatures_match_the_module() -> None:
    for node in _stub_tree().body:
        if isinstance(node, ast.FunctionDef):
            sig = inspect.signature(getattr(core, node.name))
            assert list(sig.parameters) == _params(node), node.name
        if isinstance(node, ast.ClassDef):
            cls = getattr(core, node.name)
            if issubclass(cls, BaseException):
                continue  # the error tree: its bases are checked by tests/core/test_error_table.py
            members = {n for n in dir(cls) if not n.startswith("_")}
            stubbed = {m.name for m in node.body if isinstance(m, ast.FunctionDef)}
            assert stubbed - {"__init__"} == members, node.name
            init = next(
                m for m in node.body if isinstance(m, ast.FunctionDef) and m.name == "__init__"
            )
            assert list(inspect.signature(cls).parameters) == _params(init), node.name
            for m in node.body:
                if isinstance(m, ast.FunctionDef) and m.name != "__init__":
                    attr = getattr(cls, m.name)
                    if callable(attr) and not isinstance(attr, property):
                        try:
                            sig = inspect.signature(attr)
                        except (TypeError, ValueError):
                            continue
                        names = [p for p in sig.parameters if p != "self"]
                        assert names == _params(m), f"{node.name}.{m.name}"
