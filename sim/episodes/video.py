"""An outside-camera video of a run: a step hook that renders the scene every 1/fps s of simulated time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rosebot.sim.robot.severing import PlantCutter
from rosebot.sim.world.scene import Scene

__all__ = ["VideoRecorder"]


class VideoRecorder:
    """A step hook that renders the scene from an outside camera every 1/fps s into an mp4 (imageio-ffmpeg)."""

    def __init__(self, path: Path, scene: Scene, cutter: PlantCutter, width: int, height: int, fps: float,
                 lookat=(0.4, 0.0, 0.4), distance: float = 1.4, azimuth: float = 100.0,
                 elevation: float = -12.0) -> None:
        import imageio.v2 as imageio

        from rosebot.sim.render.renderer import Renderer

        self._Renderer = Renderer
        self.scene, self.cutter = scene, cutter
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.view = dict(lookat=lookat, distance=distance, azimuth=azimuth, elevation=elevation)
        self._writer = imageio.get_writer(str(path), fps=self.fps, codec="libx264", quality=7,
                                          macro_block_size=8, ffmpeg_log_level="error")
        self._renderer = Renderer(scene, width=self.width, height=self.height)
        self._version = cutter.version
        self._t_last = -np.inf
        self._t_offset = 0.0
        self.frames = 0

    def set_time_offset(self, t_offset: float) -> None:
        """Return None; plan times of the next execution start at run time ``t_offset`` (s)."""
        self._t_offset = float(t_offset)

    def __call__(self, scene: Scene, t: float) -> None:
        """Return None; as a step hook, append a frame when 1/fps s of simulated time has passed."""
        t_run = self._t_offset + t
        if t_run - self._t_last < 1.0 / self.fps - 1e-9:
            return
        self._t_last = t_run
        if self.cutter.version != self._version:
            self._renderer.close()
            self._renderer = self._Renderer(self.scene, width=self.width, height=self.height)
            self._version = self.cutter.version
        self._writer.append_data(self._renderer.view(**self.view))
        self.frames += 1

    def close(self) -> None:
        """Return None; finish the mp4 and free the renderer."""
        self._writer.close()
        self._renderer.close()
