"""The built-in pruning rules, one module each; importing this package registers them."""

from rosebot.pruning.rules import clean_cut_points  # noqa: F401

__all__: list[str] = []
