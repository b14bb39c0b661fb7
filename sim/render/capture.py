"""One seeded wrist stereo capture: the default scene, the survey view, the files and picture sheet it writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["SURVEY_EYE", "SURVEY_TARGET", "capture_sheet", "default_plants", "render_capture", "survey_configuration",
           "write_capture"]


def default_plants(seed: int):
    """Return the plants of the default scene for run seed ``seed``: its bush at the default spot (plant frame m)."""
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_mesh import plant_geometry

    skeleton = generate_plant(run_seeds(seed).rng("plant"))
    return [plant_geometry(skeleton)]


#: Survey view of the default plant spot (world frame, m): the wrist camera's eye and the point it looks at.
SURVEY_EYE = (0.10, 0.10, 0.55)
SURVEY_TARGET = (0.55, 0.0, 0.35)


def survey_configuration(scene) -> np.ndarray:
    """Return the arm joint angles (rad) that put the left camera at SURVEY_EYE looking at SURVEY_TARGET."""
    from rosebot.control.ik import Unreachable
    from rosebot.control.robot import Robot
    from rosebot.control.view_ik import solve_view_ik
    from rosebot.sim.world.scene import HOME_Q

    base = scene.T_world_base
    to_base = np.linalg.inv(base)

    def b(p):
        return (to_base @ np.array([*p, 1.0]))[:3]

    sol = solve_view_ik(Robot(), b(SURVEY_EYE), b(SURVEY_TARGET), HOME_Q, np.random.default_rng(0))
    if isinstance(sol, Unreachable):
        raise SimError(f"the survey view is unreachable: {sol.reason}")
    return sol.q


def render_capture(seed: int = 0, env: str | None = None, width: int | None = None, height: int | None = None):
    """Return (Scene, StereoFrame, overview RGB) of the scene for run seed ``seed``, wrist pair at the survey view."""
    from rosebot.sim.render.renderer import Renderer
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.environments import DEFAULT_ENVIRONMENT
    from rosebot.sim.world.scene import build_scene

    scene = build_scene(default_plants(seed), env=env or DEFAULT_ENVIRONMENT, seed=run_seeds(seed).rng("scene"))
    scene.set_arm(survey_configuration(scene))
    with Renderer(scene, width=width, height=height) as renderer:
        frame = renderer.stereo()
        overview = renderer.view()
    return scene, frame, overview


def capture_sheet(frame, overview: np.ndarray | None = None, tile_width: int = 360) -> np.ndarray:
    """Return an RGB sheet of a capture: left, right, branch labels, depth (0.1-2 m, turbo), overview."""
    import cv2

    from rosebot.sim.render.sheets import label_colours, tile_sheet

    h = int(round(frame.camera.height * tile_width / frame.camera.width))
    z = np.clip((np.nan_to_num(frame.depth, posinf=2.0) - 0.1) / 1.9, 0, 1)
    depth = cv2.applyColorMap((255 * (1 - z)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
    tiles = [(frame.left, "left"), (frame.right, "right"), (label_colours(frame.segmentation), "branch labels"),
             (depth, "depth 0.1-2 m")]
    if overview is not None:
        tiles.append((overview, "outside view"))
    return tile_sheet(tiles, tile_width, h)


def write_capture(out: Path, frame, overview: np.ndarray | None = None) -> list[Path]:
    """Return the paths written: left/right PNG, depth.npy (m), seg.png (branch labels), camera.json."""
    import cv2

    from rosebot.vision.camera import save_camera_json
    from rosebot.vision.dataset_io import write_rgb

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "left.png", out / "right.png", out / "depth.npy", out / "seg.png", out / "camera.json"]
    write_rgb(paths[0], frame.left)
    write_rgb(paths[1], frame.right)
    np.save(paths[2], frame.depth.astype(np.float32))
    cv2.imwrite(str(paths[3]), frame.segmentation.astype(np.uint16))
    save_camera_json(paths[4], frame.camera, frame.T_world_cam)
    if overview is not None:
        paths.append(out / "overview.png")
        write_rgb(paths[-1], overview)
    paths.append(out / "report.png")
    write_rgb(paths[-1], capture_sheet(frame, overview))
    return paths
