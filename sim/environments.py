"""Garden environments: ground, background, light and sun, added to a scene's MjSpec.

Each environment is a function ``build(spec, rng)`` registered in ``ENVIRONMENTS``; it adds only
static scenery (no bodies with joints) so that cameras, robot and plants stay where the caller put them.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from rosebot.vision.errors import RosebotError, check_choice

__all__ = ["DEFAULT_ENVIRONMENT", "ENVIRONMENTS", "add_environment"]

EnvBuilder = Callable[[mujoco.MjSpec, np.random.Generator], None]


def _sun(spec: mujoco.MjSpec, direction: tuple[float, float, float], diffuse: float, ambient: float) -> None:
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    light = spec.worldbody.add_light()
    light.name = "sun"
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.pos = (-3.0 * d).tolist()
    light.dir = d.tolist()
    light.castshadow = True
    light.diffuse = [diffuse] * 3
    light.specular = [0.1] * 3
    light.ambient = [ambient] * 3


def _garden(spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
    """A lawn under a blue sky with the sun at mid height."""
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = [0.55, 0.72, 0.92]
    sky.rgb2 = [0.9, 0.93, 0.97]
    sky.width = sky.height = 256
    lawn = spec.add_texture()
    lawn.name = "lawn"
    lawn.type = mujoco.mjtTexture.mjTEXTURE_2D
    lawn.builtin = mujoco.mjtBuiltin.mjBUILTIN_FLAT
    lawn.mark = mujoco.mjtMark.mjMARK_RANDOM
    lawn.random = 0.35
    lawn.rgb1 = [0.24, 0.42, 0.16]
    lawn.markrgb = [0.36, 0.55, 0.22]
    lawn.width = lawn.height = 512
    mat = spec.add_material()
    mat.name = "lawn"
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "lawn"
    mat.texrepeat = [8, 8]
    ground = spec.worldbody.add_geom()
    ground.name = "ground"
    ground.type = mujoco.mjtGeom.mjGEOM_PLANE
    ground.size = [10, 10, 0.1]
    ground.material = "lawn"
    _sun(spec, (0.4, 0.3, -0.85), diffuse=0.75, ambient=0.3)


ENVIRONMENTS: dict[str, EnvBuilder] = {"garden": _garden}
DEFAULT_ENVIRONMENT = "garden"


def add_environment(spec: mujoco.MjSpec, name: str, rng: np.random.Generator) -> None:
    """Return None; add the scenery of environment ``name`` (ground, background, lights) to ``spec``."""
    if not isinstance(name, str):
        raise RosebotError(f"env must be a string, one of {sorted(ENVIRONMENTS)}; got {name!r}")
    check_choice("env", name, sorted(ENVIRONMENTS))
    ENVIRONMENTS[name](spec, rng)
