"""Every name a package exports in ``__all__`` exists (a shipped mink once exported names that did not)."""

import importlib
import pkgutil

import pytest

import rosebot.control
import rosebot.pruning
import rosebot.sim
import rosebot.vision

PACKAGES = [rosebot.sim, rosebot.vision, rosebot.pruning, rosebot.control]


def _modules():
    for pkg in PACKAGES:
        yield pkg.__name__
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if not info.name.endswith(".__main__"):  # running it is the command itself
                yield info.name


@pytest.mark.parametrize("name", sorted(set(_modules())))
def test_all_names_exist(name):
    mod = importlib.import_module(name)
    for attr in getattr(mod, "__all__", []):
        assert hasattr(mod, attr), f"{name}.__all__ lists {attr!r}, which does not exist"


def test_every_sub_package_is_listed_for_the_wheel():
    """A non-editable install ships only the packages pyproject.toml lists: a missing one breaks imports."""
    from pathlib import Path

    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    root = Path(__file__).resolve().parents[1]
    config = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = set()
    for name, folder in config["package-dir"].items():
        for init in (root / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(root / folder)
            found.add(".".join([name, *rel.parts]))
    assert found - listed == set(), f"sub-packages missing from pyproject.toml packages: {sorted(found - listed)}"
    assert listed - found == set(), f"pyproject.toml lists packages that do not exist: {sorted(listed - found)}"
