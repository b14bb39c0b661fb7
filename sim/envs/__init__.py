"""Gymnasium environments of rosebot: ``rosebot/RosePruning-v0`` (:mod:`rosebot.sim.envs.rose_pruning`) and
``rosebot/RoseServo-v0`` (:mod:`rosebot.sim.envs.rose_servo`).

Importing ``rosebot.sim`` registers the environment by its entry-point string, so this package stays light:
MuJoCo, Pinocchio and torch are imported only when an environment is made.
"""

from __future__ import annotations

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "SERVO_ENV_ID", "SERVO_MAX_EPISODE_STEPS", "RosePruningEnv", "RoseServoEnv",
           "register_envs"]

#: The registered id of the pruning environment.
ENV_ID = "rosebot/RosePruning-v0"
#: The TimeLimit of a registered episode (steps: cuts, stops and invalid choices alike).
MAX_EPISODE_STEPS = 32
_ENTRY_POINT = "rosebot.sim.envs.rose_pruning:RosePruningEnv"
#: The registered id of the servoing environment (:mod:`rosebot.sim.envs.rose_servo`) and its TimeLimit (steps of
#: 0.1 s: 15 s).
SERVO_ENV_ID = "rosebot/RoseServo-v0"
SERVO_MAX_EPISODE_STEPS = 150
_SERVO_ENTRY_POINT = "rosebot.sim.envs.rose_servo:RoseServoEnv"


def register_envs() -> None:
    """Return None; register ``rosebot/RosePruning-v0`` with Gymnasium unless it is registered already."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=_ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS)
    if SERVO_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=SERVO_ENV_ID, entry_point=_SERVO_ENTRY_POINT, max_episode_steps=SERVO_MAX_EPISODE_STEPS)


def __getattr__(name: str):
    """Return ``RosePruningEnv`` or ``RoseServoEnv`` on first use (importing MuJoCo then, not at import)."""
    if name == "RosePruningEnv":
        from rosebot.sim.envs.rose_pruning import RosePruningEnv

        return RosePruningEnv
    if name == "RoseServoEnv":
        from rosebot.sim.envs.rose_servo import RoseServoEnv

        return RoseServoEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
