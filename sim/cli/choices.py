"""The choices of ``--env``, ``--envs`` and ``--season`` for the commands' help, read from their one source.

Garden names come from :data:`rosebot.sim.world.environments.ENVIRONMENTS`, seasons from
:data:`rosebot.sim.world.plant_generator.SEASONS`. Building the parser must not fail on the GL set-up: MuJoCo
refuses to import under a ``MUJOCO_GL`` it does not know, and the command then says so in one line when it runs.
"""

from __future__ import annotations

__all__ = ["default_environment", "environment_names", "season_arg", "season_help", "season_names"]


def environment_names() -> str:
    """Return the garden environments' names, comma-separated, in their registry's order."""
    try:
        from rosebot.sim.world.environments import ENVIRONMENTS
    except RuntimeError:  # ``import mujoco`` refuses an unknown MUJOCO_GL; rosebot's own check reports it
        return "the names of rosebot.sim.world.environments.ENVIRONMENTS"
    return ", ".join(ENVIRONMENTS)


def default_environment() -> str:
    """Return the name of the garden commands use when none is named."""
    try:
        from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT
    except RuntimeError:  # as in environment_names
        return "the default garden"
    return DEFAULT_ENVIRONMENT


def season_names() -> str:
    """Return the season names, comma-separated, in the generator's order."""
    from rosebot.sim.world.plant_generator import SEASONS

    return ", ".join(SEASONS)


def season_arg(text: str) -> str | float:
    """Return ``--season``'s value: a season name, or a foliage fraction when ``text`` is a number (an argparse type).

    It is not checked here: each command checks it with ``plant_generator.season_foliage`` before it writes
    anything, so that a bad season is refused in one line naming it (exit 2).
    """
    try:
        return float(text)
    except ValueError:
        return text


def season_help(default: str = "a season drawn per bush") -> str:
    """Return the help text of a ``--season`` option: the season names, the fraction, and ``default``."""
    return f"season of the bush: {season_names()}, or a foliage fraction 0..1 (default: {default})"
