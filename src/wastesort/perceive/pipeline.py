"""One perception step: RGB-D frames from any number of cameras → labelled 3D objects.

detect (one batched call over all views) → per mask: back-project, drop what lies on the
support plane, remove outliers → classify → fuse across views by spatial voting → objects with
an estimated centre. Cameras that are missing or give no usable depth are left out and named
in `notes`; the step still returns whatever the other views support.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from wastesort.sense.camera import RGBDFrame
from wastesort.sense.cloud import (
    Plane,
    back_project,
    back_project_grid,
    mask_window,
    ransac_plane,
    remove_grid_outliers,
)
from wastesort.world.taxonomy import Bin, Material

from .classify import MaterialClassifier
from .detector import Detector
from .fusion import FusedObject, Observation, fuse
from .occlusion import MAX_OCCLUDED, occluded_fraction
from .oracle import GroundTruthMasks


@dataclass(frozen=True)
class PerceptionSettings:
    support: Plane | None = None  # calibrated support plane; None: RANSAC on each view's depth
    support_margin_m: float = 0.004  # points this close to the support belong to it
    erode_px: int = 1  # mask edges straddle depth jumps; their pixels would fly off the object
    min_points: int = 20  # fewer, and a mask is too small to place in 3D
    radius_m: float = 0.05  # views' centroids closer than this are one object
    voxel_m: float = 0.003
    # Points higher than this above the support are no item's (the station's tallest): a mask
    # run onto a wall behind an item lifts its cloud's centre off the floor.
    max_height_m: float = np.inf


@dataclass
class PerceptionResult:
    objects: list[FusedObject]
    observations: list[Observation]
    cameras_used: list[str]
    notes: list[str] = field(default_factory=list)
    timings_ms: dict[str, float] = field(default_factory=dict)


def usable_depth(frame: RGBDFrame) -> bool:
    d = frame.depth
    return (
        d is not None and d.shape == frame.rgb.shape[:2] and bool(np.any(np.isfinite(d) & (d > 0)))
    )


def support_plane_of(frame: RGBDFrame, margin: float, rng: np.random.Generator) -> Plane:
    """The dominant plane in a view (belt, table, floor), its normal toward the camera."""
    step = 4  # a plane needs few points; every 4th pixel keeps it fast
    sub = np.zeros_like(frame.depth, bool)
    sub[::step, ::step] = True
    p_W = back_project(frame.depth, sub, frame.K, frame.X_WC)
    plane, _ = ransac_plane(p_W, margin, rng)
    return plane.facing(frame.X_WC[:3, 3])


def observe(
    frame: RGBDFrame, mask: np.ndarray, support: Plane, s: PerceptionSettings
) -> np.ndarray:
    """The object's cloud in W from one view: eroded mask, off the support, outliers removed."""
    window = mask_window(mask, s.erode_px + 1)
    if s.erode_px and window is not None:
        k = np.ones((2 * s.erode_px + 1,) * 2, np.uint8)
        eroded = np.zeros_like(mask)
        eroded[window] = cv2.erode(mask[window].astype(np.uint8), k).astype(bool)
        mask = eroded if eroded.sum() >= s.min_points else mask
    grid_W = back_project_grid(frame.depth, mask, frame.K, frame.X_WC)
    h = support.height(grid_W)
    grid_W[(h <= s.support_margin_m) | (h > s.max_height_m)] = np.nan
    return remove_grid_outliers(grid_W)


def perceive(
    frames: list[RGBDFrame | None],
    detector: Detector | GroundTruthMasks,
    classifier: MaterialClassifier,
    settings: PerceptionSettings = PerceptionSettings(),
    seed: int = 0,
) -> PerceptionResult:
    t0 = time.perf_counter()
    notes = []
    usable = []
    for i, f in enumerate(frames):
        if f is None:
            notes.append(f"camera {i}: no frame")
        elif not usable_depth(f):
            notes.append(f"camera {f.camera}: no valid depth, left out")
        else:
            usable.append(f)
    if not usable:
        return PerceptionResult([], [], [], notes + ["no usable camera"])
    detections = detector.detect_frames(usable)
    t1 = time.perf_counter()

    rng = np.random.default_rng(seed)
    observations, planes, used = [], [], []
    for f, dets in zip(usable, detections):
        try:
            plane = settings.support or support_plane_of(f, settings.support_margin_m, rng)
        except ValueError:  # too little valid depth for RANSAC
            notes.append(f"camera {f.camera}: no support plane in its depth, left out")
            continue
        planes.append(plane)
        used.append(f.camera)
        for d, label in zip(dets, classifier.labels(f, dets)):
            p_W = observe(f, d.mask, plane, settings)
            if len(p_W) >= settings.min_points:
                hidden = occluded_fraction(f.depth, d.mask)
                observations.append(Observation(f.camera, p_W, label, d.mask, hidden))
    t2 = time.perf_counter()

    objects = fuse(observations, planes[0] if planes else None, settings.radius_m, settings.voxel_m)
    t3 = time.perf_counter()
    timings = {
        "detect": 1e3 * (t1 - t0),
        "project_classify": 1e3 * (t2 - t1),
        "fuse": 1e3 * (t3 - t2),
        "total": 1e3 * (t3 - t0),
    }
    return PerceptionResult(objects, observations, used, notes, timings)


@dataclass(frozen=True)
class NearestObject:
    """GarbageNet's hand-over to the grasp planner: where, what points to sample, which bin."""

    p_WO: np.ndarray
    distance_m: float
    sample_points_W: np.ndarray  # the object's mask points, GPD's sampling candidates
    material: Material
    bin: Bin
    object: FusedObject


def by_nearness(
    objects: list[FusedObject], p_W_robot: np.ndarray, max_occluded: float = MAX_OCCLUDED
) -> list[NearestObject]:
    """The objects in full view (no more than `max_occluded` of the outline hidden in the best
    view), or all where none is, nearest the robot first: a heap is cleared from the top, since
    a hidden object's cloud misplaces its grasp."""
    in_view = [o for o in objects if o.occluded <= max_occluded] or objects
    dist = [float(np.linalg.norm((o.p_WO - p_W_robot)[:2])) for o in in_view]
    ranked = sorted(zip(dist, in_view), key=lambda t: t[0])  # stable: ties keep their order
    return [NearestObject(o.p_WO, d, o.p_W, o.material, o.bin, o) for d, o in ranked]


def nearest_object(
    objects: list[FusedObject], p_W_robot: np.ndarray, max_occluded: float = MAX_OCCLUDED
) -> NearestObject | None:
    """The first of `by_nearness`, or None when nothing was seen."""
    near = by_nearness(objects, p_W_robot, max_occluded)
    return near[0] if near else None
