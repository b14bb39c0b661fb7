"""Garden environments: ground, sky, light, neighbouring bushes, weeds and clutter, added to an MjSpec.

Each environment is a function ``build(spec, rng, season)`` registered in ``ENVIRONMENTS``; it adds only
static scenery (no bodies with joints) so that cameras, robot and plants stay where the caller put them, and
returns the neighbouring bushes it planted. The scenery is laid out around ``PLANT_SITE`` (world x, y in m),
where episodes and the dataset put the bush; the strip between the robot and the bush (x < the bush's x,
|y - its y| < ``ROBOT_STRIP_HALF_WIDTH``) is kept clear (:func:`scenery_spot`), so everything stands beside
and behind the bush. Surfaces carry the procedural textures of :mod:`rosebot.sim.world.textures`; the sky is
a cube map with clouds.

Everything here has segmentation label 0: distractors that look like branches (support stakes, fence
pickets, training wires, hoses, plant labels, rods), weeds, pots, and the neighbouring rose bushes of a bed
(real generated bushes of the same season whose branches interleave with the pruned one's; the robot prunes
one bush, the others are background). Scenery is visual only (``contype = conaffinity = 0``).

Light: a sun (the only shadow caster) with soft fill: a dim sky light from above, a side fill and a ground
bounce from below; each environment's values are in ``LIGHTING``, and
:mod:`rosebot.sim.render.randomization` perturbs them per render.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from rosebot.sim.errors import SimError, check_choice

__all__ = [
    "DEFAULT_ENVIRONMENT", "ENVIRONMENTS", "FILL_LIGHTS", "LIGHTING", "PLANT_MATERIALS", "PLANT_SITE",
    "ROBOT_STRIP_HALF_WIDTH", "Lighting", "Neighbour", "add_environment", "ensure_plant_material", "extra_material",
    "scenery_spot", "texture_material",
]

#: Where the bush stands (world x, y in m): in front of the robot base, within the arm's reach.
PLANT_SITE = (0.55, 0.0)
#: Half width (m) of the strip between the robot and the bush kept clear of scenery (x < the bush's x).
ROBOT_STRIP_HALF_WIDTH = 0.5
#: Names of the fill lights every environment adds beside the sun (no shadows).
FILL_LIGHTS = ("sky_fill", "side_fill", "bounce")


@dataclass(frozen=True)
class Neighbour:
    """A neighbouring bush an environment planted: its skeleton and where it stands (world x, y, yaw; m, rad)."""

    skeleton: object
    position: tuple[float, float, float]
    yaw: float


EnvBuilder = Callable[..., list[Neighbour]]


@dataclass(frozen=True)
class Lighting:
    """An environment's light: sun azimuth/elevation (deg, world frame), colours (0..1), headlight, shadows.

    ``sky_fill`` is the colour of the sky's light from above (opposite the sun), ``side_fill`` of a dim fill
    from the side away from the sun, ``bounce`` of the light the ground throws back up; ``sky`` names the sky
    texture.
    """

    sun_azimuth: float
    sun_elevation: float
    sun_rgb: tuple[float, float, float]
    ambient: tuple[float, float, float]
    headlight: float
    shadows: bool = True
    sky_fill: tuple[float, float, float] = (0.16, 0.18, 0.22)
    side_fill: tuple[float, float, float] = (0.08, 0.08, 0.09)
    bounce: tuple[float, float, float] = (0.05, 0.06, 0.04)
    sky: str = "sky_clear"

    @property
    def sun_direction(self) -> np.ndarray:
        """Return the unit direction the sunlight travels in (world frame, pointing down)."""
        az, el = np.deg2rad(self.sun_azimuth), np.deg2rad(self.sun_elevation)
        return -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


#: The base light of every environment (randomised per render around these values).
LIGHTING: dict[str, Lighting] = {
    "garden": Lighting(sun_azimuth=210.0, sun_elevation=50.0, sun_rgb=(0.95, 0.92, 0.85),
                       ambient=(0.30, 0.32, 0.35), headlight=0.12, sky_fill=(0.16, 0.19, 0.25)),
    "brick_wall": Lighting(sun_azimuth=150.0, sun_elevation=18.0, sun_rgb=(1.0, 0.78, 0.55),
                           ambient=(0.22, 0.21, 0.23), headlight=0.10, sky_fill=(0.14, 0.16, 0.22),
                           bounce=(0.08, 0.05, 0.04), sky="sky_evening"),
    "fence": Lighting(sun_azimuth=250.0, sun_elevation=65.0, sun_rgb=(0.35, 0.36, 0.38),
                      ambient=(0.48, 0.49, 0.52), headlight=0.18, shadows=False, sky_fill=(0.20, 0.21, 0.22),
                      side_fill=(0.10, 0.10, 0.10), sky="sky_overcast"),
    "rose_bed": Lighting(sun_azimuth=330.0, sun_elevation=72.0, sun_rgb=(0.85, 0.83, 0.78),
                         ambient=(0.22, 0.24, 0.27), headlight=0.08, sky_fill=(0.15, 0.18, 0.24),
                         bounce=(0.06, 0.06, 0.05)),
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


#: Materials a plant's meshes may name without the scene defining them: name -> (texture or None, specular,
#: shininess). Their textures are the shipped PNGs of :mod:`rosebot.sim.world.textures`; the geom's rgba tints.
PLANT_MATERIALS: dict[str, tuple[str | None, float, float]] = {
    "plant_bark": ("bark", 0.15, 0.3),
    "plant_bark_dead": ("bark_dead", 0.05, 0.1),
    "plant_bark_atlas": ("bark_atlas", 0.12, 0.3),
    "plant_leaf": (None, 0.25, 0.6),
    "plant_petal": (None, 0.08, 0.2),
    "plant_prickle": (None, 0.2, 0.5),
    "plant_crown": (None, 0.05, 0.1),
}


def ensure_plant_material(spec: mujoco.MjSpec, name: str) -> str:
    """Return ``name`` after adding plant material ``name`` (and its texture) to ``spec`` unless it has it."""
    if spec.material(name) is not None:
        return name
    if name not in PLANT_MATERIALS:
        raise SimError(f"BranchMesh.material={name!r} is neither in the scene nor one of the plant "
                       f"materials {sorted(PLANT_MATERIALS)}")
    tex_name, specular, shininess = PLANT_MATERIALS[name]
    if tex_name is not None:
        return texture_material(spec, name, tex_name, uniform=False, specular=specular, shininess=shininess)
    mat = spec.add_material()
    mat.name = name
    mat.specular = specular
    mat.shininess = shininess
    return name


def extra_material(name: str) -> str | None:
    """Return the plant material of an extra mesh named ``name`` (leaves, flowers, prickles, crown), or None."""
    base = name.split("#")[0].rsplit("/", 1)[-1]
    if base.startswith("leaves"):
        return "plant_leaf"
    if base.startswith(("flower", "sepals")):
        return "plant_petal"
    if base.startswith("prickles"):
        return "plant_prickle"
    if base.startswith("crown"):
        return "plant_crown"
    return None


def _sky(spec: mujoco.MjSpec, texture: str) -> None:
    """Add the sky: a cube map with clouds (``texture``, one of the shipped sky textures)."""
    from rosebot.sim.world.textures import SKY_GRID_LAYOUT, SKY_GRID_SIZE, texture_path

    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.file = str(texture_path(texture))
    sky.gridsize = list(SKY_GRID_SIZE)
    sky.gridlayout = SKY_GRID_LAYOUT


#: Grid spacing (m) MuJoCo renders planes with: one quad a metre (0.1 drew the ground as 40000 quads in every
#: pass, ~5 ms an image on llvmpipe; directional light and projected shadows look the same on a coarse grid).
_PLANE_GRID = 1.0


def _ground(spec: mujoco.MjSpec, material: str) -> None:
    ground = spec.worldbody.add_geom()
    ground.name = "ground"
    ground.type = mujoco.mjtGeom.mjGEOM_PLANE
    ground.size = [10, 10, _PLANE_GRID]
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
                 size=[half[0], half[1], _PLANE_GRID], material=material)


def _rod(spec: mujoco.MjSpec, name: str, a: np.ndarray, b: np.ndarray, radius: float,
         rgba: tuple[float, float, float, float], material: str | None = None) -> None:
    g = _visual_geom(spec, name, mujoco.mjtGeom.mjGEOM_CYLINDER, rgba=list(rgba))
    g.fromto = [*map(float, a), *map(float, b)]
    g.size = [radius, 0, 0]
    if material is not None:
        g.material = material


#: Height (m) of the point the sun's shadow frustum is centred on, above the bush's crown.
SHADOW_CENTRE_Z = 0.35


def _light(spec: mujoco.MjSpec, name: str, direction: np.ndarray, rgb: tuple, shadow: bool = False,
           ambient: tuple = (0.0, 0.0, 0.0), specular: float = 0.0) -> None:
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    light = spec.worldbody.add_light()
    light.name = name
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    # The shadow map's frustum is centred on the light's position along its direction: aim it at the bush.
    light.pos = [PLANT_SITE[0] - 3.0 * d[0], PLANT_SITE[1] - 3.0 * d[1], SHADOW_CENTRE_Z - 3.0 * d[2]]
    light.dir = d.tolist()
    light.castshadow = shadow
    light.diffuse = list(rgb)
    light.specular = [specular] * 3
    light.ambient = list(ambient)


def _sun(spec: mujoco.MjSpec, lighting: Lighting) -> None:
    """Add the sun (shadows) and the soft fill: sky light from above, a side fill and the ground's bounce."""
    d = lighting.sun_direction
    _light(spec, "sun", d, lighting.sun_rgb, shadow=lighting.shadows, ambient=lighting.ambient, specular=0.1)
    az = np.deg2rad(lighting.sun_azimuth + 180.0)
    _light(spec, "sky_fill", -np.array([0.4 * np.cos(az), 0.4 * np.sin(az), 1.0]), lighting.sky_fill)
    side = np.deg2rad(lighting.sun_azimuth + 90.0)
    _light(spec, "side_fill", -np.array([np.cos(side), np.sin(side), 0.25]), lighting.side_fill)
    _light(spec, "bounce", np.array([0.2 * np.cos(az), 0.2 * np.sin(az), 1.0]), lighting.bounce)
    spec.visual.headlight.ambient = [0.0, 0.0, 0.0]
    spec.visual.headlight.diffuse = [lighting.headlight] * 3
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]


def scenery_spot(rng: np.random.Generator, r_min: float, r_max: float, span_deg: float = 200.0,
                 margin: float = 0.0) -> np.ndarray:
    """Return a ground point (x, y) (world, m) ``r_min``..``r_max`` from the bush, beside or behind it.

    Never within ``margin`` (m, the size of what stands there) of the strip between the robot and the bush
    (x < the bush's x, |y| < ``ROBOT_STRIP_HALF_WIDTH`` from the bush's y): a point drawn there is drawn again,
    and after 50 tries pushed sideways out of it.
    """
    for _ in range(50):
        ang = np.deg2rad(rng.uniform(-span_deg / 2, span_deg / 2))
        r = rng.uniform(r_min, r_max)
        p = np.array([PLANT_SITE[0] + r * np.cos(ang), PLANT_SITE[1] + r * np.sin(ang)])
        if not _in_strip(p, margin):
            return p
    p[1] = PLANT_SITE[1] + np.copysign(ROBOT_STRIP_HALF_WIDTH + margin + 0.01, p[1] - PLANT_SITE[1] + 1e-12)
    return p


def _in_strip(xy: np.ndarray, margin: float = 0.0) -> bool | np.ndarray:
    """Return whether world points (..., 2+) lie in the robot's strip grown by ``margin`` (m) on every side."""
    xy = np.asarray(xy, dtype=float)
    half = ROBOT_STRIP_HALF_WIDTH + margin
    return (xy[..., 0] < PLANT_SITE[0] + margin) & (np.abs(xy[..., 1] - PLANT_SITE[1]) < half)




def _stakes(spec: mujoco.MjSpec, rng: np.random.Generator, count: int, wood: str,
            palette: tuple[tuple[float, float, float, float], ...]) -> list[np.ndarray]:
    """Add ``count`` support stakes near the plant (thin, slightly leaning poles); return their tops."""
    tops = []
    for k in range(count):
        base = scenery_spot(rng, 0.12, 0.5)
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
        a = scenery_spot(rng, 0.1, 0.9, span_deg=300.0)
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


def _mesh_geom(spec: mujoco.MjSpec, name: str, vertices: np.ndarray, faces: np.ndarray, rgba: tuple,
               material: str | None = None, uv: np.ndarray | None = None, group: int = 0) -> mujoco.MjsGeom:
    """Add a static, visual-only mesh geom (world frame, m)."""
    mesh = spec.add_mesh()
    mesh.name = name
    mesh.uservert = np.asarray(vertices, dtype=np.float32).ravel().tolist()
    mesh.userface = np.asarray(faces, dtype=np.int32).ravel().tolist()
    if uv is not None:
        mesh.usertexcoord = np.asarray(uv, dtype=np.float32).ravel().tolist()
    g = _visual_geom(spec, name, mujoco.mjtGeom.mjGEOM_MESH, meshname=name, rgba=list(rgba), group=group)
    if material is not None:
        g.material = material
    return g


def _two_sided(faces: np.ndarray) -> np.ndarray:
    return np.vstack([faces, faces[:, ::-1]])


def _weeds(spec: mujoco.MjSpec, rng: np.random.Generator, count: int, r_max: float = 1.3) -> None:
    """Add weeds round the bush: grass tufts (thin blades, like young shoots) and flat lobed rosettes."""
    verts, faces = [], []
    n = 0
    for _ in range(count):
        c = scenery_spot(rng, 0.15, r_max, span_deg=320.0, margin=0.15)
        if rng.random() < 0.6:  # a tuft of grass blades
            for _ in range(int(rng.integers(5, 14))):
                ang = rng.uniform(0, 2 * np.pi)
                base = np.array([c[0], c[1], 0.0]) + rng.normal(0, 0.015, 3) * [1, 1, 0]
                h = rng.uniform(0.04, 0.16)
                lean = rng.uniform(0.1, 0.6)
                d = np.array([lean * np.cos(ang), lean * np.sin(ang), 1.0])
                side = np.array([-np.sin(ang), np.cos(ang), 0.0]) * rng.uniform(0.002, 0.004)
                tip = base + h * d / np.linalg.norm(d)
                mid = 0.5 * (base + tip) + 0.3 * h * np.array([np.cos(ang), np.sin(ang), -0.4]) * lean
                verts.append(np.array([base - side, base + side, mid + 0.6 * side, mid - 0.6 * side, tip]))
                faces.append(np.array([[0, 1, 2], [0, 2, 3], [3, 2, 4]]) + n)
                n += 5
        else:  # a rosette (dandelion, plantain): lobed leaves flat on the ground
            for k in range(int(rng.integers(5, 10))):
                ang = rng.uniform(0, 2 * np.pi)
                length = rng.uniform(0.04, 0.12)
                u = np.array([np.cos(ang), np.sin(ang), 0.0])
                w = np.array([-np.sin(ang), np.cos(ang), 0.0])
                base = np.array([c[0], c[1], 0.004 + 0.001 * k])
                xs = np.linspace(0.0, 1.0, 6)
                half = length * 0.18 * np.sin(np.pi * xs) * (1.0 + 0.35 * (np.arange(6) % 2))
                left = base + length * xs[:, None] * u + half[:, None] * w + [0, 0, 0.01 * length]
                right = base + length * xs[:, None] * u - half[:, None] * w + [0, 0, 0.01 * length]
                verts.append(np.vstack([left, right]))
                for j in range(5):
                    faces.append(np.array([[j, 6 + j, 6 + j + 1], [j, 6 + j + 1, j + 1]]) + n)
                n += 12
    if verts:
        f = _two_sided(np.vstack(faces))
        colour = (0.13 + 0.04 * rng.random(), 0.24 + 0.06 * rng.random(), 0.07, 1.0)
        _mesh_geom(spec, "env/weeds", np.vstack(verts), f, colour)


def _hose(spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
    """Add a garden hose lying on the ground beside and behind the bush: a long, thin, curved tube."""
    from rosebot.sim.world.plant_mesh import tube_mesh

    start = scenery_spot(rng, 0.5, 0.9, span_deg=180.0, margin=0.1)
    heading = np.arctan2(start[1] - PLANT_SITE[1], start[0] - PLANT_SITE[0]) + np.pi / 2 * rng.choice([-1, 1])
    pts = [np.array([start[0], start[1]])]
    for _ in range(90):
        heading += rng.normal(0, 0.12)
        nxt = pts[-1] + 0.04 * np.array([np.cos(heading), np.sin(heading)])
        if _in_strip(nxt, 0.1) or np.linalg.norm(nxt - PLANT_SITE) < 0.3:
            heading += np.pi / 2
            continue
        pts.append(nxt)
    r = rng.uniform(0.007, 0.01)
    xyz = np.column_stack([np.asarray(pts), np.full(len(pts), r)])
    v, f, _ = tube_mesh(xyz, np.full(len(xyz), r), sides=8)
    colour = [(0.10, 0.45, 0.14, 1.0), (0.85, 0.62, 0.08, 1.0), (0.12, 0.28, 0.60, 1.0),
              (0.75, 0.25, 0.08, 1.0)][int(rng.integers(4))]
    _mesh_geom(spec, "env/hose", v, f, colour)


def _plant_labels(spec: mujoco.MjSpec, rng: np.random.Generator, count: int) -> None:
    """Add plastic plant labels pushed into the soil near the bush: a thin stake with a tag on top."""
    for k in range(count):
        c = scenery_spot(rng, 0.18, 0.45, span_deg=200.0, margin=0.06)
        h = rng.uniform(0.1, 0.22)
        lean = rng.normal(0, 0.15, 2)
        top = np.array([c[0] + lean[0] * h, c[1] + lean[1] * h, h])
        colour = [(0.92, 0.92, 0.90, 1.0), (0.90, 0.80, 0.20, 1.0), (0.20, 0.22, 0.25, 1.0)][int(rng.integers(3))]
        _rod(spec, f"env/label_stake{k}", np.array([c[0], c[1], -0.02]), top, 0.0025, colour)
        yaw = rng.uniform(0, np.pi)
        _visual_geom(spec, f"env/label_tag{k}", mujoco.mjtGeom.mjGEOM_BOX, pos=top.tolist(),
                     quat=[float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))],
                     size=[0.025, 0.0015, 0.015], rgba=list(colour))


def _pots(spec: mujoco.MjSpec, rng: np.random.Generator, count: int) -> None:
    """Add flower pots (terracotta or plastic) with soil, some with a small leafy plant."""
    from rosebot.sim.world.plant_mesh import tube_mesh

    for k in range(count):
        c = scenery_spot(rng, 0.55, 1.3, span_deg=220.0, margin=0.15)
        h = rng.uniform(0.12, 0.28)
        r_top = rng.uniform(0.07, 0.15)
        r_bot = 0.72 * r_top
        z = np.array([0.0, 0.85 * h, h])
        v, f, _ = tube_mesh(np.column_stack([np.full(3, c[0]), np.full(3, c[1]), z]),
                            np.array([r_bot, r_top * 0.98, r_top]), sides=20)
        colour = [(0.66, 0.34, 0.20, 1.0), (0.58, 0.30, 0.19, 1.0), (0.10, 0.10, 0.11, 1.0),
                  (0.25, 0.35, 0.28, 1.0)][int(rng.integers(4))]
        _mesh_geom(spec, f"env/pot{k}", v, f, colour)
        _visual_geom(spec, f"env/pot_soil{k}", mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[c[0], c[1], h + 0.001],
                     size=[0.95 * r_top, 0.002, 0], rgba=[0.18, 0.12, 0.08, 1.0])
        if rng.random() < 0.6:
            _visual_geom(spec, f"env/pot_plant{k}", mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                         pos=[c[0], c[1], h + 0.6 * r_top], size=[1.1 * r_top, 1.1 * r_top, 0.8 * r_top],
                         rgba=[0.14, 0.30 + 0.1 * rng.random(), 0.09, 1.0])


def _neighbours(spec: mujoco.MjSpec, rng: np.random.Generator, season, spots: list[np.ndarray]) -> list[Neighbour]:
    """Add neighbouring rose bushes (label 0) at ``spots`` (world x, y); return them.

    Each is a generated bush of the pruned bush's ``season`` (drawn when None); branches reaching into the
    robot's strip are left off, with everything on them.
    """
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import ATLAS_MATERIAL, plant_geometry
    from rosebot.sim.world.plant_skeleton import PlantSkeleton, plant_pose

    out = []
    for k, xy in enumerate(spots):
        sk = generate_plant(np.random.default_rng(rng.integers(0, 2**63 - 1)), season=season,
                            height=float(np.clip(rng.normal(0.6, 0.15), 0.35, 1.0)))
        yaw = float(rng.uniform(0, 2 * np.pi))
        T = plant_pose((float(xy[0]), float(xy[1]), 0.0), yaw)
        bad = set()
        for b in sk.branches:
            w = b.points @ T[:3, :3].T + T[:3, 3]
            if np.any(_in_strip(w[:, :2], 0.16)):  # leaves reach ~15 cm from their branch
                bad.add(b.id)
                bad.update(sk.descendants(b.id))
        keep = tuple(b for b in sk.branches if b.id not in bad)
        if not keep:
            continue
        ids = {b.id for b in keep}
        sk = PlantSkeleton(keep, tuple(lf for lf in sk.leaves if lf.branch_id in ids),
                           tuple(f for f in sk.flowers if f.branch_id in ids), sk.params)
        geo = plant_geometry(sk, thorns=False, coarse=True)
        R, t = T[:3, :3], T[:3, 3]
        ensure_plant_material(spec, ATLAS_MATERIAL)
        vs, fs, uvs, n = [], [], [], 0
        for bm in geo.branches:
            vs.append(np.asarray(bm.mesh.vertices) @ R.T + t)
            fs.append(np.asarray(bm.mesh.faces) + n)
            uvs.append(np.asarray(bm.mesh.visual.uv))
            n += len(bm.mesh.vertices)
        tint = float(np.mean([bm.rgba[0] for bm in geo.branches]))
        _mesh_geom(spec, f"env/neighbour{k}/wood", np.vstack(vs), np.vstack(fs), (tint, tint, tint, 1.0),
                   material=ATLAS_MATERIAL, uv=np.vstack(uvs), group=1)
        for name, tm, rgba in geo.extras:
            mat = extra_material(name)
            if mat is not None:
                ensure_plant_material(spec, mat)
            _mesh_geom(spec, f"env/neighbour{k}/{name}", np.asarray(tm.vertices) @ R.T + t, np.asarray(tm.faces), rgba,
                       material=mat, group=1)
        out.append(Neighbour(skeleton=sk, position=(float(xy[0]), float(xy[1]), 0.0), yaw=yaw))
    return out


def _bed_spots(rng: np.random.Generator, count: int, r: tuple[float, float], span_deg: float,
               min_gap: float = 0.45) -> list[np.ndarray]:
    """Return ``count`` crowns for neighbouring bushes ``r`` m from the bush, beside and behind, apart."""
    spots: list[np.ndarray] = []
    for _ in range(40 * count):
        if len(spots) == count:
            break
        p = scenery_spot(rng, r[0], r[1], span_deg=span_deg, margin=0.05)
        if all(np.linalg.norm(p - q) >= min_gap for q in spots):
            spots.append(p)
    return spots


# -- the environments ----------------------------------------------------------------------------------

def _garden(spec: mujoco.MjSpec, rng: np.random.Generator, season=None) -> list[Neighbour]:
    """A specimen rose in a lawn enclosed by clipped hedges: shrubs, stakes, a hose, pots and weeds, a blue sky."""
    _sky(spec, LIGHTING["garden"].sky)
    _ground(spec, texture_material(spec, "lawn", "lawn", repeat=(1.2, 1.2)))
    hedge = texture_material(spec, "hedge", "hedge", repeat=(0.9, 0.9))
    _enclosure(spec, hedge, half=3.0, height=1.8, prefix="hedge")
    _shrubs(spec, rng, texture_material(spec, "shrub", "hedge", repeat=(1.5, 1.5), rgba=(0.95, 1.0, 0.9, 1.0)),
            count=5, radius=2.3)
    wood = texture_material(spec, "stake_wood", "wood", uniform=False)
    _stakes(spec, rng, 2, wood, ((0.80, 0.70, 0.42, 1.0), (0.70, 0.62, 0.40, 1.0)))
    _twigs(spec, rng, 4, wood)
    _weeds(spec, rng, int(rng.integers(6, 14)))
    _hose(spec, rng)
    _pots(spec, rng, int(rng.integers(1, 4)))
    _plant_labels(spec, rng, 1)
    _sun(spec, LIGHTING["garden"])
    return []  # a specimen rose: the beds with neighbours are the other environments


def _brick_wall(spec: mujoco.MjSpec, rng: np.random.Generator, season=None) -> list[Neighbour]:
    """A soil rose bed against a brick wall with training wires, roses along it, pots, low warm evening sun."""
    _sky(spec, LIGHTING["brick_wall"].sky)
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
    _weeds(spec, rng, int(rng.integers(4, 10)), r_max=0.9)
    _pots(spec, rng, int(rng.integers(0, 3)))
    _plant_labels(spec, rng, int(rng.integers(1, 3)))
    spots = [np.array([cx + rng.uniform(0.0, min(0.3, wall_x - cx - 0.3)), cy + sgn * rng.uniform(0.6, 0.8)])
             for sgn in (-1.0, 1.0) if rng.random() < 0.75]
    neighbours = _neighbours(spec, rng, season, spots)
    _sun(spec, LIGHTING["brick_wall"])
    return neighbours


def _fence(spec: mujoco.MjSpec, rng: np.random.Generator, season=None) -> list[Neighbour]:
    """Bark mulch before a wooden picket fence, stakes joined by wire, a hose, weeds, hedge beyond, overcast sky."""
    _sky(spec, LIGHTING["fence"].sky)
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
    _weeds(spec, rng, int(rng.integers(8, 18)), r_max=1.0)
    _hose(spec, rng)
    _plant_labels(spec, rng, int(rng.integers(0, 2)))
    spots = [np.array([cx + rng.uniform(0.05, min(0.25, fence_x - cx - 0.3)), cy + sgn * rng.uniform(0.6, 0.8)])
             for sgn in (-1.0, 1.0) if rng.random() < 0.5]
    neighbours = _neighbours(spec, rng, season, spots)
    _sun(spec, LIGHTING["fence"])
    return neighbours


def _rose_bed(spec: mujoco.MjSpec, rng: np.random.Generator, season=None) -> list[Neighbour]:
    """A rose bed in a park: 2-4 neighbouring bushes, a support hoop, labels, weeds, hedges, high noon sun."""
    _sky(spec, LIGHTING["rose_bed"].sky)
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
    _visual_geom(spec, "env/bed", mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[cx + 0.3, cy, 0.0], size=[1.0, 0.004, 0],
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
    _weeds(spec, rng, int(rng.integers(5, 12)), r_max=1.0)
    _plant_labels(spec, rng, int(rng.integers(1, 4)))
    neighbours = _neighbours(spec, rng, season, _bed_spots(rng, int(rng.integers(2, 5)), (0.5, 0.75), 200.0))
    _sun(spec, LIGHTING["rose_bed"])
    return neighbours


ENVIRONMENTS: dict[str, EnvBuilder] = {
    "garden": _garden,
    "brick_wall": _brick_wall,
    "fence": _fence,
    "rose_bed": _rose_bed,
}
DEFAULT_ENVIRONMENT = "garden"


def add_environment(spec: mujoco.MjSpec, name: str, rng: np.random.Generator,
                    season: str | float | None = None) -> list[Neighbour]:
    """Return the neighbouring bushes planted after adding the scenery of environment ``name`` to ``spec``.

    ``season`` (a ``plant_generator.SEASONS`` name or a foliage fraction) is the pruned bush's, which its
    neighbours share; None lets them draw their own.
    """
    if not isinstance(name, str):
        raise SimError(f"env must be a string, one of {sorted(ENVIRONMENTS)}; got {name!r}")
    check_choice("env", name, sorted(ENVIRONMENTS))
    if not isinstance(rng, np.random.Generator):
        raise SimError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return list(ENVIRONMENTS[name](spec, rng, season=season) or [])
