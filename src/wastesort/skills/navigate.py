"""A mobile base finding its way through a room it sees with its head camera: paths round what
it has seen (walls, obstacles) and what it must not drive over (the items it remembers), the
velocity interface driven along them, frontier viewpoints for exploring, and a guard that keeps
the whole-body controller's base off the walls.

Everything here reads the robot's own occupancy grid and its base odometry; the room's size is
calibrated geometry (its outer cells count as walls).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from wastesort.motion.base_path import BaseLimits, inflate, reachable, velocity_toward, wrap
from wastesort.sense.occupancy import OccupancyGrid

CONTROL_S = 0.05  # the base's velocity command is renewed this often
# Floor the head camera sees well, ahead of the base: a can 2.5 m off spans 6 pixels of the
# detector's 320-pixel input (4 at 3.5 m), and a room taken as seen to 3.5 m kept four items of
# ten unfound (seed 9306).
VIEW_RANGE_M = (0.6, 2.5)
HALF_FOV_RAD = np.radians(35.0)  # of the head camera, across
MIN_GAIN_CELLS = 25  # a viewpoint that would show fewer unseen cells is not worth driving to
HEADINGS = 8
GUARD_M = 0.12  # the base stops closing on a wall or obstacle this near its footprint
WALL_MARGIN_M = 0.08  # the base's centre keeps its radius and this off a wall or obstacle
ITEM_MARGIN_M = 0.10  # … and off an item it has not decided to pick


class Navigator:
    def __init__(self, station, grid: OccupancyGrid, limits: BaseLimits, r_base: float):
        self.st, self.grid, self.limits, self.r_base = station, grid, limits, r_base
        self.d = station.scene.data
        self.views: list[np.ndarray] = []  # (x, y, yaw) of every look, for the frontier
        self.path_W: list[np.ndarray] = [station.base_pose()[:2].copy()]
        self.distance_m = 0.0
        self.v_now = 0.0
        self._wall_distance: tuple[np.ndarray, np.ndarray] | None = None

    def _free_from_here(self, avoid_W) -> np.ndarray:
        """The free cells, with the cells about the base freed that are no nearer a wall or any
        item of `avoid_W` than the base is now: after a reach it may stand within a wall's or an
        item's margin (its footprint's circle is wider than the footprint), and must be able to
        drive out of it, not into it."""
        free = ~self.blocked(avoid_W)
        spec = self.grid.spec
        gx, gy = np.mgrid[0 : spec.n, 0 : spec.n]
        cells = spec.centre(gx, gy)
        p = self.st.base_pose()[:2]
        to_wall = self.wall_distance()
        ix, iy = spec.index(p)[0]
        out = (np.linalg.norm(cells - p, axis=-1) < self.r_base + ITEM_MARGIN_M) & (
            to_wall >= min(to_wall[ix, iy], self.r_base + WALL_MARGIN_M) - spec.cell)  # fmt: skip
        for q in avoid_W:
            q = np.asarray(q, float)[:2]
            out &= np.linalg.norm(cells - q, axis=-1) >= np.linalg.norm(p - q) - spec.cell
        return free | out

    def _walls(self) -> np.ndarray:
        occ = self.grid.occupied.copy()
        occ[[0, -1], :] = occ[:, [0, -1]] = True
        return occ

    def wall_distance(self) -> np.ndarray:
        """Each cell's distance (m) to the nearest wall or obstacle cell, kept until the grid's
        occupied cells change."""
        walls = self._walls()
        if self._wall_distance is None or not np.array_equal(self._wall_distance[0], walls):
            dist = ndimage.distance_transform_edt(~walls) * self.grid.spec.cell
            self._wall_distance = (walls, dist)
        return self._wall_distance[1]

    def blocked(self, avoid_W=()) -> np.ndarray:
        """Cells the base's centre must keep off: near a wall or obstacle it has seen, or near
        one of the points `avoid_W` (items it remembers but does not go to)."""
        spec = self.grid.spec
        walls = self._walls()
        out = inflate(walls, self.r_base + WALL_MARGIN_M, spec.cell)
        items = np.zeros_like(walls)
        for p in avoid_W:
            ix, iy = spec.index(np.asarray(p))[0]
            items[ix, iy] = True
        return out | inflate(items, self.r_base + ITEM_MARGIN_M, spec.cell)

    def base_guard(self, avoid_W=()):
        """A cut on a commanded base velocity (ẋ, ẏ, yaw rate): within GUARD_M of its footprint
        from a wall or obstacle it has seen, or from one of the items `avoid_W`, no motion
        toward it."""
        spec = self.grid.spec
        dist = self.wall_distance()
        gx, gy = np.gradient(dist)
        items = np.array([np.asarray(p, float)[:2] for p in avoid_W]).reshape(-1, 2)

        def guard(v):
            p = self.st.base_pose()[:2]
            ix, iy = spec.index(p)[0]
            away = []  # unit vectors pointing away from what is too near
            if dist[ix, iy] <= self.r_base + GUARD_M:
                away.append(np.array([gx[ix, iy], gy[ix, iy]]))
            for q in items:
                if np.linalg.norm(p - q) <= self.r_base + GUARD_M:
                    away.append(p - q)
            v = np.array(v, float)
            for n in away:
                n = n / max(np.linalg.norm(n), 1e-9)
                toward = -float(v[:2] @ n)
                if toward > 0:
                    v[:2] += toward * n
            return v

        return guard

    def drive_path(self, path: list[np.ndarray], yaw_goal: float | None, most_s: float = 30.0):
        """Along `path` (points in W, the first where the base stands), facing yaw_goal at its
        end; then halt."""
        st, spec = self.st, self.grid.spec
        to_wall = self.wall_distance()
        t_end = self.d.time + most_s
        for i, p in enumerate(path[1:], 1):
            last = i == len(path) - 1
            while self.d.time < t_end:
                pose = st.base_pose()
                dist = float(np.linalg.norm(p - pose[:2]))
                turn = 0.0 if yaw_goal is None else abs(wrap(yaw_goal - pose[2]))
                if (not last and dist < 0.15) or (last and dist < 0.03 and turn < 0.05):
                    break
                # Nearer a wall than its circle's radius and margin (a reach can leave it so),
                # a turn would sweep the chassis's corners into it: it drives out as it stands
                # (the chassis pushed a wall for 30 s, turning to go, seed 9300).
                ix, iy = spec.index(pose[:2])[0]
                tight = to_wall[ix, iy] < self.r_base + WALL_MARGIN_M
                v = velocity_toward(pose, p, yaw_goal if last else None, self.limits, self.v_now,
                                    CONTROL_S, turn=not tight)  # fmt: skip
                self.v_now = float(np.hypot(*v[:2]))
                st.set_base_velocity(v)
                st.run(CONTROL_S)
                now = st.base_pose()[:2]
                self.distance_m += float(np.linalg.norm(now - self.path_W[-1]))
                self.path_W.append(now.copy())
        st.set_base_velocity((0.0, 0.0, 0.0))
        self.v_now = 0.0
        st.run(0.3)  # halt

    def turn_to(self, yaw: float) -> None:
        here = self.st.base_pose()[:2]
        self.drive_path([here, here], yaw, most_s=8.0)

    def go_to(self, p_goal: np.ndarray, yaw: float, avoid_W=()) -> bool:
        """By the shortest free way to p_goal, facing yaw there; False if there is none."""
        spec = self.grid.spec
        r = reachable(spec, self._free_from_here(avoid_W), self.st.base_pose()[:2])
        path = r.path_to(*spec.index(np.asarray(p_goal))[0])
        if path is None:
            return False
        path = [self.st.base_pose()[:2], *path[1:-1], np.asarray(p_goal, float)[:2]]
        self.drive_path(path, yaw)
        return True

    def next_view(self, avoid_W, rng: np.random.Generator):
        """(point, heading) of the reachable seen cell and heading that would show the most
        unseen floor per metre of the way there (a frontier), never one it has looked from
        already; None when none would show MIN_GAIN_CELLS."""
        spec = self.grid.spec
        r = reachable(spec, self._free_from_here(avoid_W), self.st.base_pose()[:2])
        ix, iy = np.nonzero(np.isfinite(r.dist_m) & self.grid.seen)
        if not len(ix):
            return None
        pick = rng.permutation(len(ix))[:300]
        ix, iy = ix[pick], iy[pick]
        gx, gy = np.mgrid[0 : spec.n, 0 : spec.n]
        cells = spec.centre(gx.ravel(), gy.ravel())
        unseen = ~self.grid.seen.ravel()
        best, best_score = None, 0.0
        for c, dist in zip(spec.centre(ix, iy), r.dist_m[ix, iy]):
            rel = cells - c
            reach = np.hypot(rel[:, 0], rel[:, 1])
            ring = (reach > VIEW_RANGE_M[0]) & (reach < VIEW_RANGE_M[1]) & unseen
            if ring.sum() < MIN_GAIN_CELLS:
                continue
            ang = np.arctan2(rel[ring, 1], rel[ring, 0])
            for h in np.linspace(-np.pi, np.pi, HEADINGS, endpoint=False):
                if any(np.linalg.norm(c - v[:2]) < 0.7 and abs(wrap(h - v[2])) < np.pi / 4
                       for v in self.views):  # fmt: skip
                    continue  # looked from about here this way already: what it missed is hidden
                gain = int((np.abs((ang - h + np.pi) % (2 * np.pi) - np.pi) < HALF_FOV_RAD).sum())
                score = gain / (1.0 + dist)
                if gain >= MIN_GAIN_CELLS and score > best_score:
                    best, best_score = (c, float(h)), score
        return best
