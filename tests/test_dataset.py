"""``rosebot dataset``: layout contract, ground truth against the mesh, determinism, resume, check, show."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rosebot.sim.cli import main as rosebot_main
from rosebot.sim.datasets import (
    DatasetConfig,
    DatasetRig,
    check_dataset,
    contact_sheet,
    make_dataset,
    render_sample,
)
from rosebot.sim.errors import SimError
from rosebot.vision.dataset_io import SAMPLE_FILES, load_manifest, load_sample

TINY = {"plants": 2, "views": 2, "seed": 3, "envs": ("garden", "fence"), "width": 180, "height": 120}


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds") / "a"
    make_dataset(root, DatasetConfig(**TINY), workers=1, progress=False)
    return root


def test_layout_follows_the_vision_contract(tiny: Path) -> None:
    manifest = load_manifest(tiny)
    assert manifest["format"] == "rosebot.dataset/1"
    assert manifest["folds"] == {"0": ["garden"], "1": ["fence"]}
    assert len(manifest["samples"]) == 4
    stats = json.loads((tiny / "stats.json").read_text())
    for entry in manifest["samples"]:
        assert set(entry["files"]) == set(SAMPLE_FILES)
        assert entry["env"] in ("garden", "fence") and entry["fold"] == ("garden", "fence").index(entry["env"])
        assert {"plant", "plant_seed", "view", "distance_m"} <= set(entry)
        assert 0.25 <= entry["distance_m"] <= 1.2
        s = load_sample(tiny, entry)
        assert s.left.shape == (120, 180, 3) and s.mask.shape == (120, 180)
        assert s.depth.dtype == np.float32 and s.disparity.dtype == np.float32
        finite = np.isfinite(s.depth)
        np.testing.assert_allclose(s.disparity[finite], s.camera.fx * s.camera.baseline / s.depth[finite], rtol=1e-5)
        assert np.isnan(s.disparity[~finite]).all()
        assert 0 < stats["brightness"][entry["id"]] < 255
    assert check_dataset(tiny, progress=False) == []
    for p in manifest["plants"]:
        assert (tiny / p["skeleton"]).is_file()


def test_rig_uses_the_wrist_camera_model() -> None:
    from rosebot.sim.render.renderer import camera_model

    cfg = DatasetConfig(plants=1, views=1, seed=0)
    from rosebot.sim.datasets import plant_setup

    skeleton, yaw = plant_setup(cfg, 0)
    rig = DatasetRig.build(skeleton, "garden", cfg.scene_seed(0), yaw, width=180, height=120)
    try:
        m = rig.scene.model
        assert camera_model(m, "rig/left_camera", "rig/right_camera") == camera_model(m)
        assert rig.camera == camera_model(m).scaled(180, 120)
        # The robot is hidden: none of its geoms is rendered.
        hidden = [i for i in range(m.ngeom) if m.body(m.geom_bodyid[i]).name.startswith("arm/")]
        assert hidden and all(m.geom_rgba[i, 3] == 0 for i in hidden)
    finally:
        rig.close()


def test_rig_shows_the_cutter_where_the_wrist_camera_sees_it() -> None:
    import mujoco

    from rosebot.control.frames import CUT_SITE, LEFT_CAMERA_SITE
    from rosebot.sim.datasets import plant_setup
    from rosebot.sim.world.scene import HOME_Q, build_scene

    cfg = DatasetConfig(plants=1, views=1, seed=0)
    skeleton, yaw = plant_setup(cfg, 0)
    # Where the cut point lies in the left optical frame of the real arm.
    arm_scene = build_scene([], env="garden", seed=0)
    m, d = arm_scene.model, arm_scene.data
    d.qpos[: len(HOME_Q)] = HOME_Q
    mujoco.mj_kinematics(m, d)
    cam, cut = m.site(f"arm/{LEFT_CAMERA_SITE}").id, m.site(f"arm/{CUT_SITE}").id
    expected = d.site_xmat[cam].reshape(3, 3).T @ (d.site_xpos[cut] - d.site_xpos[cam])
    images = {}
    for cutter in (True, False):
        rig = DatasetRig.build(skeleton, "garden", cfg.scene_seed(0), yaw, width=180, height=120, randomize=False,
                               cutter=cutter)
        try:
            if cutter:
                np.testing.assert_allclose(rig.cutter_points[0], expected, atol=1e-9)
                u, v = rig.camera.project(expected[None])[0]
            T = np.eye(4)
            T[:3, 3] = (0.0, 0.0, 3.0)  # up in the sky, looking down at the lawn
            T[:3, :3] = np.diag([1.0, -1.0, -1.0])
            rig.set_pose(T)
            images[cutter] = rig.renderer.rgb("rig/left_camera").astype(int)
            if cutter:
                labels = rig.renderer.segmentation("rig/left_camera")
        finally:
            rig.close()
    changed = np.abs(images[True] - images[False]).sum(2) > 30
    assert changed[int(v), int(u) :].any() and changed[int(v) :, int(u)].any()  # the jaws, below the cut point
    assert changed[: int(v) - 10].sum() < 0.05 * changed.sum()  # the upper part: at most the jaws' shadow far below
    assert not labels[changed].any()  # the cutter is not a branch


def test_reprojected_skeleton_lies_in_the_mask() -> None:
    """Every centreline point at least 2 px thick projects onto its own branch, unless something nearer hides it."""
    from rosebot.sim.datasets import plant_setup

    cfg = DatasetConfig(plants=1, views=5, seed=11, randomize=False)  # the full 720x480 wrist camera
    skeleton, yaw = plant_setup(cfg, 0)
    rig = DatasetRig.build(skeleton, cfg.env_of(0), cfg.scene_seed(0), yaw, cfg.width, cfg.height, False)
    try:
        checked = hits = 0
        for view in range(cfg.views):
            arrays, record = render_sample(rig, cfg, 0, view)
            cam, T = arrays["camera"]
            pts = arrays["skeleton3d"].astype(np.float64)
            labels, depth = arrays["branch_ids"].astype(np.int64), arrays["depth"]
            front = pts[:, 2] > 0.05
            uv = cam.project(pts[front, :3])
            u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
            p = pts[front]
            inside = (u >= 1) & (u < cam.width - 1) & (v >= 1) & (v < cam.height - 1)
            thick = p[:, 3] * cam.fx / p[:, 2] >= 1.0  # at least 2 px across
            sel = inside & thick
            u, v, p = u[sel], v[sel], p[sel]
            if len(p) == 0:
                continue
            own = labels[v, u] == p[:, 4].astype(int)
            # Not its own branch there: then something in front of the centreline hides it (another branch,
            # a leaf, or the parent a child starts inside) -- never a surface behind it.
            occluded = depth[v, u] < p[:, 2]
            assert np.mean(own | occluded) > 0.99, f"view {view}: skeleton off the mask"
            # Where a point is seen, the rendered depth is the near side of its tube (or a prickle on it).
            # A ray meeting the tube's axis at angle phi enters it r / sin(phi) before the axis.
            gap = p[own, 2] - depth[v, u][own]
            idx = np.flatnonzero(front)[sel][own]
            ids = pts[:, 4]
            nxt = np.where(ids[np.minimum(idx + 1, len(pts) - 1)] == ids[idx], np.minimum(idx + 1, len(pts) - 1), idx)
            prv = np.where(ids[np.maximum(idx - 1, 0)] == ids[idx], np.maximum(idx - 1, 0), idx)
            tangent = pts[nxt, :3] - pts[prv, :3]
            tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
            ray = p[own, :3] / np.linalg.norm(p[own, :3], axis=1, keepdims=True)
            sin_phi = np.sqrt(np.clip(1 - np.einsum("ij,ij->i", tangent, ray) ** 2, 0.05, 1.0))
            expected = p[own, 3] / sin_phi * ray[:, 2]
            err = np.abs(gap - expected) / p[own, 3]
            # (pixel rounding and the polygonal tube account for ~0.15 r; prickles for the tail)
            assert np.all(gap > -0.003) and np.median(err) < 0.25 and np.percentile(err, 90) < 1.0
            checked += len(p)
            hits += int(own.sum())
            skel = arrays["skeleton"] > 0
            assert skel.any() == (arrays["mask"] > 0).any()
            assert not (skel & ~(_dilate(arrays["mask"] > 0))).any()
        assert checked > 200 and hits > 0.3 * checked
    finally:
        rig.close()


def _dilate(mask: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def test_same_seed_is_byte_identical_with_workers_and_after_resume(tiny: Path, tmp_path: Path) -> None:
    other = tmp_path / "b"
    make_dataset(other, DatasetConfig(**TINY), workers=2, progress=False, chunk=1)
    assert _files(other) == _files(tiny)
    resumed = tmp_path / "c"
    make_dataset(resumed, DatasetConfig(**TINY), workers=1, progress=False, chunk=1, stop_after=1)
    assert not (resumed / "manifest.json").exists()
    assert len(list((resumed / "samples").iterdir())) == 1
    make_dataset(resumed, DatasetConfig(**TINY), workers=1, progress=False)
    assert _files(resumed) == _files(tiny)
    with pytest.raises(SimError, match="another --out"):
        make_dataset(resumed, DatasetConfig(**{**TINY, "seed": 4}), progress=False)


def test_check_names_missing_and_corrupt_files(tiny: Path, tmp_path: Path, capsys) -> None:
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(tiny, broken)
    (broken / "samples" / "000001" / "depth.npy").unlink()
    (broken / "samples" / "000002" / "left.png").write_bytes(b"not a png")
    problems = check_dataset(broken, progress=False)
    assert any("samples/000001/depth.npy: missing" in p for p in problems)
    assert any("000002" in p and "corrupt" in p for p in problems)
    assert rosebot_main(["dataset", "check", str(broken), "--quiet"]) == 1
    assert "depth.npy: missing" in capsys.readouterr().out
    assert rosebot_main(["dataset", "check", str(tiny), "--quiet"]) == 0


def test_show_writes_a_contact_sheet(tiny: Path, tmp_path: Path) -> None:
    from rosebot.vision.dataset_io import read_rgb

    sheet = contact_sheet(tiny, 1, tile_width=180)
    assert sheet.shape == (24 + 2 * 120, 3 * 180, 3)
    out = tmp_path / "sheet.png"
    assert rosebot_main(["dataset", "show", str(tiny), "--index", "1", "--out", str(out)]) == 0
    assert read_rgb(out).shape[2] == 3
    with pytest.raises(SimError, match="index"):
        contact_sheet(tiny, 99)


def test_bad_arguments_name_the_argument(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:  # argparse's own one-line usage error
        rosebot_main(["dataset", "make", "--out", str(tmp_path / "x"), "--plants", "0", "--quiet"])
    assert exc.value.code == 2 and "--plants" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert rosebot_main(["dataset", "make", "--out", str(tmp_path / "x"), "--plants", "1", "--views", "1",
                             "--envs", "garden,moon", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "moon" in err and "rose_bed" in err
    with pytest.raises(SimError, match="workers"):
        make_dataset(tmp_path / "y", DatasetConfig(plants=1, views=1), workers=0)
    with pytest.raises(SimError, match="width and height"):
        DatasetConfig(plants=1, views=1, width=100)
    with pytest.raises(SimError, match="distance_range"):
        DatasetConfig(plants=1, views=1, distance_range=(0.1, 0.4))
    with pytest.raises(SimError, match="distance_range"):
        DatasetConfig(plants=1, views=1, distance_range=(0.5, 0.3))


def test_views_stay_in_the_asked_distance_range(tmp_path: Path) -> None:
    root = tmp_path / "near"
    assert rosebot_main(["dataset", "make", "--out", str(root), "--plants", "1", "--views", "3", "--seed", "5",
                             "--width", "180", "--height", "120", "--distance", "0.2", "0.35", "--quiet"]) == 0
    manifest = load_manifest(root)
    assert manifest["params"]["distance_range"] == [0.2, 0.35]
    assert all(0.2 <= e["distance_m"] <= 0.35 for e in manifest["samples"])


def test_msaa_dataset_smooths_images_and_keeps_the_ground_truth(tiny: Path, tmp_path: Path) -> None:
    smooth = tmp_path / "msaa"
    one = {**TINY, "plants": 1, "views": 1}
    make_dataset(smooth, DatasetConfig(**one, msaa=4), workers=1, progress=False)
    make_dataset(tmp_path / "plain", DatasetConfig(**one), workers=1, progress=False)
    a_manifest, b_manifest = load_manifest(tmp_path / "plain"), load_manifest(smooth)
    assert "msaa" not in a_manifest["params"] and b_manifest["params"]["msaa"] == 4
    a = load_sample(tmp_path / "plain", a_manifest["samples"][0])
    b = load_sample(smooth, b_manifest["samples"][0])
    for key in ("mask", "branch_ids", "depth", "disparity", "skeleton"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert not np.array_equal(a.left, b.left)
    assert check_dataset(smooth, progress=False) == []
    with pytest.raises(SimError, match="msaa must be one of"):
        DatasetConfig(**one, msaa=3)


def test_dataset_make_refuses_a_sample_count_msaa_cannot_take(tmp_path: Path, capsys) -> None:
    out = tmp_path / "d"
    assert rosebot_main(["dataset", "make", "--out", str(out), "--plants", "1", "--views", "1", "--msaa", "3"]) == 2
    assert "msaa must be one of [0, 2, 4, 8]" in capsys.readouterr().err
    assert not out.exists()


def test_a_windy_dataset_draws_each_bush_bent_by_its_wind(tmp_path: Path) -> None:
    one = {**TINY, "plants": 1, "views": 1}
    windy, still = tmp_path / "windy", tmp_path / "still"
    assert rosebot_main(["dataset", "make", "--out", str(windy), "--plants", "1", "--views", "1", "--seed", "3",
                         "--envs", "garden", "--width", "180", "--height", "120", "--wind", "10", "--quiet"]) == 0
    make_dataset(still, DatasetConfig(**one), workers=1, progress=False)
    manifest = load_manifest(windy)
    assert manifest["params"]["wind"] == 10.0 and "wind" not in load_manifest(still)["params"]
    bent = json.loads((windy / "plants" / "plant_0000.json").read_text())
    rest = json.loads((still / "plants" / "plant_0000.json").read_text())
    shown = bent["params"]["wind"]
    assert shown["mean_mps"] == 10.0 and shown["seconds"] == 2.0 and shown["max_speed_mps"] > 0
    assert [b["id"] for b in bent["branches"]] == [b["id"] for b in rest["branches"]]
    moved = max(float(np.abs(np.subtract(a["points"], b["points"])).max())
                for a, b in zip(bent["branches"], rest["branches"], strict=True))
    assert moved > 1e-3 and moved == pytest.approx(shown["max_deflection_m"], rel=0.8)  # per axis vs norm
    assert all(a["radii"] == b["radii"] for a, b in zip(bent["branches"], rest["branches"], strict=True))
    assert check_dataset(windy, progress=False) == []  # labels and depth are the bent bush's
    with pytest.raises(SimError, match="wind must be a mean wind speed"):
        DatasetConfig(**one, wind=20.0)
