"""Video of a station: frames of one or more cameras side by side, taken at a fixed rate of
simulated time, written as MP4 (`imageio[ffmpeg]`)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from wastesort.atomic import replacing


class Video:
    def __init__(self, cameras=("overhead", "side"), fps: float = 15.0, size=(320, 240)):
        self.cameras, self.fps, self.size = cameras, fps, size
        self.frames: list[np.ndarray] = []
        self._renderers: list[mujoco.Renderer] = []
        self._next_t = 0.0

    def step(self, station) -> None:
        """Call after every physics step: renders when a frame is due."""
        sc = station.scene
        if sc.data.time < self._next_t:
            return
        self._next_t += 1.0 / self.fps
        if not self._renderers:
            w, h = self.size
            self._renderers = [mujoco.Renderer(sc.model, height=h, width=w) for _ in self.cameras]
        views = []
        for r, cam in zip(self._renderers, self.cameras):
            r.update_scene(sc.data, cam)
            views.append(r.render().copy())
        self.frames.append(np.concatenate(views, axis=1))

    def write(self, path: Path) -> Path:
        import imageio.v3 as iio

        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path) as tmp:
            iio.imwrite(tmp, np.stack(self.frames), fps=self.fps, codec="libx264",
                        macro_block_size=1)  # fmt: skip
        return path

    def close(self) -> None:
        for r in self._renderers:
            r.close()
        self._renderers = []
