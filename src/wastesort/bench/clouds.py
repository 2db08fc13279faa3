"""Real depth clouds through the planning `wastesort grasp --cloud` runs: are the objects found,
and does each get a grasp within the stroke, on its own surface?

A cloud is one camera frame in the camera's own frame (the sensor at the origin), as a real
RGB-D camera's tools save it. Where a PCD carries a per-point `label` in the Object
Segmentation Database's scheme (OSD, Richtsfeld et al. 2012, and PCL's modified mOSD: 0 no
depth, 1–9 the table, 10k to 10k + 9 the parts of object k ≥ 2), the objects are known and each
is scored against its own points; otherwise against the objects the planner found.

A grasp is on an object when at least `ON_SHARE` of the cloud's points between its pads belong
to that object: pads that close on the table, on a neighbour or on air are not a grasp on it.
It counts only where the fully open hand is clear of the whole frame (every point the camera
saw, and the table): a grasp that fits the planner's own segmentation but runs a pad into a part
of the object it left out, or into a neighbour, is no grasp.
An object "fits the hand" when its labelled points, seen from above the table, are narrower than
the stroke across some heading; one that does not can only be held by a rim, a wall or a handle.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from wastesort import atomic
from wastesort.errors import ConfigError, WastesortError
from wastesort.grasp.candidate import Grasp, GraspConstraints, footprint, hand_collides
from wastesort.grasp.hand import HandGeometry
from wastesort.grasp.raw_cloud import plan_on_cloud
from wastesort.sense.cloud import voxel_down
from wastesort.sense.cloud_files import load_cloud, load_pcd_fields

from .grasp import wilson95

CLOUD_SUFFIXES = (".pcd", ".ply", ".npy")
ON_SHARE = 0.8
MIN_OBJECT_POINTS = 200  # a labelled object seen by fewer points is left out of the count
TIE_SCORE = 1e-3  # grasps scored this close to the frame's best tie with it


@dataclass(frozen=True)
class CloudOutcome:
    path: str
    points: int = 0
    found: int = 0  # objects the planner found
    grasps: int = 0
    colliding: int = 0  # of those, grasps whose open hand runs into the frame's points
    best_score: float | None = None
    best_ties: int = 0  # other grasps of the frame scored within TIE_SCORE of the best
    best_on_object: bool | None = None  # the best grasp's pads close on one object
    labelled: bool = False
    objects: int = 0  # labelled objects (or, unlabelled, the objects found)
    fitting: int = 0  # of those, narrower than the stroke across some heading
    grasped: int = 0  # with a grasp on it, within the stroke
    fitting_grasped: int = 0
    missed: list[dict] = field(default_factory=list)  # {object, narrowest_m} of each left
    plan_s: float = 0.0
    problem: str | None = None  # why the cloud was not read


def list_clouds(folder: Path) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError("clouds", f"{folder}: no such folder")
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() in CLOUD_SUFFIXES)
    if not found:
        raise ConfigError("clouds", f"{folder}: no {', '.join(CLOUD_SUFFIXES)} files")
    return found


def read_labelled(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The points (N, 3, finite ones only) and, from a PCD's `label` field, each point's object
    number in OSD's scheme (0 for the table or none), else None."""
    labels = None
    if path.suffix.lower() == ".pcd":
        fields = load_pcd_fields(path)
        p = np.stack([fields["x"], fields["y"], fields["z"]], 1).astype(float)
        if "label" in fields:
            labels = np.asarray(fields["label"]).reshape(len(p), -1)[:, 0].astype(np.int64) // 10
    else:
        p = load_cloud(path)
    ok = np.isfinite(p).all(1)
    return p[ok], None if labels is None else labels[ok]


def between_pads(g: Grasp, p: np.ndarray, hand: HandGeometry) -> np.ndarray:
    """Which points of `p` lie between the grasp's open pads, over their depth: what the pads
    close on."""
    return hand.between_open_pads((p - g.position) @ g.X_WG[:3, :3])


def owner_of(g: Grasp, p: np.ndarray, owners: np.ndarray, hand: HandGeometry) -> int:
    """The object (> 0) whose points fill at least ON_SHARE of the grasp's gap, else 0."""
    mine = owners[between_pads(g, p, hand)]
    if len(mine) < 5:
        return 0
    values, counts = np.unique(mine, return_counts=True)
    best = int(np.argmax(counts))
    return int(values[best]) if counts[best] >= ON_SHARE * len(mine) else 0


def evaluate_cloud(path: Path, hand: HandGeometry, method: str, seed: int) -> CloudOutcome:
    try:
        p, labels = read_labelled(path)
    except WastesortError as e:
        return CloudOutcome(str(path), problem=str(e).removeprefix(f"{path}: "))
    t = time.perf_counter()
    result = plan_on_cloud(p, hand, method, seed)
    plan_s = time.perf_counter() - t
    if labels is not None:
        owners = labels
        ids = [k for k in np.unique(labels) if k >= 2 and (labels == k).sum() >= MIN_OBJECT_POINTS]
    else:
        # Unlabelled: each point found in an object is that object's, numbered from 1.
        owners = np.zeros(len(p), np.int64)
        for k, obj in enumerate(result.objects, 1):
            owners[_rows_of(p, obj)] = k
        ids = list(range(1, len(result.objects) + 1))
    support = result.support
    everything = voxel_down(p, 0.002)
    clear = GraspConstraints(support=support)
    within = [g for _, g in result.grasps if g.width <= hand.max_stroke]
    # The pick comes in with the fingers fully open: the pads stand at the whole stroke.
    free = [
        g for g in within if not hand_collides(g.X_WG, hand.max_stroke, everything, hand, clear)
    ]
    held = {owner_of(g, p, owners, hand) for g in free}
    narrowest = {
        int(k): (footprint(p[owners == k], support)[1][0][0] if support is not None else np.inf)
        for k in ids
    }
    fits = [k for k in narrowest if narrowest[k] <= hand.max_stroke]
    best = result.grasps[0][1] if result.grasps else None
    return CloudOutcome(
        str(path),
        points=len(p),
        found=len(result.objects),
        grasps=len(result.grasps),
        colliding=len(within) - len(free),
        best_score=round(best.score, 4) if best else None,
        best_ties=sum(abs(g.score - best.score) < TIE_SCORE for _, g in result.grasps[1:])
        if best
        else 0,
        best_on_object=owner_of(best, p, owners, hand) > 0 if best else None,
        labelled=labels is not None,
        objects=len(narrowest),
        fitting=len(fits),
        grasped=sum(k in held for k in narrowest),
        fitting_grasped=sum(k in held for k in fits),
        missed=[
            {"object": k, "narrowest_m": round(float(w), 3)}
            for k, w in narrowest.items()
            if k not in held
        ],  # fmt: skip
        plan_s=round(plan_s, 3),
    )


def _rows_of(p: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """The points of `p` within a voxel of the object's (down-sampled) points."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(obj).query(p, distance_upper_bound=0.003)
    return np.isfinite(d)


def summarise(outcomes: list[CloudOutcome]) -> dict:
    read = [o for o in outcomes if o.problem is None]
    objects = sum(o.objects for o in read)
    grasped = sum(o.grasped for o in read)
    fitting = sum(o.fitting for o in read)
    fitting_grasped = sum(o.fitting_grasped for o in read)
    with_best = [o for o in read if o.best_on_object is not None]
    on = sum(o.best_on_object for o in with_best)
    plan = [o.plan_s for o in read]
    grasps = sum(o.grasps for o in read)
    return {
        "clouds": len(outcomes),
        "unreadable": len(outcomes) - len(read),
        "labelled": sum(o.labelled for o in read),
        "objects": objects,
        "objects_grasped": round(grasped / objects, 4) if objects else 0.0,
        "objects_grasped_ci95": wilson95(grasped, objects),
        "objects_fitting": fitting,
        "objects_fitting_grasped": round(fitting_grasped / fitting, 4) if fitting else 0.0,
        "objects_fitting_grasped_ci95": wilson95(fitting_grasped, fitting),
        "best_on_object": round(on / len(with_best), 4) if with_best else 0.0,
        "best_on_object_ci95": wilson95(on, len(with_best)),
        "grasps_colliding": round(sum(o.colliding for o in read) / grasps, 4) if grasps else 0.0,
        "frames_best_tied": sum(o.best_ties > 0 for o in read),
        "frames_no_grasp": sum(o.grasps == 0 for o in read),
        "plan_s_median": round(float(np.median(plan)), 3) if plan else 0.0,
    }


def write_outcomes(outcomes: list[CloudOutcome], summary: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rows = "".join(json.dumps(asdict(o)) + "\n" for o in outcomes)
    atomic.write_text(out / "clouds.jsonl", rows)
    atomic.write_text(out / "summary.json", json.dumps(summary, indent=1))
