"""Garden environments: ground, background, light and sun, and branch-like distractors, added to an MjSpec.

Each environment is a function ``build(spec, rng)`` registered in ``ENVIRONMENTS``; it adds only static
scenery (no bodies with joints) so that cameras, robot and plants stay where the caller put them. The
scenery is laid out around ``PLANT_SITE`` (world x, y in m), where episodes and the dataset put the bush;
the strip between the robot (at the origin) and the plant is kept clear, so distractors stand beside and
behind the plant. Surfaces carry the procedural textures of :mod:`rosebot.sim.world.textures`.

Distractors that look like branches (support stakes, fence pickets, training wires, rods) are visual
only (``contype = conaffinity = 0``) and have segmentation label 0: the segmentation must reject them.
Each environment's sun and ambient light are in ``LIGHTING``; :mod:`rosebot.sim.render.randomization`
perturbs them per render.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from rosebot.sim.errors import SimError, check_choice

__all__ = [
    "DEFAULT_ENVIRONMENT", "ENVIRONMENTS", "LIGHTING", "PLANT_SITE", "Lighting", "add_environment", "texture_material",
]

EnvBuilder = Callable[[mujoco.MjSpec, np.random.Generator], None]

#: Where the bush stands (world x, y in m): in front of the robot base, within the arm's reach.
PLANT_SITE = (0.55, 0.0)


@dataclass(frozen=True)
class Lighting:
    """An environment's light: sun azimuth/elevation (deg, world frame), colours (0..1), headlight, shadows."""

    sun_azimuth: float
    sun_elevation: float
    sun_rgb: tuple[float, float, float]
    ambient: tuple[float, float, float]
    headlight: float
    shadows: bool = True

    @property
    def sun_direction(self) -> np.ndarray:
        """Return the unit direction the sunlight travels in (world frame, pointing down)."""
        az, el = np.deg2rad(self.sun_azimuth), np.deg2rad(self.sun_elevation)
        return -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


#: The base light of every environment (randomised per render around these values).
LIGHTING: dict[str, Lighting] = {
    "garden": Lighting(sun_azimuth=210.0, sun_elevation=50.0, sun_rgb=(0.95, 0.92, 0.85),
                       ambient=(0.42, 0.44, 0.48), headlight=0.2),
    "brick_wall": Lighting(sun_azimuth=150.0, sun_elevation=18.0, sun_rgb=(1.0, 0.78, 0.55),
                           ambient=(0.32, 0.30, 0.32), headlight=0.15),
    "fence": Lighting(sun_azimuth=250.0, sun_elevation=65.0, sun_rgb=(0.35, 0.36, 0.38),
                      ambient=(0.62, 0.63, 0.66), headlight=0.25, shadows=False),
    "rose_bed": Lighting(sun_azimuth=330.0, sun_elevation=72.0, sun_rgb=(0.85, 0.83, 0.78),
                         ambient=(0.30, 0.32, 0.36), headlight=0.10),
}


# -- building blocks -----------------------------------------------------------------------------------

def texture_material(spec: mujoco.MjSpec, name: str, texture: str, repeat: tuple[float, float] = (1.0, 1.0),
                      uniform: bool = True, specular: float = 0.05, shininess: float = 0.1,
                      rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)) -> str:
    """Return the name of a material on shipped texture ``texture`` (added once per spec)."""
    from rosebot.sim.world.textures import texture_path

    if spec.texture(texture) is None:
        tex = spec.add_texture()
        tex.name = texture
        tex.type = mujoco.mjtTexture.mjTEXTURE_2D
        tex.file = str(texture_path(texture))
    mat = spec.add_material()
    mat.name = name
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture
    mat.texrepeat = list(repeat)
    mat.texuniform = uniform
    mat.specular = specular
    mat.shininess = shininess
    mat.rgba = list(rgba)
    return name


def _sky(spec: mujoco.MjSpec, top: tuple[float, float, float], horizon: tuple[float, float, float]) -> None:
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = list(top)
    sky.rgb2 = list(horizon)
    sky.width = sky.height = 256


def _ground(spec: mujoco.MjSpec, material: str) -> None:
    ground = spec.worldbody.add_geom()
    ground.name = "ground"
    ground.type = mujoco.mjtGeom.mjGEOM_PLANE
    ground.size = [10, 10, 0.1]
    ground.material = material


def _visual_geom(spec: mujoco.MjSpec, name: str, gtype: mujoco.mjtGeom, **attrs: object) -> mujoco.MjsGeom:
    g = spec.worldbody.add_geom()
    g.name = name
    g.type = gtype
    g.contype = 0
    g.conaffinity = 0
    for k, v in attrs.items():
        setattr(g, k, v)
    return g


def _plane(spec: mujoco.MjSpec, name: str, centre: tuple[float, float, float], facing: tuple[float, float, float],
           half: tuple[float, float], material: str) -> None:
    """Add a one-sided rectangle (seen from the ``facing`` side) of half sizes ``half`` (m)."""
    z = np.asarray(facing, dtype=float)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    y = up - np.dot(up, z) * z
    y = y / np.linalg.norm(y) if np.linalg.norm(y) > 1e-6 else np.array([0.0, 1.0, 0.0])
    x = np.cross(y, z)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    _visual_geom(spec, name, mujoco.mjtGeom.mjGEOM_PLANE, pos=list(centre), quat=quat.tolist(),
                 size=[half[0], half[1], 0.1], material=material)


def _rod(spec: mujoco.MjSpec, name: str, a: np.ndarray, b: np.ndarray, radius: float,
         rgba: tuple[float, float, float, float], material: str | None = None) -> None:
    g = _visual_geom(spec, name, mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=list(rgba))
    g.fromto = [*map(float, a), *map(float, b)]
    g.size = [radius, 0, 0]
    if material is not None:
        g.material = material


def _sun(spec: mujoco.MjSpec, lighting: Lighting) -> None:
    d = lighting.sun_direction
    light = spec.worldbody.add_light()
    light.name = "sun"
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.pos = [PLANT_SITE[0] - 3.0 * d[0], PLANT_SITE[1] - 3.0 * d[1], -3.0 * d[2]]
    light.dir = d.tolist()
    light.castshadow = lighting.shadows
    light.diffuse = list(lighting.sun_rgb)
    light.specular = [0.1, 0.1, 0.1]
    light.ambient = list(lighting.ambient)
    spec.visual.headlight.ambient = [0.0, 0.0, 0.0]
    spec.visual.headlight.diffuse = [lighting.headlight] * 3
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]


def _around_site(rng: np.random.Generator, r_min: float, r_max: float, span_deg: float = 200.0) -> np.ndarray:
    """Return a ground point (x, y) beside or behind the plant, never between the robot and the plant."""
    ang = np.deg2rad(rng.uniform(-span_deg / 2, span_deg / 2))
    r = rng.uniform(r_min, r_max)
    return np.array([PLANT_SITE[0] + r * np.cos(ang), PLANT_SITE[1] + r * np.sin(ang)])


def _stakes(spec: mujoco.MjSpec, rng: np.random.Generator, count: int, wood: str,
            palette: tuple[tuple[float, float, float, float], ...]) -> list[np.ndarray]:
    """Add ``count`` support stakes near the plant (thin, slightly leaning poles); return their tops."""
    tops = []
    for k in range(count):
        base = _around_site(rng, 0.12, 0.5)
        height = rng.uniform(0.5, 1.2)
        lean = rng.normal(0, 0.04, size=2)
        top = np.array([base[0] + lean[0] * height, base[1] + lean[1] * height, height])
        rgba = palette[int(rng.integers(len(palette)))]
        _rod(spec, f"env/stake{k}", np.array([base[0], base[1], -0.05]), top, rng.uniform(0.005, 0.011), rgba, wood)
        tops.append(top)
    return tops


def _twigs(spec: mujoco.MjSpec, rng: np.random.Generator, count: int, wood: str) -> None:
    """Add pruned twigs lying on the ground around the plant (branch-like clutter)."""
    for k in range(count):
        a = _around_site(rng, 0.1, 0.9, span_deg=300.0)
        ang = rng.uniform(0, 2 * np.pi)
        length = rng.uniform(0.08, 0.3)
        r = rng.uniform(0.002, 0.005)
        b = a + length * np.array([np.cos(ang), np.sin(ang)])
        col = (0.3 + 0.1 * rng.random(), 0.22 + 0.08 * rng.random(), 0.14, 1.0)
        _rod(spec, f"env/twig{k}", np.array([a[0], a[1], r]), np.array([b[0], b[1], r]), r, col, wood)


def _shrubs(spec: mujoco.MjSpec, rng: np.random.Generator, material: str, count: int, radius: float) -> None:
    """Add rounded background shrubs on a ring ``radius`` m around the plant (not in front of the robot)."""
    for k in range(count):
        ang = rng.uniform(-150, 150)
        r = radius + rng.uniform(-0.3, 0.3)
        c = (PLANT_SITE[0] + r * np.cos(np.deg2rad(ang)), PLANT_SITE[1] + r * np.sin(np.deg2rad(ang)))
        sx, sy, sz = rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.7)
        _visual_geom(spec, f"env/shrub{k}", mujoco.mjtGeom.mjGEOM_ELLIPSOID, pos=[c[0], c[1], 0.6 * sz],
                     size=[sx, sy, sz], material=material)


def _enclosure(spec: mujoco.MjSpec, material: str, half: float, height: float, prefix: str,
               sides: tuple[str, ...] = ("back", "left", "right", "front")) -> None:
    """Add inward-facing walls on a square of half size ``half`` (m) around the plant site."""
    cx, cy = PLANT_SITE
    walls = {
        "back": ((cx + half, cy, height / 2), (-1, 0, 0)),
        "front": ((cx - half, cy, height / 2), (1, 0, 0)),
        "left": ((cx, cy + half, height / 2), (0, -1, 0)),
        "right": ((cx, cy - half, height / 2), (0, 1, 0)),
    }
    for side in sides:
        centre, facing = walls[side]
        _plane(spec, f"env/{prefix}_{side}", centre, facing, (half, height / 2), material)


# -- the environments ----------------------------------------------------------------------------------

def _garden(spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
    """A lawn enclosed by clipped hedges, shrubs, two bamboo stakes, a blue sky and a mid-height sun."""
    _sky(spec, (0.45, 0.65, 0.92), (0.86, 0.91, 0.97))
    _ground(spec, texture_material(spec, "lawn", "lawn", repeat=(1.2, 1.2)))
    hedge = texture_material(spec, "hedge", "hedge", repeat=(0.9, 0.9))
    _enclosure(spec, hedge, half=3.0, height=1.8, prefix="hedge")
    _shrubs(spec, rng, texture_material(spec, "shrub", "hedge", repeat=(1.5, 1.5), rgba=(0.95, 1.0, 0.9, 1.0)),
            count=5, radius=2.3)
    wood = texture_material(spec, "stake_wood", "wood", uniform=False)
    _stakes(spec, rng, 2, wood, ((0.80, 0.70, 0.42, 1.0), (0.70, 0.62, 0.40, 1.0)))
    _twigs(spec, rng, 4, wood)
    _sun(spec, LIGHTING["garden"])


def _brick_wall(spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
    """A soil rose bed against a brick wall with horizontal training wires, low warm evening sun."""
    _sky(spec, (0.40, 0.52, 0.75), (0.93, 0.80, 0.66))
    _ground(spec, texture_material(spec, "lawn", "lawn", repeat=(1.2, 1.2)))
    soil = texture_material(spec, "soil", "soil", repeat=(1.5, 1.5))
    cx, cy = PLANT_SITE
    wall_x = cx + rng.uniform(0.8, 1.1)
    _visual_geom(spec, "env/bed", mujoco.mjtGeom.mjGEOM_BOX, pos=[(cx - 0.9 + wall_x) / 2, cy, 0.0],
                 size=[(wall_x - cx + 0.9) / 2, 1.8, 0.004], material=soil)
    brick = texture_material(spec, "brick", "brick", repeat=(1.0 / 0.9, 1.0 / 0.9), specular=0.02)
    _plane(spec, "env/wall", (wall_x, cy, 1.0), (-1, 0, 0), (4.0, 1.0), brick)
    cap = texture_material(spec, "wall_cap", "gravel", uniform=False, rgba=(0.9, 0.85, 0.8, 1.0))
    _visual_geom(spec, "env/wall_cap", mujoco.mjtGeom.mjGEOM_BOX, pos=[wall_x + 0.1, cy, 2.03],
                 size=[0.12, 4.0, 0.03], material=cap)
    wire_rgba = (0.55, 0.56, 0.58, 1.0)
    ys = np.array([-1.6, -0.55, 0.55, 1.6]) + cy
    for k, z in enumerate((0.45, 0.75, 1.05, 1.35)):
        _rod(spec, f"env/wire{k}", np.array([wall_x - 0.05, ys[0], z]), np.array([wall_x - 0.05, ys[-1], z]),
             0.0015, wire_rgba)
        for j, y in enumerate(ys):
            _rod(spec, f"env/vine_eye{k}_{j}", np.array([wall_x, y, z]), np.array([wall_x - 0.05, y, z]), 0.003,
                 wire_rgba)
    hedge = texture_material(spec, "hedge", "hedge", repeat=(0.9, 0.9))
    _enclosure(spec, hedge, half=3.2, height=1.6, prefix="hedge", sides=("left", "right", "front"))
    wood = texture_material(spec, "stake_wood", "wood", uniform=False)
    _stakes(spec, rng, 1, wood, ((0.45, 0.34, 0.22, 1.0),))
    _twigs(spec, rng, 6, wood)
    _sun(spec, LIGHTING["brick_wall"])


def _fence(spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
    """Bark mulch before a wooden picket fence, stakes joined by wire, hedge beyond, overcast sky."""
    _sky(spec, (0.70, 0.72, 0.75), (0.86, 0.87, 0.88))
    _ground(spec, texture_material(spec, "mulch", "mulch", repeat=(1.5, 1.5)))
    cx, cy = PLANT_SITE
    fence_x = cx + rng.uniform(0.6, 0.9)
    paint = [(0.82, 0.76, 0.66, 1.0), (0.92, 0.92, 0.88, 1.0), (0.45, 0.55, 0.42, 1.0)][int(rng.integers(3))]
    wood = texture_material(spec, "fence_wood", "wood", uniform=False, rgba=paint)
    pitch = rng.uniform(0.1, 0.14)
    height = rng.uniform(0.9, 1.2)
    for k, y in enumerate(np.arange(-2.5, 2.5 + 1e-9, pitch) + cy):
        _visual_geom(spec, f"env/picket{k}", mujoco.mjtGeom.mjGEOM_BOX, pos=[fence_x, y, height / 2],
                     size=[0.01, 0.035, height / 2], material=wood)
    for k, z in enumerate((0.25 * height, 0.8 * height)):
        _visual_geom(spec, f"env/rail{k}", mujoco.mjtGeom.mjGEOM_BOX, pos=[fence_x + 0.03, cy, z],
                     size=[0.02, 2.5, 0.04], material=wood)
    lawn = texture_material(spec, "lawn", "lawn", repeat=(1.2, 1.2))
    _visual_geom(spec, "env/lawn_beyond", mujoco.mjtGeom.mjGEOM_BOX, pos=[fence_x + 2.0, cy, 0.0],
                 size=[1.95, 4.0, 0.003], material=lawn)
    hedge = texture_material(spec, "hedge", "hedge", repeat=(0.9, 0.9))
    _plane(spec, "env/hedge_back", (fence_x + 3.0, cy, 1.2), (-1, 0, 0), (4.0, 1.2), hedge)
    _enclosure(spec, hedge, half=3.2, height=1.6, prefix="hedge", sides=("left", "right", "front"))
    stake_wood = texture_material(spec, "stake_wood", "wood", uniform=False)
    tops = _stakes(spec, rng, 3, stake_wood, ((0.35, 0.27, 0.18, 1.0), (0.22, 0.32, 0.16, 1.0)))
    for k in range(len(tops) - 1):
        a, b = tops[k].copy(), tops[k + 1].copy()
        z = 0.8 * min(a[2], b[2])
        a[2] = b[2] = z
        _rod(spec, f"env/stake_wire{k}", a, b, 0.0012, (0.5, 0.5, 0.5, 1.0))
    _twigs(spec, rng, 5, stake_wood)
    _sun(spec, LIGHTING["fence"])


def _rose_bed(spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
    """A gravel rose bed in a park: metal support hoops and rods, clipped hedges, bright high noon sun."""
    _sky(spec, (0.28, 0.50, 0.90), (0.78, 0.86, 0.96))
    _ground(spec, texture_material(spec, "gravel", "gravel", repeat=(2.0, 2.0)))
    cx, cy = PLANT_SITE
    metal = (0.12, 0.18, 0.12, 1.0) if rng.random() < 0.5 else (0.15, 0.15, 0.16, 1.0)
    # A rose hoop: three legs behind and beside the plant joined by a ring at mid height.
    legs = []
    for k, ang in enumerate(np.deg2rad([-70.0, 0.0, 70.0]) + rng.normal(0, 0.1, 3)):
        r = rng.uniform(0.3, 0.42)
        base = np.array([cx + r * np.cos(ang), cy + r * np.sin(ang), -0.05])
        top = np.array([cx + 0.8 * r * np.cos(ang), cy + 0.8 * r * np.sin(ang), rng.uniform(0.7, 0.95)])
        _rod(spec, f"env/hoop_leg{k}", base, top, 0.004, metal)
        legs.append((base, top))
    for k in range(len(legs) - 1):
        pa = legs[k][0] + 0.55 * (legs[k][1] - legs[k][0])
        pb = legs[k + 1][0] + 0.55 * (legs[k + 1][1] - legs[k + 1][0])
        _rod(spec, f"env/hoop_ring{k}", pa, pb, 0.003, metal)
    soil = texture_material(spec, "soil", "soil", repeat=(1.5, 1.5))
    _visual_geom(spec, "env/bed", mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[cx, cy, 0.0], size=[0.7, 0.004, 0],
                 material=soil)
    brick = texture_material(spec, "edging", "brick", uniform=False)
    _visual_geom(spec, "env/edging_back", mujoco.mjtGeom.mjGEOM_BOX, pos=[cx + 1.4, cy, 0.1],
                 size=[0.06, 2.0, 0.1], material=brick)
    hedge = texture_material(spec, "hedge", "hedge", repeat=(0.9, 0.9))
    _enclosure(spec, hedge, half=3.5, height=2.2, prefix="hedge", sides=("back", "left", "right", "front"))
    _shrubs(spec, rng, texture_material(spec, "shrub", "hedge", repeat=(1.5, 1.5), rgba=(1.0, 1.0, 0.85, 1.0)),
            count=6, radius=2.6)
    wood = texture_material(spec, "stake_wood", "wood", uniform=False)
    _stakes(spec, rng, 1, wood, ((0.78, 0.70, 0.45, 1.0),))
    _twigs(spec, rng, 3, wood)
    _sun(spec, LIGHTING["rose_bed"])


ENVIRONMENTS: dict[str, EnvBuilder] = {
    "garden": _garden,
    "brick_wall": _brick_wall,
    "fence": _fence,
    "rose_bed": _rose_bed,
}
DEFAULT_ENVIRONMENT = "garden"


def add_environment(spec: mujoco.MjSpec, name: str, rng: np.random.Generator) -> None:
    """Return None; add the scenery of environment ``name`` (ground, background, lights) to ``spec``."""
    if not isinstance(name, str):
        raise SimError(f"env must be a string, one of {sorted(ENVIRONMENTS)}; got {name!r}")
    check_choice("env", name, sorted(ENVIRONMENTS))
    if not isinstance(rng, np.random.Generator):
        raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    ENVIRONMENTS[name](spec, rng)
