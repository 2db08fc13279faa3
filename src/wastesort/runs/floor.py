"""GarbageNet's robot cleaning a room, closed-loop: its finite-state machine, each state logged.

  explore — the base drives to the next viewpoint (frontier exploration on the occupancy grid
            its head camera builds) and looks;
  garbage_detected — an item seen: the base halts near it, looks again, and GPD plans a top-down
            grasp on the head camera's cloud of it (a sparse cloud: closer, and again);
  garbage_reach — the whole-body controller's two sub-phases, base priority then arm priority;
  garbage_grasp — close to 3 N, lift, and read the gripper;
  garbage_trash — the item into the bin of its label on the robot's back; back to explore.

The run ends when the room is clean (no viewpoint left that would show unseen floor, nothing
left in view to pick) or at `minutes`. The robot decides from its head camera, its joint and
base odometry, its gripper's reading and its calibrated geometry (the room's size, its own
bins); the books follow the simulator's truth beside it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from wastesort import stations
from wastesort.errors import ConfigError
from wastesort.grasp.candidate import GraspConstraints
from wastesort.grasp.hand import panda_hand
from wastesort.grasp.planners import plan
from wastesort.motion.base_path import BaseLimits
from wastesort.motion.ik import HeldBox
from wastesort.motion.wholebody import WholeBodyController
from wastesort.perceive.pipeline import by_nearness
from wastesort.perceive.vlm import VlmSettings
from wastesort.sense.occupancy import GridSpec, OccupancyGrid
from wastesort.skills.navigate import VIEW_RANGE_M, Navigator
from wastesort.skills.place import back_to_ready, place
from wastesort.skills.throw import bin_target
from wastesort.skills.whole_body_pick import floor_posture, whole_body_pick
from wastesort.toss.release import BinTarget
from wastesort.world.config_file import station_layout
from wastesort.world.taxonomy import KINDS, bin_of

from .collisions import Collisions
from .eyes import Eyes
from .faults import FaultRate, Faults, check_faults
from .invariants import Invariants
from .ledger import EventLog, FloorFlow, Ledger, fraction, lot_number, median, rate_per_hour
from .report import RunResult, run_result, summarize
from .settings import check_grip, check_length

STATE_OF_EVENT = {
    "explore": "explore",
    "garbage_detected": "garbage_detected",
    "garbage_reach": "garbage_reach",
    "garbage_grasp": "garbage_grasp",
    "garbage_trash": "garbage_trash",
}
STANDOFF_M = 0.95  # from the base's centre to the item when the reach starts
CLOSER_M = 0.75  # … when a sparse cloud sends it closer
SPARSE_POINTS = 60  # fewer cloud points than this on the item: move closer and look again
MAX_TRIES = 3  # a grasp, then two retries
# Rounds of tries an item gets: once the room is explored and nothing else is left, the items
# given up after MAX_TRIES are tried again, the base coming at them a quarter turn round.
ROUNDS = 2
SAME_ITEM_M = 0.2  # a detection this near a remembered item is that item
# An item not seen again where it was is forgotten, to be learnt again from a later look (its
# first sighting, from afar, put a bottle 0.18 m from where it lay: seed 9305); a spot lost this
# often is taken for a phantom of the detector's and not learnt again.
LOST_AT_MOST = 2
# Items lie on the floor: the centre of the tallest standing (a 0.28 m bottle) is 0.14 m up. The
# head camera also shows the robot's own hand, which the detector took for an item 0.64 m up,
# and masks that ran onto the far floor put centres 0.27–0.38 m up (seed 9301).
CENTRE_ABOVE_FLOOR_M = 0.2
ITEM_HEIGHT_AT_MOST_M = 0.3  # the cloud's points above this are not the item's
# The TCP this high over a bin's rim as it opens: the Panda hand, 0.2 m across, met the rim of a
# bin on the back and pushed on at its joint torques for 3.4 s of a run at 0.1 m (seed 9301).
DROP_ABOVE_M = 0.22
HANG_CLEAR_M = 0.05  # … or what the hand holds clears the rim by this
HELD_MARGIN_M = 0.01  # the held item's box, from its cloud, this much wider a side
RETRY_APART_M = 0.015  # a retry's grasp centre this far, at least, from each failed one
# GPD's best hands by score that `mid_height_first` orders: its best 10 left out the upright hands
# that straddle a lying box 62 mm across in the 75 mm opening (seed 3), tilted ones pinching an
# edge coming first.
GRASPS_RANKED = 100
TILT_COST_M = 0.001  # a degree of tilt from straight down counts as much as a millimetre


PLACEMENTS = ("trash",)  # into the bins on the robot's back


@dataclass
class FloorRunConfig:
    seed: int = 0
    minutes: float = 10.0  # simulated
    masks: str = "model"  # model | truth
    classifier: str = "detector"  # detector | vlm | oracle
    vlm: VlmSettings | None = None
    grip_n: float = 3.0  # GarbageNet closes to 3 N
    layout_file: str | None = None
    placement: str = "trash"
    items: int | None = None  # the room's item count, if not the layout's
    layout_changes: dict = field(default_factory=dict)
    faults: tuple[FaultRate, ...] = ()  # injected into the run (runs/faults.py)

    def layout(self):
        path = None if self.layout_file is None else Path(self.layout_file)
        changes = self.layout_changes | ({} if self.items is None else {"items": self.items})
        return replace(station_layout("floor", path), **changes)

    def validate(self) -> None:
        if self.placement not in PLACEMENTS:
            raise ConfigError("placement", f"the floor robot trashes; got {self.placement!r}")
        if self.masks not in ("model", "truth"):
            raise ConfigError("masks", f"must be model or truth, got {self.masks!r}")
        if self.classifier not in ("detector", "vlm", "oracle"):
            raise ConfigError(
                "classifier", f"must be detector, vlm or oracle, got {self.classifier!r}"
            )
        check_length(self.minutes, None)
        check_grip("grip_n", self.grip_n, "franka_hand")
        check_faults(self.faults, "floor", self.classifier)
        self.layout().validate()


@dataclass(eq=False)  # one item each: told apart by identity, not by their arrays
class Remembered:
    """An item the robot has seen, where it saw it, with its label."""

    p_W: np.ndarray
    label: str
    tries: int = 0
    given_up: str = ""  # why the robot leaves it, once it does
    failed: list = field(default_factory=list)  # grasp centres, from the item, that held nothing
    rounds: int = 0  # rounds of MAX_TRIES it was given before this one
    tried_out: bool = False  # given up after MAX_TRIES: to try again in a later round
    held: bool = False  # a grasp of it has held once


class FloorRun:
    """One episode's state: the station, what the robot has seen and remembers, the books."""

    def __init__(self, cfg: FloorRunConfig, model: Path | None, out_dir: Path | None,
                 progress=None):  # fmt: skip
        cfg.validate()
        self.cfg = cfg
        self.st = st = stations.build("floor", cfg.layout(), cfg.seed)
        self.d = st.scene.data
        self.t0 = float(self.d.time)
        self.log = EventLog(out_dir / "events.jsonl" if out_dir else None)
        self.ledger = Ledger(st, self.log, FloorFlow(st))
        # GarbageNet's detector knows the three materials its bins take: an item named glass
        # was left where it lay (seed 9301).
        carried = {b.bin for b in st.scene.bins}
        self.faults = Faults(cfg.faults, cfg.seed, self.log)
        self.faults.items(st.scene, float(self.d.time))
        self.eyes = Eyes(st, cfg.masks, cfg.classifier, model, cfg.vlm, ("head",), "floor",
                         tuple(k for k in KINDS if bin_of(k) in carried),
                         ITEM_HEIGHT_AT_MOST_M, self.faults)  # fmt: skip
        self.hand = panda_hand()
        self.ctl = WholeBodyController(st.scene.model, st.arm, q_posture=floor_posture(st))
        lay = st.layout
        self.grid = OccupancyGrid(GridSpec(lay.room_size), max_range_m=VIEW_RANGE_M[1])
        self.r_base = float(np.hypot(*lay.base_footprint) / 2)
        limits = BaseLimits(lay.base_speed, lay.base_turn_rate)
        self.nav = Navigator(st, self.grid, limits, self.r_base)
        self.known: list[Remembered] = []
        self.lost: list[list] = []  # [p_W, times lost there]
        self.bins_B = bin_targets_B(st)
        self.stats = {"grasps_attempted": 0, "grasps_succeeded": 0, "released": 0, "dropped": 0,
                      "idle_s": 0.0, "first_tries": 0, "first_try_held": 0,
                      "held_within_retries": 0, "lost": 0}  # fmt: skip
        self.ee_errors: list[float] = []
        self.shares: tuple[list[float], list[float]] = ([], [])
        self.starts = [st.scene.p_W(it.id)[:2].round(3).tolist() for it in st.scene.items]
        self.collisions = Collisions(st, lambda name: self.log.add(self.d.time, "collision",
                                                                    touched=name))
        st.watchers.append(self.collisions)
        self.ledger.keep_up(progress)
        self.invariants = Invariants(self.st, self.ledger, self.log)
        self.invariants.keep_up()
        self.faults.keep_up(st)

    # --- seeing -------------------------------------------------------------------------------

    def look(self):
        self.nav.views.append(self.st.base_pose())
        seen = self.eyes.look()
        if self.eyes.frames[0] is not None:  # a frame lost tells the grid nothing
            self.grid.add(self.eyes.frames[0], self.st.base_pose()[:2], self.r_base + 0.05)
        for item in seen.items:
            if item >= 0:
                self.ledger.seen(item)
        for o in self._on_floor(seen):
            near = [k for k in self.known if same_spot(k.p_W, o.p_WO)]
            if near:
                near[0].p_W, near[0].label = o.p_WO.copy(), o.bin.value
            elif self._times_lost(o.p_WO) < LOST_AT_MOST:
                self.known.append(Remembered(o.p_WO.copy(), o.bin.value))
        return seen

    def avoid(self, going_to: Remembered | None = None) -> list[np.ndarray]:
        """Where the items it remembers lie, but the one it goes to and those it has picked."""
        return [k.p_W for k in self.known if k.given_up != "picked" and k is not going_to]

    def explore(self) -> bool:
        """One exploring step: look round where it stands at the start, else to the next
        viewpoint and look. False when no viewpoint is left."""
        self.log.add(self.d.time, "explore")
        if self.eyes.looks == 0:
            for k in range(4):
                self.nav.turn_to(k * np.pi / 2)
                self.look()
            return True
        view = self.nav.next_view(self.avoid(), np.random.default_rng([self.cfg.seed,
                                                                       self.eyes.looks]))
        if view is None or not self.nav.go_to(view[0], view[1], self.avoid()):
            return False
        self.look()
        return True

    # --- picking ------------------------------------------------------------------------------

    def next_item(self) -> Remembered | None:
        p = self.st.base_pose()[:2]
        todo = [k for k in self.known if not k.given_up]
        return min(todo, key=lambda k: np.linalg.norm(k.p_W[:2] - p), default=None)

    def approach(self, k: Remembered, standoff: float) -> bool:
        """Drive to a standoff from k facing it, by the shortest free way, k avoided too (the
        standoffs lie beyond its margin): a standoff on k's far side was reached across k, the
        chassis pushing it (seed 3)."""
        p_here = self.st.base_pose()[:2]
        u0 = np.arctan2(*(p_here - k.p_W[:2])[::-1])
        for off in np.radians([0, 30, -30, 60, -60, 90, -90, 135, -135, 180]):
            a = u0 + off + k.rounds * np.pi / 2
            p = k.p_W[:2] + standoff * np.array([np.cos(a), np.sin(a)])
            if self.nav.go_to(p, float(a + np.pi), self.avoid()):
                return True
        return False

    def pick(self, k: Remembered) -> None:
        """garbage_detected → reach → grasp → trash for k: drive up and look again (closer on a
        sparse cloud), plan top-down with GPD, reach in the two sub-phases, close to 3 N, lift,
        and trash it if the gripper says it holds; else back to ready, to retry or give up."""
        d = self.d
        self.log.add(d.time, "garbage_detected", label=k.label, p_W=np.round(k.p_W, 3).tolist())
        if k.label not in self.bins_B:
            k.given_up = f"no bin on the robot for {k.label}"
            self.log.add(d.time, "skip", reason=k.given_up)
            return
        for standoff in (STANDOFF_M, CLOSER_M):
            if not self.approach(k, standoff):
                k.given_up = "no base pose it can drive to reaches it"
                self.log.add(d.time, "skip", reason=k.given_up)
                return
            seen = self.look()
            target = self._matching(seen, k)
            if target is None:
                self.forget(k)
                return
            if len(target.sample_points_W) >= SPARSE_POINTS:
                break
            self.log.add(d.time, "sparse_cloud", points=len(target.sample_points_W))
        others = [o.p_W for o in seen.objects if o is not target.object]
        cons = GraspConstraints(support=self.eyes.settings.support, viewpoint_W=self.eyes.p_W_eye,
                                obstacles_W=np.vstack(others) if others else None,
                                max_grasps=GRASPS_RANKED, sides_drop=True)  # fmt: skip
        got = plan("gpd", target.object.p_W, self.hand, cons, target.sample_points_W,
                   rng=np.random.default_rng([self.cfg.seed, self.eyes.looks]))  # fmt: skip
        ranked = mid_height_first(got.grasps, target.sample_points_W, self.eyes.settings.support)
        grasp = _untried(ranked, k, target.object.p_WO)
        if grasp is None:
            k.tries += 1
            self.log.add(d.time, "no_grasp", reason=got.reason or "every grasp found was tried")
            self._give_up_if_tried(k)
            return
        item = seen.items[next(i for i, o in enumerate(seen.objects) if o is target.object)]
        lot = self.ledger.lot_of(item) if item >= 0 else None
        self.log.add(d.time, "garbage_reach", lot=lot_number(lot), label=k.label)
        self.stats["grasps_attempted"] += 1
        first = k.tries == 0 and k.rounds == 0
        self.stats["first_tries"] += first
        if lot is not None:
            lot.grasps += 1
        self.collisions.allowed = {int(self.st.scene.item_body[item])} if item >= 0 else set()

        def closing(err):
            self.log.add(d.time, "garbage_grasp", lot=lot_number(lot),
                         ee_error_mm=round(1e3 * err, 1))  # fmt: skip

        out = whole_body_pick(self.st, self.ctl, grasp, self.hand, self.cfg.grip_n,
                              base_guard=self.nav.base_guard(self.avoid(k)),
                              on_close=closing)  # fmt: skip
        self.collisions.allowed = set()
        self.log.add(d.time, "lifted", lot=lot_number(lot), holds=out.holds)
        if out.reached:
            self.ee_errors.append(out.ee_error_m)
            self.shares[0].append(out.phases[0].base_share)
            self.shares[1].append(out.phases[1].base_share)
        k.tries += 1
        if not out.holds:
            k.failed.append(grasp.X_WG[:3, 3] - target.object.p_WO)
            self.st.drive.gripper.open(d)
            self.to_ready()
            self._give_up_if_tried(k)
            return
        self.stats["grasps_succeeded"] += 1
        self.stats["first_try_held"] += first
        # The item-level rate the retries are for: held by its first grasp or one of the two
        # retries, the later rounds not counted.
        self.stats["held_within_retries"] += k.rounds == 0 and not k.held
        k.held = True
        self.trash(k, lot, held_box(self.hand.X_WT(grasp.X_WG), target.sample_points_W,
                                    self.eyes.settings.support))  # fmt: skip

    def _on_floor(self, seen) -> list:
        """The objects of a look that can be items on the floor, by their centre's height."""
        floor = self.eyes.settings.support
        return [o for o in seen.objects if floor.height(o.p_WO) <= CENTRE_ABOVE_FLOOR_M]

    def _matching(self, seen, k: Remembered):
        # Partly hidden or not, the sighting nearest k is k: an item cut by the image's edge
        # was dropped for another in full view, and lost where it lay (seed 9301).
        for n in by_nearness(self._on_floor(seen), k.p_W, max_occluded=1.0):
            if same_spot(n.object.p_WO, k.p_W):
                k.p_W = n.object.p_WO.copy()
                return n
        return None

    def _times_lost(self, p_W: np.ndarray) -> int:
        return sum(n for p, n in self.lost if same_spot(p, p_W))

    def forget(self, k: Remembered) -> None:
        """k was not seen again where it was: drop it from memory and count the spot."""
        self.known.remove(k)
        spot = next((s for s in self.lost if same_spot(s[0], k.p_W)), None)
        if spot is None:
            self.lost.append([k.p_W.copy(), 1])
        else:
            spot[1] += 1
        self.stats["lost"] += 1
        self.log.add(self.d.time, "lost", reason="not seen again where it was",
                     p_W=np.round(k.p_W, 3).tolist())  # fmt: skip

    def another_round(self) -> bool:
        """Give the items tried out another round, if a round is left for any of them."""
        again = [k for k in self.known if k.tried_out and k.rounds + 1 < ROUNDS]
        for k in again:
            k.rounds, k.tries, k.given_up, k.tried_out = k.rounds + 1, 0, "", False
        if again:
            self.log.add(self.d.time, "another_round", items=len(again))
        return bool(again)

    def _give_up_if_tried(self, k: Remembered) -> None:
        if k.tries >= MAX_TRIES:
            k.tried_out = True
            k.given_up = f"{k.tries + MAX_TRIES * k.rounds} grasps failed"
            self.log.add(self.d.time, "skip", reason=k.given_up)

    def trash(self, k: Remembered, lot, held: HeldBox) -> None:
        """Into the bin of k's label, opening high enough over the rim that what hangs below the
        hand clears it (else at DROP_ABOVE_M, where that is out of reach)."""
        d = self.d
        self.log.add(d.time, "garbage_trash", lot=lot_number(lot), bin=k.label)
        hangs_m = float(held.centre_T[2] + held.half_T[2])
        above = max(DROP_ABOVE_M, hangs_m + HANG_CLEAR_M)
        res = place(self.st, None, self.bins_B[k.label], above_m=above, open_s=0.6, held=held)
        if not res.placed and above > DROP_ABOVE_M:
            res = place(self.st, None, self.bins_B[k.label], above_m=DROP_ABOVE_M, open_s=0.6,
                        held=held)  # fmt: skip
        if res.placed and res.held_at_open:
            self.stats["released"] += 1
            k.given_up = "picked"
            if lot is not None:
                self.ledger.released(lot, f"bin_{k.label}", k.label)
        else:
            self.stats["dropped"] += 1
            self.st.drive.gripper.open(d)
            if lot is not None:
                self.ledger.dropped(lot)
            self.log.add(d.time, "dropped", lot=lot_number(lot), reason=res.reason or "slipped")
        self.to_ready()

    def to_ready(self) -> None:
        back_to_ready(self.st, 0.8)

    # --- the books ----------------------------------------------------------------------------

    def free_floor(self) -> np.ndarray:
        """The floor truly free (inside the walls, off the obstacles), for the coverage figure."""
        spec = self.grid.spec
        gx, gy = np.mgrid[0 : spec.n, 0 : spec.n]
        c = spec.centre(gx, gy)
        half = self.st.layout.room_size / 2 - 0.05
        free = (np.abs(c[..., 0]) < half) & (np.abs(c[..., 1]) < half)
        for x, y, sx, sy, _ in self.st.obstacles:
            free &= ~((np.abs(c[..., 0] - x) < sx / 2) & (np.abs(c[..., 1] - y) < sy / 2))
        return free

    def finish(self, wall_s: float) -> RunResult:
        self.ledger.wait_for_landings()
        self.eyes.close()
        self.log.close()
        cfg, lots = self.cfg, self.ledger.lots
        c = self.ledger.counts()
        settings = {"placement": cfg.placement, "seed": cfg.seed, "classifier": cfg.classifier,
                    "masks": cfg.masks}  # fmt: skip
        sim_s = self.d.time - self.t0
        held, tried = self.stats["grasps_succeeded"], self.stats["grasps_attempted"]
        extras = {
            "items_total": len(lots),
            "items_collected": c["sorted"] + c["wrong_bin"],
            "collection_rate": fraction(c["sorted"], len(lots)),
            "grasp_success_first_try": fraction(self.stats["first_try_held"],
                                                self.stats["first_tries"]),  # fmt: skip
            "grasp_success": fraction(held, tried),
            "grasp_success_with_retries": fraction(self.stats["held_within_retries"],
                                                   self.stats["first_tries"]),  # fmt: skip
            "first_tries": self.stats["first_tries"],
            "first_tries_held": self.stats["first_try_held"],
            "held_within_retries": self.stats["held_within_retries"],
            "items_per_hour": rate_per_hour(c["sorted"], sim_s),
            "coverage": round(self.grid.coverage(self.free_floor()), 3),
            "distance_driven_m": round(self.nav.distance_m, 2),
            "collisions": self.collisions.count,
            "ee_error_mm_median_at_grasp": None if not self.ee_errors else round(
                1e3 * float(np.median(self.ee_errors)), 2),  # fmt: skip
            "base_share_reach_phase1": median(self.shares[0], 3),
            "base_share_reach_phase2": median(self.shares[1], 3),
            "skipped": [k.given_up for k in self.known if k.given_up not in ("", "picked")],
            "lost_sightings": self.stats["lost"],
        }
        summary = summarize("floor", settings, self.ledger, self.stats, sim_s, wall_s,
                            self.st.drive.servo.demand, extras)  # fmt: skip
        summary |= self.eyes.report() | self.invariants.report() | self.faults.report()
        result = run_result(self.st, self.ledger, self.log.events, summary, self.t0,
                            STATE_OF_EVENT, "explore")  # fmt: skip
        result.bins.clear()  # the bins ride on the base: the landing plot has no fixed frame
        result.map = {"room": self.st.layout.room_size, "obstacles": self.st.obstacles,
                      "path": np.array(self.nav.path_W).round(3).tolist(),
                      "starts": self.starts}  # fmt: skip
        return result


def held_box(X_WT: np.ndarray, cloud_W: np.ndarray, support) -> HeldBox:
    """The item a top grasp holds, as a box in the TCP's frame at the grasp: round its cloud
    and the cloud's shadow on the floor it stood on (the camera sees its top, not its bottom),
    HELD_MARGIN_M wider."""
    shadow = cloud_W - support.height(cloud_W)[:, None] * support.n
    p = np.vstack([cloud_W, shadow])
    return HeldBox.around((p - X_WT[:3, 3]) @ X_WT[:3, :3], HELD_MARGIN_M)


def same_spot(p_W: np.ndarray, q_W: np.ndarray) -> bool:
    """Whether two places on the floor are one item's, within SAME_ITEM_M of each other."""
    return bool(np.linalg.norm((np.asarray(p_W) - np.asarray(q_W))[:2]) < SAME_ITEM_M)


def mid_height_first(grasps, cloud_W: np.ndarray, support) -> list:
    """GPD's grasps, those whose pads close nearest the item's mid-height first (half its top's
    height over the floor; the TCP lies level with the pads' middle), TILT_COST_M a degree of
    tilt added. Pads closing above the middle of a lying can or cup meet its curve at 40–50°,
    and the squeeze wedges it out on the way to the bin (seeds 9301, 9302). The orders
    compared: docs/design/floor_run.md."""
    mid_m = 0.5 * float(np.percentile(support.height(cloud_W), 98))

    def cost(g):
        tilt = np.degrees(np.arccos(np.clip(-g.X_WG[2, 2], -1.0, 1.0)))
        return abs(float(support.height(g.X_WG[:3, 3])) - mid_m) + TILT_COST_M * float(tilt)

    return sorted(grasps, key=cost)


def _untried(grasps, k: Remembered, p_WO: np.ndarray):
    """The first grasp, in the order given, whose centre, taken relative to the item, is not
    within RETRY_APART_M of one that held nothing: a retry tries another part of the item."""
    for g in grasps:
        rel = g.X_WG[:3, 3] - p_WO
        if all(np.linalg.norm(rel - f) > RETRY_APART_M for f in k.failed):
            return g
    return None


def bin_targets_B(st) -> dict[str, BinTarget]:
    """The bins on the robot's back by the label they take, as targets in the base frame B
    (where the arm's IK works): each opening's centre at rim height, from the bins' mounting on
    the base (calibrated geometry), the opening as `bin_target` shrinks it."""
    m = st.scene.model
    out = {}
    for b in st.scene.bins:
        p_B = np.array(m.body(b.body).pos, float) + [0.0, 0.0, b.size[2]]
        out[b.bin.value] = BinTarget(p_B, 0.0, bin_target(st, b).half_opening)
    return out


def run(cfg: FloorRunConfig, model: Path | None = None, out_dir: Path | None = None,
        progress=None, video=None) -> RunResult:  # fmt: skip
    """One episode; `video` (a `Video`) records it; `progress(seconds)` as simulated time goes."""
    wall0 = time.perf_counter()
    r = FloorRun(cfg, model, out_dir, progress)
    if video is not None:
        r.st.watchers.append(lambda: video.step(r.st))
    end = r.t0 + 60.0 * cfg.minutes
    while r.d.time < end:
        r.ledger.sync()
        k = r.next_item()
        if k is not None:
            r.pick(k)
        elif not r.explore() and not r.another_round():
            break
    return r.finish(time.perf_counter() - wall0)
