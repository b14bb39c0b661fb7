"""A video of a run: a step hook that renders the scene every 1/fps s of simulated time into an mp4.

Panels side by side: an outside view (a free camera looking at the bush and the arm) and, with
``wrist=True``, the left wrist camera's image. Frames follow the scene's simulated time (``data.time``),
so a video of several executed plans is continuous; after a recompile (a cut, a base move) the renderers
are rebuilt on the new model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rosebot.sim.world.scene import ARM_PREFIX, Scene

__all__ = ["VideoRecorder"]


class VideoRecorder:
    """A step hook writing outside (and wrist) views of ``scene`` every 1/fps s of sim time to ``path`` (mp4)."""

    def __init__(self, path: Path, scene: Scene, width: int, height: int, fps: float, lookat=(0.4, 0.0, 0.4),
                 distance: float = 1.4, azimuth: float = 100.0, elevation: float = -12.0,
                 wrist: bool = False, shadows: bool = True) -> None:
        import imageio.v2 as imageio

        from rosebot.sim.render.renderer import Renderer

        self._Renderer = Renderer
        self.scene = scene
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.wrist = bool(wrist)
        self.view = dict(lookat=tuple(float(x) for x in lookat), distance=distance, azimuth=azimuth,
                         elevation=elevation)
        self._writer = imageio.get_writer(str(path), fps=self.fps, codec="libx264", quality=7,
                                          macro_block_size=8, ffmpeg_log_level="error")
        self._renderer = Renderer(scene, width=self.width, height=self.height, shadows=shadows)
        self._version = scene.version
        self.shadows = bool(shadows)
        self._t_last = -np.inf
        self.frames = 0

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, append a frame when 1/fps s of simulated time has passed."""
        t_sim = float(self.scene.data.time)
        if t_sim - self._t_last < 1.0 / self.fps - 1e-9:
            return
        self._t_last = t_sim
        self.frame()

    def frame(self) -> np.ndarray:
        """Return the frame appended now: the outside view, then the wrist view beside it (RGB uint8)."""
        if self.scene.version != self._version:
            self._renderer.close()
            self._renderer = self._Renderer(self.scene, width=self.width, height=self.height, shadows=self.shadows)
            self._version = self.scene.version
        panels = [self._renderer.view(**self.view)]
        if self.wrist:
            panels.append(self._renderer.rgb(ARM_PREFIX + "left_camera"))
        img = np.concatenate(panels, axis=1)
        self._writer.append_data(img)
        self.frames += 1
        return img

    def close(self) -> None:
        """Return None; finish the mp4 and free the renderer."""
        self._writer.close()
        self._renderer.close()
