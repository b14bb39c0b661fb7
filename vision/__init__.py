"""rosebot.vision: the stereo pipeline of Cuevas-Velasquez et al. (pure numpy/OpenCV/torch, no MuJoCo).

Heavy stages (torch) are imported on first use, so ``import rosebot.vision`` stays cheap.
"""

from __future__ import annotations

import importlib

from rosebot.vision.camera import CameraModel, StereoFrame, load_camera_json, save_camera_json
from rosebot.vision.errors import VisionError

# Public names resolved lazily on first attribute access (PEP 562): name -> module.
_LAZY = {
    "reconstruct": "rosebot.vision.pipeline",
    "run_pipeline": "rosebot.vision.pipeline",
    "PipelineResult": "rosebot.vision.pipeline",
    "Reconstruction": "rosebot.vision.reconstruction",
    "Branch3D": "rosebot.vision.reconstruction",
    "reconstruct_3d": "rosebot.vision.reconstruction",
    "segment": "rosebot.vision.segmentation",
    "Segmenter": "rosebot.vision.segmentation",
    "load_segmenter": "rosebot.vision.segmentation",
    "compute_disparity": "rosebot.vision.disparity",
    "improve_segmentation": "rosebot.vision.fusion",
    "improve_disparity": "rosebot.vision.fusion",
    "skeletonize_mask": "rosebot.vision.skeleton",
    "find_branches": "rosebot.vision.branches",
    "BranchGraph": "rosebot.vision.branches",
    "Cylinder": "rosebot.vision.voxel_fusion",
    "FusionView": "rosebot.vision.voxel_fusion",
    "VoxelGrid": "rosebot.vision.voxel_fusion",
    "fuse_views": "rosebot.vision.voxel_fusion",
    "view_from_pipeline": "rosebot.vision.voxel_fusion",
    "skeleton_model": "rosebot.vision.skeleton3d",
    "volumetric_model": "rosebot.vision.skeleton3d",
    "ModelScores": "rosebot.vision.model_metrics",
    "model_scores": "rosebot.vision.model_metrics",
    "plant_from_arrays": "rosebot.vision.model_metrics",
}

__all__ = ["CameraModel", "StereoFrame", "VisionError", "load_camera_json", "save_camera_json", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rosebot.vision' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
