"""Paths for a holonomic base over an occupancy grid, and the velocity law that follows them.

The base is treated as a disc of its footprint's circumradius (it turns in place as it goes),
so a path keeps its centre off every cell within that radius of a blocked one (`inflate`). The
path is the shortest 8-connected one (Dijkstra, scipy's csgraph), pruned to the cells where it
must turn (line of sight over the inflated grid).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from wastesort.sense.occupancy import GridSpec


def inflate(blocked: np.ndarray, radius_m: float, cell: float) -> np.ndarray:
    """Cells within `radius_m` of a blocked one."""
    r = int(np.ceil(radius_m / cell))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = (xx**2 + yy**2) * cell**2 <= radius_m**2
    return ndimage.binary_dilation(blocked, structure=disc)


def _graph(free: np.ndarray):
    """The 8-connected grid graph over the free cells, edge weights in cells."""
    n = free.shape[0]
    idx = np.arange(n * n).reshape(n, n)
    rows, cols, w = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        xs = slice(max(0, -dx), n - max(0, dx))
        ys = slice(max(0, -dy), n - max(0, dy))
        src = idx[xs, ys]
        dst = src + dx * n + dy
        ok = free[xs, ys] & free.ravel()[dst]
        rows.append(src[ok])
        cols.append(dst[ok])
        w.append(np.full(int(ok.sum()), np.hypot(dx, dy)))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    return coo_matrix((np.r_[w, w], (np.r_[r, c], np.r_[c, r])), shape=(n * n, n * n)).tocsr()


@dataclass(frozen=True)
class Reachable:
    """Path lengths (m) from one cell to every free cell (inf where none), and the tree."""

    spec: GridSpec
    free: np.ndarray
    start: int
    dist_m: np.ndarray  # (n, n)
    pred: np.ndarray  # (n·n,)

    def path_to(self, ix: int, iy: int) -> list[np.ndarray] | None:
        """The pruned path (cell centres in W) to cell (ix, iy), None if it cannot be reached."""
        n = self.spec.n
        k = ix * n + iy
        if not np.isfinite(self.dist_m[ix, iy]):
            return None
        cells = [k]
        while cells[-1] != self.start:
            cells.append(int(self.pred[cells[-1]]))
        cells.reverse()
        ij = np.array([divmod(c, n) for c in cells])
        return [self.spec.centre(*ij[i]) for i in _prune(ij, self.free)]


def reachable(spec: GridSpec, free: np.ndarray, p_W_start) -> Reachable:
    """Shortest paths over the `free` cells from the cell of p_W_start (taken as free)."""
    free = free.copy()
    sx, sy = spec.index(np.asarray(p_W_start))[0]
    free[sx, sy] = True
    start = int(sx * spec.n + sy)
    dist, pred = dijkstra(_graph(free), indices=start, return_predecessors=True)
    return Reachable(spec, free, start, dist.reshape(spec.n, spec.n) * spec.cell, pred)


def _clear(a: np.ndarray, b: np.ndarray, free: np.ndarray) -> bool:
    steps = int(np.abs(b - a).max() * 2) + 1
    t = np.linspace(0.0, 1.0, steps + 1)[:, None]
    ij = np.rint(a + t * (b - a)).astype(int)
    return bool(free[ij[:, 0], ij[:, 1]].all())


def _prune(ij: np.ndarray, free: np.ndarray) -> list[int]:
    """Indices of the cells of a path to keep: each next one the farthest in line of sight."""
    keep, i = [0], 0
    while i < len(ij) - 1:
        j = len(ij) - 1
        while j > i + 1 and not _clear(ij[i], ij[j], free):
            j -= 1
        keep.append(j)
        i = j
    return keep


@dataclass(frozen=True)
class BaseLimits:
    speed: float = 1.0  # m/s
    turn_rate: float = 1.0  # rad/s
    accel: float = 1.0  # m/s², the ramp at the start and the stop


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def velocity_toward(pose: np.ndarray, p_goal: np.ndarray, yaw_goal: float | None,
                    limits: BaseLimits, v_now: float, dt: float,
                    turn: bool = True) -> np.ndarray:  # fmt: skip
    """(ẋ, ẏ, yaw rate) in W taking the base from `pose` (x, y, yaw) to p_goal: straight at it at
    the speed that can still stop there (and ramped up from v_now), turning to face the way it
    goes (or to yaw_goal in the last half metre, if given). Farther out it drives only while
    facing within 45° of its heading, so the head camera looks where the base goes. With
    `turn` False it keeps its heading and goes any way (the base is holonomic)."""
    e = np.asarray(p_goal, float) - pose[:2]
    dist = float(np.linalg.norm(e))
    heading = float(np.arctan2(e[1], e[0])) if dist > 1e-6 else pose[2]
    face = yaw_goal if (yaw_goal is not None and dist < 0.5) else heading
    w = float(np.clip(2.5 * wrap(face - pose[2]), -limits.turn_rate, limits.turn_rate))
    v = min(limits.speed, np.sqrt(2 * limits.accel * dist), v_now + limits.accel * dt, 2.0 * dist)
    if not turn:
        w = 0.0
    elif abs(wrap(heading - pose[2])) > np.pi / 4 and dist > 0.5:
        v = 0.0  # the last half metre it may go any way: sideways or back onto its goal
    u = e / dist if dist > 1e-6 else np.zeros(2)
    return np.array([v * u[0], v * u[1], w])
