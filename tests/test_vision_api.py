"""The public face of rosebot.vision: every exported name resolves, imports stay light and pure."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import rosebot.vision as vision

VISION_DIR = Path(vision.__file__).resolve().parent
FORBIDDEN = ("mujoco", "rosebot.sim", "rosebot.control", "rosebot.pruning", "pinocchio", "pin")


def test_every_name_in_all_resolves():
    for name in vision.__all__:
        assert getattr(vision, name) is not None, name


def test_unknown_attribute_raises_attribute_error():
    try:
        vision.no_such_name  # noqa: B018
    except AttributeError as e:
        assert "no_such_name" in str(e)
    else:
        raise AssertionError("expected AttributeError")


def test_import_does_not_pull_torch_or_mujoco():
    code = "import sys, rosebot.vision; print(sorted(m for m in ('torch', 'mujoco') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_vision_modules_import_nothing_outside_the_pure_layer():
    for path in sorted(VISION_DIR.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                assert not any(n == f or n.startswith(f + ".") for f in FORBIDDEN), f"{path.name} imports {n}"


def test_every_public_function_has_a_docstring():
    for path in sorted(VISION_DIR.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                assert ast.get_docstring(node), f"{path.name}:{node.name} has no docstring"
                if isinstance(node, ast.ClassDef):
                    for item in node.body:
                        if isinstance(item, ast.FunctionDef) and not item.name.startswith("_"):
                            assert ast.get_docstring(item), f"{path.name}:{node.name}.{item.name} has no docstring"
