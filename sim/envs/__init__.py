"""Gymnasium environments of rosebot: ``rosebot/RosePruning-v0`` (:mod:`rosebot.sim.envs.rose_pruning`).

Importing ``rosebot.sim`` registers the environment by its entry-point string, so this package stays light:
MuJoCo, Pinocchio and torch are imported only when an environment is made.
"""

from __future__ import annotations

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "RosePruningEnv", "register_envs"]

#: The registered id of the pruning environment.
ENV_ID = "rosebot/RosePruning-v0"
#: The TimeLimit of a registered episode (steps: cuts, stops and invalid choices alike).
MAX_EPISODE_STEPS = 32
_ENTRY_POINT = "rosebot.sim.envs.rose_pruning:RosePruningEnv"


def register_envs() -> None:
    """Return None; register ``rosebot/RosePruning-v0`` with Gymnasium unless it is registered already."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=_ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name: str):
    """Return ``RosePruningEnv`` on first use (importing MuJoCo then, not at ``import rosebot.sim``)."""
    if name == "RosePruningEnv":
        from rosebot.sim.envs.rose_pruning import RosePruningEnv

        return RosePruningEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
