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
