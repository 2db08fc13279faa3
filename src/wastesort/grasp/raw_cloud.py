"""Grasps on a raw point cloud from a real depth camera, in the cloud's own frame.

Real clouds come without masks: down-sample, find the dominant support by RANSAC (its normal
turned to the sensor at the frame's origin), keep what stands on it, remove outliers and split it
into groups by 1-cm connectivity. Each group then finds its own support (`stacked`): where it has
a level face with something standing on it apart (a box on a box, items on a raised board, a
tray or a box lid, a table seen on the floor), what stands there is an object of its own on that
face. Then plan on each object with the approach toward the support beneath it. Sensor noise is
what the tolerances here are sized for (a few mm at 1 m for a RealSense D435).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from wastesort.sense.cloud import (
    Plane,
    normals,
    plane_from_points,
    ransac_plane,
    remove_outliers,
    voxel_down,
)

from .candidate import Grasp, GraspConstraints
from .gpd import rescored
from .hand import HandGeometry
from .planners import plan as plan_grasps


@dataclass
class CloudGrasps:
    points: int  # valid points read
    support: Plane | None  # the dominant support (floor or table)
    objects: list[np.ndarray] = field(default_factory=list)
    supports: list[Plane] = field(default_factory=list)  # what each object stands on
    grasps: list[tuple[int, Grasp]] = field(default_factory=list)  # (object index, grasp)
    reason: str | None = None  # why there are none


def split_groups(p: np.ndarray, link_m: float = 0.01, min_points: int = 30) -> list[np.ndarray]:
    """Indices of the connected groups of points (neighbours within `link_m`), largest first."""
    if len(p) == 0:
        return []
    pairs = cKDTree(p).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p),) * 2)
    _, labels = connected_components(graph, directed=False)
    groups = [np.nonzero(labels == k)[0] for k in np.unique(labels)]
    return sorted((g for g in groups if len(g) >= min_points), key=len, reverse=True)


@dataclass(frozen=True)
class OnSupport:
    points: np.ndarray
    support: Plane


LEVEL_DEG = 15.0  # a point whose normal is this close to the support's is on a level face
LEVEL_BIN_M = 0.005  # level faces are told apart by height in bins of this


@dataclass(frozen=True)
class LevelFace:
    """A level face of a group: its plane (normal up, as the support's) and, seen from above,
    its convex outline (a triangulation in the plane's own coordinates), if it has an area."""

    plane: Plane
    outline: Delaunay | None

    @staticmethod
    def of(points: np.ndarray, plane: Plane) -> LevelFace:
        uv = points @ plane.basis()[:, :2]
        try:
            return LevelFace(plane, Delaunay(uv[ConvexHull(uv).vertices]))
        except (QhullError, ValueError):
            return LevelFace(plane, None)

    def share_over(self, p: np.ndarray) -> float:
        """The share of the points `p` that lie over the face, inside its outline."""
        if self.outline is None:
            return 0.0
        return float((self.outline.find_simplex(p @ self.plane.basis()[:, :2]) >= 0).mean())

    def stands_on(self, p: np.ndarray, tol: float) -> bool:
        """Whether a group of points stands on this face: its foot on it (or up to a resting
        gap above, for a foot out of sight) and most of it over it."""
        low = float(self.plane.height(p).min())
        return -tol < low < RESTING_GAP_M and self.share_over(p) > 0.5


def _is_level(n: np.ndarray, up: np.ndarray) -> np.ndarray:
    return np.abs(n @ up) > np.cos(np.radians(LEVEL_DEG))


def level_faces(
    obj: np.ndarray, n: np.ndarray, support: Plane, tol: float, min_points: int = 60
) -> list[LevelFace]:
    """The level faces within a group standing on `support`, largest first: planes fitted to
    the points whose normals face along the support's and whose heights gather in one bin."""
    h = support.height(obj)
    level = _is_level(n, support.n)
    if level.sum() < min_points:
        return []
    bins = np.floor(h[level] / LEVEL_BIN_M).astype(int)
    counts = np.bincount(bins - bins.min())
    faces: list[LevelFace] = []
    for b in np.argsort(-counts):
        # A face's points straddle two bins at most: take the bin and its neighbours.
        lo = (b + bins.min() - 1) * LEVEL_BIN_M
        on = level & (h >= lo) & (h < lo + 3 * LEVEL_BIN_M)
        if counts[b] < min_points or on.sum() < min_points:
            break
        plane = plane_from_points(obj[on]).facing(obj[on].mean(0) + support.n)
        if plane.n @ support.n < np.cos(np.radians(LEVEL_DEG)):
            continue
        if any(abs(float(f.plane.height(obj[on]).mean())) < 2.5 * tol for f in faces):
            continue
        on = _is_level(n, plane.n) & (np.abs(plane.height(obj)) < 2.5 * tol)
        faces.append(LevelFace.of(obj[on], plane))
    return faces


def stacked(
    obj: np.ndarray,
    n: np.ndarray,
    support: Plane,
    tol: float,
    min_height: float,
    depth: int = 0,
) -> list[OnSupport]:
    """The group `obj` (its normals `n`) on `support`, split into the objects standing on one
    another. For each level face with points above it, the band of the face's height is cut out
    and the rest regrouped: a group wholly above the band stands on the face apart from its
    owner if it also stands over the face, most of its points inside the face's outline seen
    from above. The walls of a cup stand on its inner bottom too, but around its outline."""
    h = support.height(obj)
    for face in level_faces(obj, n, support, tol) if depth < 4 else []:
        fh = face.plane.height(obj)
        if face.outline is None or not (fh > min_height).any():
            continue  # the group's top, or a face nothing stands on
        above = np.nonzero(fh >= 2.5 * tol)[0]
        on_face = [
            above[g] for g in split_groups(obj[above]) if face.stands_on(obj[above[g]], 3 * tol)
        ]
        if not on_face:
            continue
        band = (np.abs(fh) < 2.5 * tol) & ~_is_level(n, face.plane.n) & (fh > tol)
        on_face = _with_their_band(obj, on_face, np.nonzero(band)[0])
        upper = np.concatenate(on_face)
        lower = np.setdiff1d(np.arange(len(obj)), upper)
        out = [r for g in on_face for r in stacked(obj[g], n[g], face.plane, tol, min_height,
                                                   depth + 1)]  # fmt: skip
        if len(lower) and h[lower].max() >= min_height:
            out += stacked(obj[lower], n[lower], support, tol, min_height, depth + 1)
        return out
    return [OnSupport(obj, support)]


def _with_their_band(obj: np.ndarray, groups: list[np.ndarray], band: np.ndarray):
    """Each group with the points of the cut band just above the face that lie next to it: the
    foot of what stands on the face, cut off with the band."""
    if not len(band):
        return groups
    owner = np.concatenate([np.full(len(g), k) for k, g in enumerate(groups)])
    d, i = cKDTree(obj[np.concatenate(groups)]).query(obj[band], distance_upper_bound=0.01)
    near = np.isfinite(d)
    return [np.r_[g, band[near][owner[i[near]] == k]] for k, g in enumerate(groups)]


RESTING_GAP_M = 0.05  # a group's lowest point this far above a face still stands on it


def is_sheet(obj: np.ndarray, thin_m: float = 0.006, wide_m: float = 0.15) -> bool:
    """A wall of some larger structure (a pedestal's or bin's side) rather than an object."""
    c = obj - obj.mean(0)
    spread = np.sqrt(np.linalg.eigvalsh(c.T @ c / len(c)))
    return bool(spread[0] < thin_m / 2 and np.ptp(obj, axis=0).max() > wide_m)


class RaysFromSensor:
    """The cloud's points by their direction from the sensor at the origin: what hides what."""

    def __init__(self, p: np.ndarray):
        self.p, self.range = p, np.linalg.norm(p, axis=1)
        self.tree = cKDTree(p / self.range[:, None])

    def foot_hidden(self, group: np.ndarray, floor: Plane, ray_rad: float = 0.01) -> bool:
        """Whether the lowest centimetre of `group` (indices) mostly has other points in front
        of it on the sensor's rays: an object standing behind another one, its foot out of
        sight, rather than a thing held in the air."""
        h = floor.height(self.p[group])
        foot = group[h < h.min() + 0.01]
        mine = np.zeros(len(self.p), bool)
        mine[group] = True
        hidden = [
            any(not mine[j] and self.range[j] < self.range[i] - 0.01 for j in near)
            for i, near in zip(foot, self.tree.query_ball_point(self.tree.data[foot], ray_rad))
        ]
        return bool(np.mean(hidden) > 0.5)


def plan_on_cloud(
    points: np.ndarray,
    hand: HandGeometry,
    method: str = "center",
    seed: int = 0,
    voxel_m: float = 0.003,
    plane_tol_m: float = 0.006,
    max_object_m: float = 0.4,
    min_height_m: float = 0.015,
) -> CloudGrasps:
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.isfinite(p).all(1)]
    if len(p) < 100:
        return CloudGrasps(len(p), None, reason=f"too few valid points ({len(p)})")
    rng = np.random.default_rng(seed)
    q = voxel_down(p, voxel_m)
    # The sensor sits at the cloud frame's origin: supports face it.
    floor = ransac_plane(q, plane_tol_m, rng)[0].facing(np.zeros(3))
    rest = remove_outliers(q[floor.height(q) > 2.5 * plane_tol_m])
    n = normals(rest, np.zeros(3))
    groups = split_groups(rest)
    faces = [level_faces(rest[g], n[g], floor, plane_tol_m) for g in groups]
    seen_from = RaysFromSensor(rest)
    found: list[OnSupport] = []
    for k, g in enumerate(groups):
        support = floor
        if floor.height(rest[g]).min() > RESTING_GAP_M:
            # Not on the floor: on another group's level face (a box, a board, a tray), or
            # behind something that hides its foot, or held in the air (the robot).
            beneath = [
                f.plane for j, fs in enumerate(faces) if j != k for f in fs
                if f.stands_on(rest[g], plane_tol_m)
            ]  # fmt: skip
            if beneath:
                support = min(beneath, key=lambda pl: float(pl.height(rest[g]).min()))  # nearest
            elif not seen_from.foot_hidden(g, floor):
                continue
        for o in stacked(rest[g], n[g], support, plane_tol_m, min_height_m):
            if np.ptp(o.points, axis=0).max() > max_object_m or is_sheet(o.points):
                continue
            if o.support.height(o.points).max() >= min_height_m:  # lower: the support's scatter
                found.append(o)
    objects = [o.points for o in found]
    result = CloudGrasps(len(p), floor, objects, [o.support for o in found])
    if not objects:
        result.reason = "nothing stands on the support plane"
        return result
    reasons = []
    for k, o in enumerate(found):
        # The hand keeps clear of everything else the sensor sees above the floor: the other
        # objects, what each stands on, the clutter around the view's edges.
        others = rest[cKDTree(o.points).query(rest, distance_upper_bound=1e-9)[0] > 0]
        constraints = GraspConstraints(
            approach_W=tuple(-o.support.n),
            support=o.support,
            viewpoint_W=np.zeros(3),
            obstacles_W=others,
        )
        plan = plan_grasps(method, o.points, hand, constraints, rng=rng)
        grasps = (
            plan.grasps if method == "gpd" else rescored(plan.grasps, o.points, hand, constraints)
        )
        result.grasps += [(k, g) for g in grasps]
        if plan.reason:
            reasons.append(plan.reason)
    result.grasps.sort(key=lambda kg: -kg[1].score)
    if not result.grasps:
        result.reason = "; ".join(sorted(set(reasons)))
    return result
