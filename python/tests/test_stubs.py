"""The type stubs describe the compiled module: every public name and
method on both sides, and every docstring present."""

import ast
from pathlib import Path

import gsgtrack
from gsgtrack import _native

STUB = Path(__file__).resolve().parents[1] / "gsgtrack" / "_native.pyi"
# Names that exist only for type checkers.
TYPING_ONLY = {"Crop", "ViewDict", "Prediction", "PriorCallable", "_Path", "_Overrides", "_Array"}


def stub_tree():
    tree = ast.parse(STUB.read_text())
    names, methods = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
        if isinstance(node, ast.ClassDef):
            methods[node.name] = {
                n.name for n in node.body if isinstance(n, ast.FunctionDef)
            } | {n.target.id for n in node.body if isinstance(n, ast.AnnAssign)}
    return names - TYPING_ONLY, methods


def test_stub_names_match_the_module():
    names, methods = stub_tree()
    runtime = {n for n in dir(_native) if not n.startswith("_")} | {"__version__"}
    assert names == runtime, (names - runtime, runtime - names)
    for cls, ms in methods.items():
        if cls in TYPING_ONLY:
            continue
        obj = getattr(_native, cls)
        public = {m for m in ms if not m.startswith("_") or m in ("__init__", "__call__", "__matmul__")}
        missing = {m for m in public if m != "__init__" and not hasattr(obj, m)}
        assert not missing, (cls, missing)


def test_everything_public_has_a_docstring():
    for name in gsgtrack.__all__:
        obj = getattr(gsgtrack, name)
        if isinstance(obj, str):
            continue
        assert obj.__doc__ and obj.__doc__.strip(), name
    for cls in (gsgtrack.Tracker, gsgtrack.lie.SE3, gsgtrack.lie.Sim3, gsgtrack.lie.SO3):
        for m in ("step", "finish", "exp", "log", "compose", "inverse", "act", "matrix"):
            if hasattr(cls, m):
                assert getattr(cls, m).__doc__, (cls, m)
