"""Bench rows that need the simulator's world: rendering, physics, kinematics, plant generation, dataset samples.

Every row runs its stage once per call on inputs prepared beforehand (see :mod:`rosebot.sim.bench.registry`).
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["bench_cases", "dataset_cases", "msaa_cases", "scene_cases"]

BenchCase = tuple[str, Callable[[], object]]


def scene_cases() -> list[BenchCase]:
    """Return the rows render.stereo_pair (720x480), physics.step and kinematics.fk_jacobian."""
    import mujoco
    import pinocchio as pin

    from rosebot.control.frames import CUT_SITE, arm_mjcf_path
    from rosebot.sim.render.capture import default_plants
    from rosebot.sim.render.renderer import Renderer
    from rosebot.sim.world.scene import build_scene

    scene = build_scene(default_plants(0))
    renderer = Renderer(scene)

    def stereo_pair() -> object:
        return renderer.stereo(depth=True, segmentation=True)

    def physics_step() -> None:
        mujoco.mj_step(scene.model, scene.data)

    model = pin.buildModelFromMJCF(str(arm_mjcf_path()))
    data = model.createData()
    fid = model.getFrameId(CUT_SITE)
    q = pin.neutral(model)

    def fk_jacobian() -> object:
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        return pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    return [("render.stereo_pair", stereo_pair), ("physics.step", physics_step),
            ("kinematics.fk_jacobian", fk_jacobian)]


def msaa_cases() -> list[BenchCase]:
    """Return the row render.stereo_pair_msaa4: render.stereo_pair's scene and pair, RGB with 4x MSAA."""
    from rosebot.sim.render.capture import default_plants
    from rosebot.sim.render.renderer import Renderer
    from rosebot.sim.world.scene import build_scene

    renderer = Renderer(build_scene(default_plants(0)), msaa=4)

    def stereo_pair_msaa4() -> object:
        return renderer.stereo(depth=True, segmentation=True)

    return [("render.stereo_pair_msaa4", stereo_pair_msaa4)]


def dataset_cases() -> list[BenchCase]:
    """Return the rows plant.generate (skeleton), plant.mesh and dataset.sample (720x480, written to disk)."""
    from rosebot.sim.datasets import DatasetConfig, DatasetRig, render_sample, write_sample
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import plant_geometry

    counter = iter(range(10**9))

    def generate() -> object:
        return generate_plant(np.random.default_rng(next(counter) % 36))

    skeleton = generate_plant(np.random.default_rng(0))

    def mesh() -> object:
        return plant_geometry(skeleton)

    cfg = DatasetConfig(plants=1, views=10**6, seed=0)
    rig = DatasetRig.build(skeleton, cfg.env_of(0), cfg.scene_seed(0), 0.0)
    tmp = Path(tempfile.mkdtemp(prefix="rosebot-bench-"))
    views = iter(range(10**9))

    def sample() -> object:
        arrays, record = render_sample(rig, cfg, 0, next(views))
        write_sample(tmp / "s", arrays)
        return record

    weakref.finalize(sample, shutil.rmtree, tmp, True)
    weakref.finalize(sample, rig.close)
    return [("plant.generate", generate), ("plant.mesh", mesh), ("dataset.sample", sample)]


def bench_cases() -> list[BenchCase]:
    """Return every row of this module: the scene rows, the anti-aliased pair, then the plant and dataset rows."""
    return scene_cases() + msaa_cases() + dataset_cases()
