"""rosebot.sim: MuJoCo scenes (arm, cutter, stereo rig, rose bushes), off-screen rendering, datasets and episodes.

Off-screen rendering uses the backend ``MUJOCO_GL`` names, EGL (Mesa's, headless) when it is unset. Importing
this package leaves ``MUJOCO_GL`` as it is: the backend is chosen where off-screen rendering starts
(:mod:`rosebot.sim.render.renderer` creates that backend's context class itself), so the same process can also
open MuJoCo's interactive viewer (GLFW, on a display: ``rosebot view``).
"""

import os

__all__ = ["GL_BACKENDS", "check_gl_backend"]

#: The off-screen OpenGL backends MuJoCo can render with.
GL_BACKENDS = ("egl", "osmesa", "glfw")


def check_gl_backend() -> str:
    """Return the off-screen backend MUJOCO_GL names (egl when unset); SimError when MuJoCo cannot render with it."""
    from rosebot.sim.errors import SimError

    value = os.environ.get("MUJOCO_GL", "egl")
    if value.lower() not in GL_BACKENDS:
        raise SimError(f"MUJOCO_GL={value!r} is not an OpenGL backend MuJoCo can render with; expected one of "
                       f"{', '.join(GL_BACKENDS)} (egl: headless, Mesa's EGL; unset it to use egl)")
    return value.lower()


def _register_gymnasium_envs() -> None:
    """Return None; register rosebot/RosePruning-v0 by its entry-point string (MuJoCo loads only on make)."""
    from rosebot.sim.envs import register_envs

    register_envs()


_register_gymnasium_envs()
