"""The built-in pruning rules, one module each; importing this package registers them.

From the paper (Cuevas-Velasquez et al.): ``height_limit``, ``toward_centre``, ``thickness``,
``dry_by_colour``. From gardeners' guides: ``dead_wood``, ``crossing``, ``keep_strongest_canes``,
``outward_bud``, ``balance``. And the robot's own ``clean_cut_points``.
"""

from rosebot.pruning.rules import (  # noqa: F401
    balance,
    clean_cut_points,
    crossing,
    dead_wood,
    dry_by_colour,
    height_limit,
    keep_strongest_canes,
    outward_bud,
    thickness,
    toward_centre,
)

__all__: list[str] = []
