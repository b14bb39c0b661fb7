"""Dependencies point one way: vision and pruning are pure, control knows the robot only, sim uses all three.

Checked twice on the installed package: statically (every import statement of every module, lazy ones
inside functions included) and by importing every module of a layer in a fresh interpreter in which the
packages it must not use cannot be imported at all.
"""

from __future__ import annotations

import ast
import importlib
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

#: Layer -> the top-level names its modules must not import.
FORBIDDEN = {
    "rosebot.vision": ("rosebot.sim", "rosebot.control", "rosebot.pruning", "mujoco", "pinocchio", "coal", "ruckig"),
    "rosebot.pruning": ("rosebot.sim", "rosebot.control", "rosebot.vision", "mujoco", "pinocchio", "coal", "ruckig",
                        "torch", "cv2"),
    "rosebot.control": ("rosebot.sim", "rosebot.vision", "rosebot.pruning", "mujoco", "torch", "cv2"),
}


def _modules(package: str) -> list[str]:
    pkg = importlib.import_module(package)
    return [package] + sorted(m.name for m in pkgutil.walk_packages(pkg.__path__, package + "."))


def _imports(module: str) -> list[tuple[int, str]]:
    spec = importlib.util.find_spec(module)
    tree = ast.parse(Path(spec.origin).read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def _violations(layer: str) -> list[str]:
    bad = []
    for module in _modules(layer):
        for line, name in _imports(module):
            if any(name == f or name.startswith(f + ".") for f in FORBIDDEN[layer]):
                bad.append(f"{module}:{line} imports {name}")
    return bad


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_module_of_a_layer_imports_against_the_layering(layer):
    assert _violations(layer) == []


def test_the_static_check_catches_a_forbidden_import(tmp_path, monkeypatch):
    pkg = tmp_path / "fakelayer"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "bad.py").write_text("def f():\n    from rosebot.sim.world.scene import build_scene\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(FORBIDDEN, "fakelayer", ("rosebot.sim",))
    assert _violations("fakelayer") == ["fakelayer.bad:2 imports rosebot.sim.world.scene",
                                        "fakelayer.bad:2 imports rosebot.sim.world.scene.build_scene"]


_BLOCKED_IMPORT = """
import importlib, importlib.abc, json, pkgutil, sys
blocked = {blocked!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in blocked):
            raise ImportError("blocked by the layering test: " + name)
        return None
sys.meta_path.insert(0, Block())
pkg = importlib.import_module({layer!r})
names = [{layer!r}] + sorted(m.name for m in pkgutil.walk_packages(pkg.__path__, {layer!r} + "."))
failed = {{}}
for n in names:
    try:
        importlib.import_module(n)
    except ImportError as e:
        failed[n] = str(e)
print(json.dumps({{"modules": names, "failed": failed}}))
"""


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_every_module_imports_without_the_packages_it_must_not_use(layer):
    code = _BLOCKED_IMPORT.format(blocked=list(FORBIDDEN[layer]), layer=layer)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert len(result["modules"]) > 1
    assert result["failed"] == {}


def test_the_simulator_reads_the_jaw_opening_without_pinocchio():
    code = ("import sys, rosebot.sim.robot.severing, rosebot.control.accuracy; "
            "print(sorted(m for m in ('pinocchio', 'coal', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
