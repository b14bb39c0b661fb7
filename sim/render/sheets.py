"""Picture sheets for reports: label images in distinct colours and captioned tiles laid out in a grid."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

__all__ = ["label_colours", "tile_sheet"]


def label_colours(ids: np.ndarray) -> np.ndarray:
    """Return an RGB uint8 image giving each integer label of ``ids`` a fixed colour (label 0 black)."""
    rng = np.random.default_rng(0)
    lut = rng.integers(60, 256, size=(int(ids.max()) + 1, 3)).astype(np.uint8)
    lut[0] = 0
    return lut[ids]


def tile_sheet(tiles: Sequence[tuple[np.ndarray, str]], tile_width: int, tile_height: int,
               columns: int = 3) -> np.ndarray:
    """Return an RGB sheet of ``(image, caption)`` tiles resized to ``tile_width`` x ``tile_height`` px, in rows."""
    out = []
    for img, name in tiles:
        t = cv2.resize(img, (tile_width, tile_height), interpolation=cv2.INTER_AREA)
        cv2.putText(t, name, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        out.append(t)
    while len(out) % columns:
        out.append(np.zeros_like(out[0]))
    return np.vstack([np.hstack(out[i:i + columns]) for i in range(0, len(out), columns)])
