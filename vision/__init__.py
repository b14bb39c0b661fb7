"""rosebot.vision: the stereo pipeline of Cuevas-Velasquez et al. (pure numpy/OpenCV/torch, no MuJoCo).

Heavy stages (torch) are imported on first use, so ``import rosebot.vision`` stays cheap.
"""

from rosebot.vision.camera import CameraModel, StereoFrame, load_camera_json, save_camera_json
from rosebot.vision.errors import RosebotError

__all__ = ["CameraModel", "StereoFrame", "RosebotError", "load_camera_json", "save_camera_json"]
