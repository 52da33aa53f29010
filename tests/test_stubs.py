"""The hand-maintained _core.pyi lists exactly what the extension module exports, and each
class's public methods."""

import ast
from pathlib import Path

import tglean_rs
from tglean_rs import _core

PYI = Path(tglean_rs.__file__).parent / "_core.pyi"


def stub_tree():
    tree = ast.parse(PYI.read_text())
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    return classes, funcs


def test_stub_names_match_module():
    classes, funcs = stub_tree()
    exported = {n for n in dir(_core) if not n.startswith("__")}  # private helpers (_request_stop) too
    stubbed = set(classes) | funcs
    assert exported - stubbed == set(), f"missing from _core.pyi: {exported - stubbed}"
    assert stubbed - exported == set(), f"in _core.pyi but not exported: {stubbed - exported}"


def test_stub_methods_exist():
    classes, _ = stub_tree()
    for name, node in classes.items():
        obj = getattr(_core, name)
        for item in node.body:
            if isinstance(item, ast.FunctionDef) and not item.name.startswith("_"):
                assert hasattr(obj, item.name), f"{name}.{item.name} is stubbed but absent"
