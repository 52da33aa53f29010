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


#: A parameter without a default.
REQUIRED = "<required>"


def _stub_params(fn: ast.FunctionDef):
    """(name, default source or None) of a stubbed function's parameters, self dropped."""
    args = fn.args.args + fn.args.kwonlyargs
    defaults = [None] * (len(fn.args.args) - len(fn.args.defaults)) + list(fn.args.defaults)
    defaults += list(fn.args.kw_defaults)
    out = [(a.arg, REQUIRED if d is None else ast.literal_eval(d)) for a, d in zip(args, defaults)]
    return [p for p in out if p[0] not in ("self", "cls")]


def _runtime_params(obj):
    import inspect

    sig = inspect.signature(obj)
    out = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls", "$self"):
            continue
        out.append((p.name, REQUIRED if p.default is inspect.Parameter.empty else p.default))
    return out


def test_stub_signatures_match_the_module():
    """Every stubbed function and method takes the parameters the module's do, in order, with
    the same defaults (the module's shown defaults, so help() and the stub agree)."""
    classes, _ = stub_tree()
    tree = ast.parse(PYI.read_text())
    checked, bad = 0, []
    targets = [(n, getattr(_core, n.name)) for n in tree.body if isinstance(n, ast.FunctionDef)]
    for cname, node in classes.items():
        cls = getattr(_core, cname)
        for item in node.body:
            if isinstance(item, ast.FunctionDef) and not item.name.startswith("_"):
                if any((isinstance(d, ast.Name) and d.id == "property")
                       or (isinstance(d, ast.Attribute) and d.attr == "setter") for d in item.decorator_list):
                    continue  # properties: no signature
                targets.append((item, getattr(cls, item.name)))
        init = next((i for i in node.body if isinstance(i, ast.FunctionDef) and i.name == "__init__"), None)
        if init is not None:
            targets.append((init, cls))
    for fn, obj in targets:
        try:
            runtime = _runtime_params(obj)
        except (ValueError, TypeError):
            continue  # no signature exposed
        checked += 1
        if _stub_params(fn) != runtime:
            bad.append(f"{getattr(obj, '__qualname__', obj)}: stub {_stub_params(fn)} != module {runtime}")
    assert checked > 30
    assert not bad, "\n".join(bad)


def test_the_shown_world_defaults_are_the_real_ones():
    """Mobile2D's shown defaults are written out in its text signatures: they are what the
    calls do without them."""
    import inspect

    import numpy as np

    w = _core.Mobile2D()
    w.step_toward(0.9, 0.9)
    moved = np.hypot(*(np.asarray(w.position) - (0.5, 0.1)))
    shown = inspect.signature(_core.Mobile2D.reset).parameters
    w.reset()
    assert tuple(w.position) == (shown["x"].default, shown["y"].default)
    assert abs(moved - inspect.signature(_core.Mobile2D.step_toward).parameters["max_step"].default) < 1e-12
