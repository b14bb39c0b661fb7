"""The cutter's numbers and the MJCF's custom numerics, read from the XML without building a robot model.

The arm MJCF (``assets/robot/ur5e_cutter.xml``) keeps in ``<custom><numeric name="rosebot/...">`` what
MuJoCo's schema has no place for: the jaw opening at the jaw centre, the moving jaw's open and closed
angles, the control rate and the joint velocity/acceleration/jerk limits. Reading them needs no
Pinocchio, so the simulator and the accuracy definition can read the jaw opening on their own.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rosebot.control.errors import ControlError
from rosebot.control.frames import arm_mjcf_path

__all__ = ["CutterGeometry", "load_cutter_geometry", "read_custom_numerics"]

_NUMERIC_PREFIX = "rosebot/"


@dataclass(frozen=True)
class CutterGeometry:
    """The bypass pruner's numbers: jaw opening at the jaw centre (m), moving jaw open/closed angles (rad)."""

    jaw_opening_m: float
    jaw_open_rad: float
    jaw_closed_rad: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.jaw_opening_m) and self.jaw_opening_m > 0):
            raise ControlError(f"CutterGeometry.jaw_opening_m must be positive (m), got {self.jaw_opening_m}")
        if not self.jaw_closed_rad > self.jaw_open_rad:
            raise ControlError(
                f"CutterGeometry.jaw_closed_rad must exceed jaw_open_rad, got {self.jaw_closed_rad} "
                f"<= {self.jaw_open_rad}"
            )


def read_custom_numerics(path: str | Path | None = None) -> dict[str, np.ndarray]:
    """Return the MJCF's ``<custom><numeric name="rosebot/...">`` values by name (prefix removed)."""
    path = Path(path) if path is not None else arm_mjcf_path()
    if not path.exists():
        raise ControlError(f"path must name an existing MJCF file, got {str(path)!r}")
    root = ET.parse(path).getroot()
    out: dict[str, np.ndarray] = {}
    for el in root.iter("numeric"):
        name = el.get("name", "")
        if name.startswith(_NUMERIC_PREFIX):
            out[name[len(_NUMERIC_PREFIX):]] = np.array([float(x) for x in el.get("data", "").split()])
    return out


def _numeric(values: dict[str, np.ndarray], name: str, size: int) -> np.ndarray:
    if name not in values:
        raise ControlError(f"the MJCF has no <numeric name='rosebot/{name}'>; it has {sorted(values)}")
    v = values[name]
    if v.shape != (size,):
        raise ControlError(f"numeric rosebot/{name} must hold {size} values, got {v.shape[0]}")
    return v


def load_cutter_geometry(path: str | Path | None = None) -> CutterGeometry:
    """Return the CutterGeometry (m, rad) read from the MJCF's custom numerics."""
    values = read_custom_numerics(path)
    opening = _numeric(values, "jaw_opening", 1)
    open_closed = _numeric(values, "jaw_open_closed", 2)
    return CutterGeometry(float(opening[0]), float(open_closed[0]), float(open_closed[1]))
