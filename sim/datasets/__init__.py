"""The synthetic stereo dataset (the paper's S-ROSeS stand-in): configuration, rig, ground truth, samples,
``make`` (resumable, parallel, repairing), ``check`` (sha256 of every file, every manifest entry) and
``show``. The on-disk layout is defined once, in :mod:`rosebot.vision.dataset_io`.
"""

from rosebot.sim.datasets.check import Inspection, check_dataset, inspect_dataset
from rosebot.sim.datasets.config import DATASET_ENVIRONMENTS, FORMAT, N_FOLDS, DatasetConfig, plant_setup
from rosebot.sim.datasets.ground_truth import skeleton_in_camera, visible_skeleton
from rosebot.sim.datasets.make import make_dataset
from rosebot.sim.datasets.rig import DatasetRig, ViewPose, dataset_rig, look_at, sample_view
from rosebot.sim.datasets.samples import render_sample, write_sample
from rosebot.sim.datasets.show import contact_sheet, environment_preview

__all__ = [
    "DATASET_ENVIRONMENTS", "FORMAT", "N_FOLDS", "DatasetConfig", "DatasetRig", "Inspection", "ViewPose",
    "check_dataset", "contact_sheet", "dataset_rig", "environment_preview", "inspect_dataset", "look_at",
    "make_dataset", "plant_setup", "render_sample",
    "sample_view", "skeleton_in_camera", "visible_skeleton", "write_sample",
]
