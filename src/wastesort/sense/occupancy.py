"""A top-down occupancy grid of a room built from depth frames: which floor cells a camera has
seen, and which hold something tall enough to stop the base (a wall, an obstacle).

Each depth pixel back-projects to a point in W. A point near the floor marks its cell seen; a
point between `min_obstacle_z` and `max_z` marks its cell seen and occupied. Garbage lies lower
than `min_obstacle_z`: the run keeps what it detects apart, so that the base steers round it too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import RGBDFrame
from .cloud import back_project


@dataclass(frozen=True)
class GridSpec:
    """A square grid centred on W's origin: `size` metres a side, `cell` metres a cell."""

    size: float
    cell: float = 0.1

    @property
    def n(self) -> int:
        return int(round(self.size / self.cell))

    def index(self, p_W: np.ndarray) -> np.ndarray:
        """(N, 2) integer cells (ix, iy) of points (N, ≥2), clipped to the grid."""
        p = np.atleast_2d(p_W)[:, :2]
        return np.clip(np.floor((p + self.size / 2) / self.cell).astype(int), 0, self.n - 1)

    def centre(self, ix, iy) -> np.ndarray:
        """(N, 2) centres in W of cells (ix, iy)."""
        return (np.stack([ix, iy], -1) + 0.5) * self.cell - self.size / 2


class OccupancyGrid:
    """What the robot knows of the floor, from its own depth frames."""

    def __init__(self, spec: GridSpec, min_obstacle_z: float = 0.15, max_z: float = 1.5,
                 max_range_m: float = 3.5, stride: int = 4):  # fmt: skip
        self.spec = spec
        self.seen = np.zeros((spec.n, spec.n), bool)
        self.occupied = np.zeros((spec.n, spec.n), bool)
        self.min_obstacle_z, self.max_z = min_obstacle_z, max_z
        self.max_range_m, self.stride = max_range_m, stride

    def add(self, frame: RGBDFrame, own_xy=None, own_radius_m: float = 0.0) -> int:
        """Take in one depth frame (every `stride`-th pixel); returns the cells newly seen. Points
        within `own_radius_m` of `own_xy` are the robot's own body, and mark nothing."""
        mask = np.zeros(frame.depth.shape, bool)
        mask[:: self.stride, :: self.stride] = frame.depth[:: self.stride, :: self.stride] < (
            self.max_range_m)  # fmt: skip
        p = back_project(frame.depth, mask, frame.K, frame.X_WC)
        p = p[p[:, 2] < self.max_z]
        if own_xy is not None:
            p = p[np.linalg.norm(p[:, :2] - np.asarray(own_xy)[:2], axis=1) > own_radius_m]
        if not len(p):
            return 0
        ix, iy = self.spec.index(p).T
        before = int(self.seen.sum())
        self.seen[ix, iy] = True
        tall = p[:, 2] > self.min_obstacle_z
        self.occupied[ix[tall], iy[tall]] = True
        return int(self.seen.sum()) - before

    def coverage(self, free: np.ndarray) -> float:
        """The share of the cells `free` (the floor truly free, for the books) seen."""
        n = int(free.sum())
        return float((self.seen & free).sum() / n) if n else 1.0
