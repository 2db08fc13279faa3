"""Grasps on a raw point cloud from a real depth camera, in the cloud's own frame.

Real clouds come without masks: down-sample, find the support by RANSAC (its normal turned to
the sensor at the frame's origin) and any further supports parallel to it (a table on a floor,
pedestal tops), keep what stands on them, remove outliers, split it into objects by 1-cm
connectivity, then plan on each object with the approach toward the support beneath it.
Sensor noise is what the tolerances here are sized for (a few mm at 1 m for a RealSense D435).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from wastesort.sense.cloud import Plane, ransac_plane, remove_outliers, voxel_down

from .candidate import Grasp, GraspConstraints
from .hand import HandGeometry
from .planners import plan as plan_grasps


@dataclass
class CloudGrasps:
    points: int  # valid points read
    support: Plane | None  # the dominant support (floor or table)
    objects: list[np.ndarray] = field(default_factory=list)
    grasps: list[tuple[int, Grasp]] = field(default_factory=list)  # (object index, grasp)
    reason: str | None = None  # why there are none


def split_objects(p: np.ndarray, link_m: float = 0.01, min_points: int = 30) -> list[np.ndarray]:
    """Connected groups of points (neighbours within `link_m`), largest first."""
    if len(p) == 0:
        return []
    pairs = cKDTree(p).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p),) * 2)
    _, labels = connected_components(graph, directed=False)
    groups = [p[labels == k] for k in np.unique(labels)]
    return sorted((g for g in groups if len(g) >= min_points), key=len, reverse=True)


def support_planes(
    q: np.ndarray, tol: float, rng: np.random.Generator, most: int = 3, min_share: float = 0.03
) -> tuple[list[Plane], np.ndarray]:
    """The dominant plane and up to `most` − 1 more parallel to it (within 10°) and apart from
    it, each holding at least `min_share` of the points; returns them and the points on none.

    A plane takes every point within 2.5 `tol` of it: depth noise grows with range, and the
    far floor's scatter would otherwise come back as more "planes" and as flat "objects".
    """
    planes: list[Plane] = []
    rest = q
    for _ in range(2 * most):
        if len(planes) == most or len(rest) < 100:
            break
        plane, inliers = ransac_plane(rest, tol, rng)
        plane = plane.facing(np.zeros(3))
        band = np.abs(plane.height(rest)) < 2.5 * tol
        if planes:
            parallel = plane.n @ planes[0].n > np.cos(np.radians(10))
            apart = all(abs(plane.d - pl.d) > 2.5 * tol for pl in planes)
            if not parallel or inliers.sum() < min_share * len(q):
                break
            if not apart:
                rest = rest[~band]  # more of a plane already found
                continue
        planes.append(plane)
        rest = rest[~band]
    return planes, rest


def support_under(
    obj: np.ndarray, planes: list[Plane], tol: float, resting_gap: float = 0.05
) -> Plane | None:
    """The plane the object stands on: the nearest one below its lowest point, if that point is
    within `resting_gap` of it (a thing hanging in the air, such as the robot, stands on none)."""
    gaps = [(float(pl.height(obj).min()), pl) for pl in planes]
    gaps = [(g, pl) for g, pl in gaps if -tol < g < resting_gap]
    return min(gaps, key=lambda gp: gp[0])[1] if gaps else None


def is_sheet(obj: np.ndarray, thin_m: float = 0.006, wide_m: float = 0.15) -> bool:
    """A wall of some larger structure (a pedestal's or bin's side) rather than an object."""
    c = obj - obj.mean(0)
    spread = np.sqrt(np.linalg.eigvalsh(c.T @ c / len(c)))
    return bool(spread[0] < thin_m / 2 and np.ptp(obj, axis=0).max() > wide_m)


def plan_on_cloud(
    points: np.ndarray,
    hand: HandGeometry,
    method: str = "center",
    seed: int = 0,
    voxel_m: float = 0.003,
    plane_tol_m: float = 0.006,
    max_object_m: float = 0.3,
    min_height_m: float = 0.015,
) -> CloudGrasps:
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.isfinite(p).all(1)]
    if len(p) < 100:
        return CloudGrasps(len(p), None, reason=f"too few valid points ({len(p)})")
    rng = np.random.default_rng(seed)
    q = voxel_down(p, voxel_m)
    # The sensor sits at the cloud frame's origin: supports face it.
    planes, rest = support_planes(q, plane_tol_m, rng)
    rest = remove_outliers(rest[planes[0].height(rest) > plane_tol_m])
    objects, supports = [], []
    for o in split_objects(rest):
        under = support_under(o, planes, plane_tol_m)
        if under is None or np.ptp(o, axis=0).max() > max_object_m or is_sheet(o):
            continue
        if under.height(o).max() >= min_height_m:  # lower, it is the support's own scatter
            objects.append(o)
            supports.append(under)
    result = CloudGrasps(len(p), planes[0], objects)
    if not objects:
        result.reason = "nothing stands on the support plane"
        return result
    reasons = []
    for k, (obj, plane) in enumerate(zip(objects, supports)):
        constraints = GraspConstraints(
            approach_W=tuple(-plane.n), support=plane, viewpoint_W=np.zeros(3)
        )
        plan = plan_grasps(method, obj, hand, constraints, rng=rng)
        result.grasps += [(k, g) for g in plan.grasps]
        if plan.reason:
            reasons.append(plan.reason)
    result.grasps.sort(key=lambda kg: -kg[1].score)
    if not result.grasps:
        result.reason = "; ".join(sorted(set(reasons)))
    return result
