"""Grasp benchmark: plan on what the cameras see, then pick it up with the simulated arm.

A trial builds the station with a new seed (with `objects="props"`, with one prop alone, wider
than the stroke: a mug, a bucket or an open box in turn), perceives (detector or the simulator's
masks), takes the object in full view nearest the robot (the next, where the planner finds no
hand on it), plans with the chosen method, and runs the pick: pre-grasp, straight approach,
close and hold the grip force, lift 10 cm, hold 2 s. Success: the pads still hold that item.
Rates carry a 95 % Wilson interval, so a few trials are not over-read.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from wastesort import stations
from wastesort.dataset.generate import SENSOR_CAMERAS
from wastesort.errors import ConfigError
from wastesort.grasp.candidate import GraspConstraints
from wastesort.grasp.hand import HandGeometry, robotiq_2f85
from wastesort.grasp.planners import PLANNERS, plan
from wastesort.grasp.scorer import FEATURES
from wastesort.perceive.classify import DetectorClassifier, observed_item
from wastesort.perceive.detector import Detector
from wastesort.perceive.fusion import overlap
from wastesort.perceive.oracle import GroundTruthMasks
from wastesort.perceive.pipeline import PerceptionSettings, by_nearness, perceive
from wastesort.runs.settings import check_grip
from wastesort.sense.cloud import scene_points
from wastesort.sense.snapshot import capture_all
from wastesort.skills.pick import UNREACHABLE, pick
from wastesort.stations.calibration import support_plane
from wastesort.stations.stage import settle
from wastesort.tasks import Task, Where, read_rows, run_tasks, settings_of, succeeded
from wastesort.world.config_file import station_layout
from wastesort.world.spawn import drop_items
from wastesort.world.taxonomy import PROPS

GRASP_STATIONS = ("pedestals", "conveyor")
OBJECTS = ("items", "props")  # the stations' waste items, or one prop a trial (world/props.py)
HEAP_MAX_ITEMS = 8  # the conveyor trials drop 1 to this many items in a heap under the arm
HAND_REACH_M = 0.06  # the open 2F-85's outer half-width (51 mm) and a margin


@dataclass(frozen=True)
class GraspBench:
    method: str = "center"
    station: str = "pedestals"
    trials: int = 20
    seed: int = 2000
    masks: str = "truth"
    # Enough for the heaviest item (0.49 kg glass bottle) at the lowest friction (0.3) under the
    # lift's 1.5 m/s², twice over: GarbageNet's 3 N suits its Panda and light garbage.
    force_n: float = 20.0
    tries: int = 5  # ranked grasps tried in turn while the arm cannot reach them
    objects: str = "items"

    def validate(self) -> None:
        if self.method not in PLANNERS:
            raise ConfigError("method", f"unknown {self.method!r}; known: {', '.join(PLANNERS)}")
        if self.station not in GRASP_STATIONS:
            raise ConfigError(
                "station", f"grasp trials run on {', '.join(GRASP_STATIONS)}, not {self.station!r}"
            )
        if self.trials < 1:
            raise ConfigError("trials", f"must be >= 1, got {self.trials}")
        if self.masks not in ("model", "truth"):
            raise ConfigError("masks", "must be model or truth")
        check_grip("force", self.force_n, "2f85")
        if self.objects not in OBJECTS:
            raise ConfigError("objects", f"must be {' or '.join(OBJECTS)}, got {self.objects!r}")


def wilson95(k: int, n: int) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    z, p = 1.96, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (round(float(centre - half), 4), round(float(centre + half), 4))


@dataclass
class Scene:
    """One trial's settled station, what it saw, and the target's ground truth."""

    station: object
    target: object  # NearestObject, or None when nothing was seen
    item: int  # the target's item id, −1 if its masks show none
    support: object
    objects: list  # every FusedObject seen: the target's neighbours are obstacles
    surroundings: np.ndarray | None = None  # all the cameras see on the support near the target
    viewpoint_W: np.ndarray | None = None  # the camera, when only one saw the target
    frames: list = field(default_factory=list, repr=False)
    ranked: list = field(default_factory=list)  # the objects to aim at, nearest the hand first


def build_heap(seed: int, items: int | None = None):
    """The conveyor, belt stopped, with a heap of `items` (by default 1 to HEAP_MAX_ITEMS) under
    the arm: from single items to dense clutter, with occlusion and items leaning on each other."""
    layout = station_layout(
        "conveyor", belt_speed=0.0, feed_rate=0.0, items_on_belt=0, items=HEAP_MAX_ITEMS
    )
    st = stations.build("conveyor", layout, seed)
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, HEAP_MAX_ITEMS + 1)) if items is None else items
    centre = heap_centre(st)
    spread = rng.uniform(0.03, 0.15)
    xy = centre + rng.uniform(-spread, spread, (n, 2))
    xy[:, 1] = np.clip(xy[:, 1], st.belt.y_center - 0.18, st.belt.y_center + 0.18)
    drop_items(st.scene, rng, list(rng.permutation(len(st.scene.items))[:n]), xy, st.belt.top_z)
    return st


def heap_centre(st) -> np.ndarray:
    """(x, y) in W where the conveyor trials' heaps lie: downstream of the waiting gripper, as
    under it the arm would hide them from the camera."""
    return st.drive.state.X_WG(st.scene.data)[:2, 3] + [0.3, 0.05]


def build_prop_stand(station: str, seed: int, prop: str):
    """The station with `prop` alone, upright with a random yaw (a mug or a bucket is put down
    open top up) where the trials' target stands: on one pedestal before the arm, or where the
    heaps lie on the stopped belt. The world places it; the robot still has to see it."""
    if station == "conveyor":
        layout = station_layout(
            "conveyor", belt_speed=0.0, feed_rate=0.0, items_on_belt=0, items=1, kinds=(prop,)
        )
        st = stations.build("conveyor", layout, seed)
        ext = st.scene.items[0].extents
        room = max(layout.belt_width / 2 - np.hypot(ext[0], ext[1]) / 2 - 0.01, 0.0)
        xy = heap_centre(st)
        xy[1] = np.clip(xy[1], st.belt.y_center - room, st.belt.y_center + room)
        p_W = np.r_[xy, st.belt.top_z]
    else:
        layout = station_layout("pedestals", pedestal_y=(0.0,), kinds=(prop,))
        st = stations.build("pedestals", layout, seed)
        p_W = st.pedestal_tops_W[0]
    sc = st.scene  # the prop is its only item, 0: its body frame is at its box's centre
    yaw = np.random.default_rng([seed, 3]).uniform(-np.pi, np.pi)
    p_WO = p_W + [0, 0, sc.items[0].extents[2] / 2 + 0.005]
    sc.set_item_pose(0, p_WO, [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    sc.model.body_gravcomp[sc.item_body[0]] = 0.0
    return st


def scene(
    cfg: GraspBench, index: int, detector: Detector | None, items: int | None = None
) -> Scene:
    """Trial `index`'s settled scene and what it saw; `items` fixes the conveyor heap's size."""
    seed = int(np.random.default_rng([cfg.seed, index]).integers(2**31))
    if cfg.objects == "props":
        st = build_prop_stand(cfg.station, seed, PROPS[index % len(PROPS)])
    elif cfg.station == "conveyor":
        st = build_heap(seed, items)
    else:
        st = stations.build(cfg.station, station_layout(cfg.station), seed)
    settle(st)  # grasp what is there, not where a still-rolling can was a moment ago
    sc = st.scene
    frames = capture_all(sc, 640, 480, SENSOR_CAMERAS[cfg.station])
    support = support_plane(st, cfg.station)
    kinds = [it.kind for it in sc.items]
    det = GroundTruthMasks(kinds) if cfg.masks == "truth" else detector
    seen = perceive(frames, det, DetectorClassifier(), PerceptionSettings(support=support))
    p_hand = st.drive.state.X_WG(sc.data)[:3, 3]  # nearest to the hand: the shortest reach
    near = by_nearness(seen.objects, p_hand)
    s = Scene(st, None, -1, support, seen.objects, frames=frames, ranked=near)
    return aim(s, near[0]) if near else s


def aim(s: Scene, target) -> Scene:
    """The scene with `target` (a NearestObject) the one to grasp: its item in truth, what the
    cameras see on the support around it, and the camera if only one saw it."""
    frames = s.frames
    item = observed_item(target.object.views[0], frames)
    p = target.object.p_W
    c = p.mean(0)
    # An open hand's half-width past the target's far end. The hand search also slides hands
    # up to 3 cm across: beyond this, only the other objects' own clouds stand in for them.
    r = float(np.linalg.norm((p - c)[:, :2], axis=1).max()) + HAND_REACH_M
    around = np.vstack(
        [
            scene_points(f.depth, f.K, f.X_WC, s.support, c, r, leave_out=own_pixels(target, f))
            for f in frames
            if f is not None
        ]
    )
    cams = {o.camera for o in target.object.views}
    eye = next((f.X_WC[:3, 3] for f in frames if f is not None and {f.camera} == cams), None)
    return replace(s, target=target, item=item, surroundings=around, viewpoint_W=eye)


def targets(s: Scene):
    """`s` aimed at its nearest object in full view, then at each next one: where the planner
    finds no hand on one object (wider than the stroke, say), the robot takes another."""
    yield s
    for t in s.ranked[1:]:
        yield aim(s, t)


def own_pixels(target, frame, grow_px: int = 3) -> np.ndarray:
    """The target's pixels in `frame`, grown by `grow_px`: its masks there, dilated."""
    own = np.zeros(frame.depth.shape, np.uint8)
    for o in target.object.views:
        if o.camera == frame.camera and o.mask is not None:
            own |= o.mask.astype(np.uint8)
    k = 2 * grow_px + 1
    return cv2.dilate(own, np.ones((k, k), np.uint8)).astype(bool)


def constraints_for(s: Scene, **kw) -> GraspConstraints:
    """Top-down ± 30° onto the support, keeping clear of every other object seen and of
    everything else the cameras see around the target (GPD checks hands against the whole
    cloud: here that holds the conveyor's guards, which no mask covers)."""
    target = s.target.object.p_W
    others = [
        o.p_W
        for o in s.objects
        if o is not s.target.object and overlap(o.p_W, target, 0.006) < 0.3  # not a split twin
    ]
    if s.surroundings is not None and len(s.surroundings):
        others.append(s.surroundings)
    obstacles = np.vstack(others) if others else None
    return GraspConstraints(
        support=s.support, obstacles_W=obstacles, viewpoint_W=s.viewpoint_W, **kw
    )


def plan_for(cfg: GraspBench, s: Scene, **kw):
    t = s.target
    return plan(
        cfg.method, t.object.p_W, robotiq_2f85(), constraints_for(s), t.sample_points_W, **kw
    )


UNDER_A_PAD = "the item reaches under an open pad"


def reaches_under_a_pad(p_W: np.ndarray, X_WG: np.ndarray, hand: HandGeometry) -> bool:
    """Ground truth, for the report only: whether the item's true shape `p_W`, within the pads'
    band and from their top down, extends past an open pad's inner face. A pad then comes down
    on it, or closes above its widest part onto a slope that squeezes it out; in a heap that part
    is mostly out of the camera's sight (the underside of a ball, a carton's far wall)."""
    q = (p_W - X_WG[:3, 3]) @ X_WG[:3, :3]
    band = hand.in_pad_band(q)
    return bool(band.any() and np.abs(q[band, 0]).max() > hand.max_stroke / 2)


def held(s: Scene, out) -> bool:
    return s.item >= 0 and out.held_body == s.station.scene.item_body[s.item]


def kind_of(s: Scene) -> str | None:
    return s.station.scene.items[s.item].kind if s.item >= 0 else None


def trial(cfg: GraspBench, index: int, detector: Detector | None) -> dict:
    s0 = scene(cfg, index, detector)
    if s0.target is None:
        return {"kind": None, "planned": False, "success": False, "reason": "nothing seen"}
    plan_ms, reason = [], None
    for s in targets(s0):
        t0 = time.perf_counter()
        grasps = plan_for(cfg, s)
        plan_ms.append(1e3 * (time.perf_counter() - t0))  # per object, as GPD's target reads
        if grasps.best is not None:
            break
        reason = reason or grasps.reason  # the nearest object's: why the heap gave no hand
    if grasps.best is None:  # the heap counts as its nearest object's
        return {"kind": kind_of(s0), "planned": False, "success": False, "reason": reason,
                "plan_ms": plan_ms}  # fmt: skip
    hand = robotiq_2f85()
    # A hand out of reach leaves the item untouched: its shape holds for the next-ranked one.
    p_W = s.station.scene.item_vertices_W(s.item) if s.item >= 0 else None
    for g in grasps.grasps[: cfg.tries]:  # the next-ranked hand when the arm cannot reach one
        under = p_W is not None and reaches_under_a_pad(p_W, g.X_WG, hand)
        out = pick(s.station, g, hand, cfg.force_n)
        if out.reached or out.reason != UNREACHABLE:
            break
    return {"kind": kind_of(s), "planned": True, "success": held(s, out), "reason": out.reason,
            "plan_ms": plan_ms, "target_rank": len(plan_ms) - 1, "under_a_pad": under}  # fmt: skip


def collect_outcomes(
    cfg: GraspBench, out: Path, explore: int = 20, progress=None, where: Where = Where()
) -> int:
    """GPD hands picked at random among each scene's best `explore`, executed, and written one
    JSON row each (features, success) to `out`; trials already in the file are skipped, so an
    interrupted run completes when rerun. Returns the rows written now."""
    gpd = replace(cfg, method="gpd")
    before = len(read_rows(out))
    tasks = [Task({"trial": i}, cfg.seed, _explore_one, (gpd, i, explore))
             for i in range(cfg.trials)]  # fmt: skip
    run_tasks(tasks, where, out, settings_of(gpd, "trials") | {"explore": explore}, progress)
    return len(read_rows(out)) - before


def _explore_one(cfg: GraspBench, i: int, explore: int) -> dict:
    s = scene(cfg, i, None)
    row = {"trial": i, "seed": cfg.seed, "success": None}
    if s.target is None:
        return row
    hands = plan(
        "gpd",
        s.target.object.p_W,
        robotiq_2f85(),
        constraints_for(s, max_grasps=explore),
        s.target.sample_points_W,
    )
    if hands.best is None:
        return row
    rng = np.random.default_rng([cfg.seed, i, 1])
    g = hands.grasps[int(rng.integers(len(hands.grasps)))]
    out = pick(s.station, g, robotiq_2f85(), cfg.force_n)
    if not out.reached:
        return row | {"reason": out.reason}
    row["kind"] = kind_of(s)
    row["features"] = {k: round(float(v), 5) for k, v in zip(FEATURES, g.features)}
    row["success"] = bool(held(s, out))
    return row


_DETECTORS: dict[Path | None, Detector] = {}


def _trial_job(cfg: GraspBench, index: int, model: Path | None) -> dict:
    """One trial in a worker process, which loads its own detector once."""
    detector = None
    if cfg.masks == "model":
        detector = _DETECTORS.get(model) or _DETECTORS.setdefault(model, Detector(model, threads=1))
    return trial(cfg, index, detector) | {"trial": index}


def run(cfg: GraspBench, model: Path | None = None, progress=None, where: Where = Where(),
        out: Path | None = None) -> dict:  # fmt: skip
    cfg.validate()
    if cfg.masks == "model":
        Detector(model)  # a missing or broken model fails here, before any trial runs
    tasks = [Task({"trial": i}, cfg.seed, _trial_job, (cfg, i, model)) for i in range(cfg.trials)]
    every = run_tasks(tasks, where, out, settings_of(cfg, "trials"), progress)
    rows = succeeded(every)
    n = len(rows)
    ok = sum(r["success"] for r in rows)
    plan_ms = [ms for r in rows for ms in r.get("plan_ms", [])]
    by_kind: dict[str, list[int]] = {}
    for r in rows:
        if r["kind"]:
            by_kind.setdefault(r["kind"], []).append(int(r["success"]))
    reasons: dict[str, int] = {}
    for r in rows:
        if not r["success"]:
            key = r["reason"] or ("slipped or missed" if r["planned"] else "no grasp")
            if key == "slipped or missed" and r.get("under_a_pad"):
                key = UNDER_A_PAD
            reasons[key] = reasons.get(key, 0) + 1
    under = [r["success"] for r in rows if r.get("under_a_pad") and not r["reason"]]
    return {
        "method": cfg.method,
        "station": cfg.station,
        "trials": n,
        "seed": cfg.seed,
        "masks": cfg.masks,
        "objects": cfg.objects,
        "success_rate": round(ok / n, 4),
        "success_ci95": list(wilson95(ok, n)),
        "no_grasp_rate": round(sum(not r["planned"] for r in rows) / n, 4),
        "plan_ms_median": round(float(np.median(plan_ms)), 2) if plan_ms else None,
        "plan_ms_p95": round(float(np.percentile(plan_ms, 95)), 2) if plan_ms else None,
        "success_by_kind": {k: round(sum(v) / len(v), 3) for k, v in sorted(by_kind.items())},
        "failures": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        # Executed hands where the item, in truth, reached under an open pad, and how many held.
        "under_a_pad": {"hands": len(under), "held": int(sum(under))},
        # Heaps where the planner found no hand on the nearest object and grasped another.
        "not_the_nearest": sum(r.get("target_rank", 0) > 0 for r in rows),
        "failed_trials": len(every) - n,
    }
