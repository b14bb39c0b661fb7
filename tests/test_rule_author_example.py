"""The README's rule-author example, run exactly as a user runs it: a throwaway project that installs rosebot.

rosebot is installed non-editably (a wheel built by pip from a copy of this working tree) into a fresh venv
whose other packages (numpy, mujoco, torch, pytest, ...) come from this interpreter's site-packages through a
``.pth`` file, so nothing is downloaded. The example (``assets/examples/rule_project/``) is copied out of the
*installed* package, and its own ``python -m pytest`` must pass; with the rule's threshold broken it must fail.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What a wheel of rosebot is built from (the rest of the checkout, e.g. .venv, runs, tests, is left out).
SOURCES = ("pyproject.toml", "README.md", "sim", "vision", "pruning", "control", "assets")
THRESHOLD = "max_height_m: float = 0.7"


def _run(cmd: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.setdefault("MUJOCO_GL", "egl")
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def _host_pth() -> str:
    """Return a .pth file's text giving a venv this interpreter's packages, rosebot's editable install left out.

    The host's site-packages go on the path, and the lines of its own .pth files (e.g. cmeel's, which puts
    pinocchio and coal on the path) are repeated, all but the ``__editable__`` finder of this checkout.
    """
    hosts = list(dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]))
    lines, hooks = list(hosts), []
    for host in hosts:
        for pth in sorted(Path(host).glob("*.pth")):
            if pth.name.startswith("__editable__"):
                continue
            for line in pth.read_text().splitlines():
                if not line.strip() or line.startswith("#"):
                    continue
                if line.startswith(("import ", "import\t")):
                    hooks.append(line)
                else:
                    lines.append(str((Path(host) / line).resolve()))
    return "".join(x + "\n" for x in lines + hooks)


@pytest.fixture(scope="module")
def user_project(tmp_path_factory) -> tuple[Path, Path]:
    """Return (the venv's python, the throwaway project) with rosebot installed and the example copied in."""
    tmp = tmp_path_factory.mktemp("rule_author")
    src = tmp / "rosebot_src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "*.egg-info", "build")
    for name in SOURCES:
        (shutil.copytree if (ROOT / name).is_dir() else shutil.copy2)(ROOT / name, src / name, **(
            {"ignore": ignore} if (ROOT / name).is_dir() else {}))
    venv = tmp / "venv"
    made = _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp)
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp).stdout.strip())
    (site / "zz_host_packages.pth").write_text(_host_pth())
    pip = _run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index",
                "--no-compile", "--target", str(site), str(src)], tmp, timeout=300)
    assert pip.returncode == 0, pip.stdout + pip.stderr
    wanted = sorted(str(d.parent.relative_to(src)) for layer in ("sim", "vision", "pruning", "control")
                    for d in (src / layer).rglob("__init__.py"))
    lacking = ["rosebot." + d.replace(os.sep, ".") for d in wanted
               if not (site / "rosebot" / d / "__init__.py").is_file()]
    assert not lacking, (f"the installed wheel lacks the packages {lacking}: add them to pyproject.toml's "
                         "[tool.setuptools] packages")
    where = _run([str(python), "-c", "import rosebot.pruning.testing as t; from rosebot.assets import asset_path; "
                  "print(t.__file__); print(asset_path('examples', 'rule_project'))"], tmp)
    assert where.returncode == 0, where.stderr
    module, example = where.stdout.split()
    assert Path(module).is_relative_to(site), f"the venv imports rosebot from {module}, not its own install"
    project = tmp / "my_rule_project"
    project.mkdir()
    for f in sorted(Path(example).iterdir()):
        if f.suffix in (".py", ".toml"):
            shutil.copy2(f, project / f.name)
    assert sorted(p.name for p in project.iterdir()) == ["my_rules.py", "my_rules.toml", "test_my_rules.py"]
    return python, project


def test_the_example_passes_in_a_throwaway_project(user_project):
    python, project = user_project
    run = _run([str(python), "-m", "pytest", "-q"], project)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert " passed" in run.stdout and "failed" not in run.stdout


def test_breaking_the_example_rule_fails_its_tests(user_project, tmp_path):
    python, project = user_project
    broken = tmp_path / "broken_project"
    shutil.copytree(project, broken, ignore=shutil.ignore_patterns("__pycache__", ".pytest_cache"))
    rule = broken / "my_rules.py"
    text = rule.read_text()
    assert THRESHOLD in text
    rule.write_text(text.replace(THRESHOLD, "max_height_m: float = 1.5"))  # the tall cane is no longer tall
    run = _run([str(python), "-m", "pytest", "-q"], broken)
    assert run.returncode == 1, run.stdout[-3000:] + run.stderr[-2000:]
    assert "FAILED test_my_rules.py::test_a_tall_cane_is_shortened_to_two_thirds[0]" in run.stdout
    assert "rule 'shorten_canes' on tall_cane(seed=0): cut 0, expected 1" in run.stdout
    assert "missing: no cut on that branch" in run.stdout
