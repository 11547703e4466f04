"""The package's surface: every public name is exported, typed in the stubs and documented."""

import ast
import inspect
from pathlib import Path

import topomap

STUBS = Path(topomap.__file__).with_name("_topomap.pyi")


def stub_names():
    tree = ast.parse(STUBS.read_text())
    top = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    methods = {
        n.name: {m.name for m in n.body if isinstance(m, ast.FunctionDef)}
        | {m.target.id for m in n.body if isinstance(m, ast.AnnAssign)}
        for n in tree.body
        if isinstance(n, ast.ClassDef)
    }
    return top, methods


def test_every_export_is_in_the_stubs_with_its_methods():
    top, methods = stub_names()
    assert set(topomap.__all__) == top
    for name in topomap.__all__:
        obj = getattr(topomap, name)
        if inspect.isclass(obj) and not issubclass(obj, Exception):
            public = {m for m in dir(obj) if not m.startswith("_")}
            missing = public - methods[name]
            assert not missing, f"{name}: {sorted(missing)} not in the stubs"


def test_every_function_and_class_has_a_docstring():
    for name in topomap.__all__:
        obj = getattr(topomap, name)
        assert obj.__doc__ and obj.__doc__.strip(), f"{name} has no docstring"
        if inspect.isclass(obj) and not issubclass(obj, Exception):
            for m in dir(obj):
                if not m.startswith("_"):
                    doc = getattr(obj, m).__doc__
                    assert doc and doc.strip(), f"{name}.{m} has no docstring"
