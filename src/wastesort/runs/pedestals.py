"""DrakeSort's station sorting, closed-loop: every item on the pedestals in one simulation.

The state machine, each state logged as an event:
  look (top, side, left) → fuse by spatial voting → label → choose the nearest object with a
  grasp → pick (pre-grasp, approach, close, lift) → throw into the bin of its label (or place
  into the collection bin) → back to the ready pose → look again …
Perception is the three sensing cameras through the masks (the detector's or the simulator's),
the material classifier and back-projection onto the calibrated pedestal tops, fused into
objects. The grasp is planned on the fused multi-view cloud (antipodal by default, as DrakeSort).
The robot decides from its cameras and its gripper's reading only; the books follow the
simulator's truth beside it. A grasp that holds nothing is tried once more on a new look, then
the item is left. The station's stream sets new items on the emptied pedestals (as an operator
would) once a release leaves every pedestal empty, the arm away over the bins, and whenever a
look finds nothing it can grasp; the run ends when it can set none, or at `minutes` or `items`.
The arc throw takes over the pick's lift on the way up, and of its likely throws it runs the
one after which the arm is back at ready soonest.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from wastesort import stations
from wastesort.errors import ConfigError
from wastesort.grasp.candidate import GraspConstraints
from wastesort.grasp.hand import robotiq_2f85
from wastesort.grasp.planners import plan
from wastesort.motion.trajectory import plan_joint_move
from wastesort.perceive.pipeline import by_nearness
from wastesort.perceive.vlm import VlmSettings
from wastesort.skills.arc_throw import ArcGrid, arc_toss, arcs_for, why_no_arcs
from wastesort.skills.keyframe_throw import keyframe_toss
from wastesort.skills.pick import ToolMoves, follow, pick
from wastesort.skills.place import place
from wastesort.skills.throw import bin_target
from wastesort.stations.stage import start_state
from wastesort.toss.release import TossLimits
from wastesort.toss.residual import TossResidual, load_residual, residual_path
from wastesort.world.config_file import station_layout

from .eyes import Eyes
from .faults import FaultRate, Faults, check_faults
from .invariants import Invariants
from .ledger import EventLog, Ledger, PedestalFlow, fraction, lot_number, median
from .report import RunResult, run_result, summarize
from .settings import check_choices, check_grip, check_length

PLACEMENTS = ("toss", "place")  # throw into the bin of its material, or put into the collection
THROWS = ("arc", "keyframes")  # our release-state arc, or DrakeSort's keyframed line
# The iiwa's arc throws: release points about the base over the pedestals' height, the release
# speed shared over its seven joints, the tool free to pitch (see ArcGrid).
ARC_GRID = ArcGrid(
    bearing_deg=tuple(float(b) for b in range(-180, 180, 15)),
    radius_m=(0.45, 0.6, 0.75, 0.85),
    above_work_m=(0.3, 0.5, 0.7),
    theta_deg=tuple(float(t) for t in range(-10, 61, 5)),
    max_speed=3.5,
    spread_rates=True,
    level_tool=False,
)
THROW_LIMITS = TossLimits()
# The resting item's straight moves in and up: faster than the conveyor's (no belt to keep
# station with), and the fingers preshaped on the way in to the grasp's width and this margin.
PICK_TOOL = ToolMoves(v_max=0.6, a_max=6.0, j_max=100.0)
PRESHAPE_MARGIN_M = 0.02
# The arc throw takes over the lift this far up, the arm still rising (`stage.start_state`).
HANDOFF_M = 0.05
CLASSIFIERS = ("detector", "vlm", "oracle")
PICKERS = ("antipodal", "gpd", "center")
SENSING_CAMERAS = ("top", "side", "left")
SAME_ITEM_M = 0.05  # a new look's object this close to a missed one is that item again
READY_WITHIN_S = 3.0  # after a release the arm is back at ready within this, or it is unstable
LIMIT_MARGIN_RAD = 0.01  # a joint this near its position limit after a release: unstable
# Each state by the event that enters it (the time budget charges the time to the next one).
STATE_OF_EVENT = {
    "look": "look",  # the three views, the fusion, the labels, the choice of grasp
    "reach": "to_item",  # pre-grasp, approach, close, lift
    "grasped": "to_release",  # over the bin, or the throw
    "released": "to_ready",
    "dropped": "to_ready",
    "grasp_failed": "to_ready",
    "ready": "look",
    "restock": "restock",  # new items set on the emptied pedestals, settling
}


@dataclass(frozen=True)
class PedestalsRunConfig:
    placement: str = "toss"
    throw: str = "arc"  # with placement toss: THROWS
    minutes: float = 2.0  # simulated; the run also stops at `items`, or when nothing is left
    items: int | None = None  # stop once this many lots have a fate
    classifier: str = "detector"
    masks: str = "model"
    picker: str = "antipodal"  # DrakeSort's
    seed: int = 0
    grip_n: float = 20.0  # the grasp bench's: holds the heaviest item on the lift, twice over
    max_tries: int = 2  # grasps per item before it is left where it is
    lift_m: float = 0.10
    speed_fraction: float = 1.0  # of the iiwa 14's datasheet joint limits
    latency_s: float = 0.15  # simulated time from a look to acting on it (one perception step)
    # New items on the emptied pedestals whenever a look finds nothing to grasp, from a pool of
    # this many, recycled once their lots have a fate; 0: only the three items set at the start.
    stream_pool: int = 12
    residual: bool = True  # throw each kind as fast as the shipped residual says it flies short
    toss_slack: float = 0.02  # of the throws within this chance of the best, the one soonest
    vlm: VlmSettings = field(default_factory=VlmSettings)
    layout_file: str | None = None  # TOML or YAML of pedestal layout fields, as `render` takes
    faults: tuple[FaultRate, ...] = ()  # injected into the run (runs/faults.py)

    def layout(self):
        path = None if self.layout_file is None else Path(self.layout_file)
        layout = station_layout("pedestals", path)
        return replace(layout, pool=max(layout.pool, self.stream_pool))

    def validate(self) -> None:
        check_choices(
            (
                ("placement", self.placement, PLACEMENTS),
                ("throw", self.throw, THROWS),
                ("classifier", self.classifier, CLASSIFIERS),
                ("masks", self.masks, ("model", "truth")),
                ("picker", self.picker, PICKERS),
            )
        )
        check_length(self.minutes, self.items)
        if self.stream_pool < 0:
            raise ConfigError("stream_pool", f"must be >= 0, got {self.stream_pool}")
        check_grip("grip_n", self.grip_n, "2f85")
        if not 0 < self.speed_fraction <= 1:
            raise ConfigError("speed_fraction", f"must be in (0, 1], got {self.speed_fraction}")
        check_faults(self.faults, "pedestals", self.classifier)
        self.layout()


class PedestalsRun:
    """One episode's state: the station, what the robot remembers (its misses), the books."""

    def __init__(self, cfg: PedestalsRunConfig, model: Path | None, out_dir: Path | None,
                 progress=None):  # fmt: skip
        cfg.validate()
        self.cfg = cfg
        self.st = st = stations.build("pedestals", cfg.layout(), cfg.seed)
        self.d = st.scene.data
        self.t0 = float(self.d.time)
        self.log = EventLog(out_dir / "events.jsonl" if out_dir else None)
        self.ledger = Ledger(st, self.log, PedestalFlow(st))
        self.faults = Faults(cfg.faults, cfg.seed, self.log)
        self.faults.items(st.scene, float(self.d.time))
        self.eyes = Eyes(st, cfg.masks, cfg.classifier, model, cfg.vlm, SENSING_CAMERAS,
                         "pedestals", faults=self.faults)  # fmt: skip
        self.hand = robotiq_2f85()
        collect = next(b for b in st.scene.bins if b.name == "bin_collect")
        self.collect, self.collect_target = collect, bin_target(st, collect)
        # The throw bins by the label they take; a label with none goes to the collection bin.
        self.sites = {b.bin.value: b for b in st.scene.bins if b is not collect}
        self.targets = {k: bin_target(st, b) for k, b in self.sites.items()}
        robot = st.drive.unit.robot
        self.residual = load_residual(residual_path(robot)) if cfg.residual else TossResidual()
        self.stats = {"grasps_attempted": 0, "grasps_succeeded": 0, "released": 0, "dropped": 0,
                      "idle_s": 0.0, "unstable_after_release": 0}  # fmt: skip
        self.misses: list[np.ndarray] = []  # where grasps held nothing, as the robot saw it
        self.ledger.keep_up(progress)
        self.invariants = Invariants(self.st, self.ledger, self.log)
        self.invariants.keep_up()
        self.faults.keep_up(st)
        self.at_limit: bool | None = None  # watching from a release: did a joint reach a limit
        st.watchers.append(self._watch_limits)

    def _watch_limits(self) -> None:
        if self.at_limit is False:
            lim, q = self.st.drive.servo.limits, self.st.drive.state.q(self.d)
            near = (q < np.asarray(lim.q_min) + LIMIT_MARGIN_RAD) | (
                q > np.asarray(lim.q_max) - LIMIT_MARGIN_RAD)  # fmt: skip
            self.at_limit = bool(near.any())

    def _tries(self, p_W: np.ndarray) -> int:
        return sum(np.linalg.norm((m - p_W)[:2]) < SAME_ITEM_M for m in self.misses)

    def choose(self, seen):
        """The nearest object in full view that has not been tried too often and has a grasp,
        with that grasp; None if no object has one."""
        p_hand = self.st.drive.state.X_WG(self.d)[:3, 3]
        for k, target in enumerate(by_nearness(seen.objects, p_hand)):
            if self._tries(target.p_WO) >= self.cfg.max_tries:
                continue
            others = [o.p_W for o in seen.objects if o is not target.object]
            cons = GraspConstraints(support=self.eyes.settings.support,
                                    obstacles_W=np.vstack(others) if others else None)  # fmt: skip
            rng = np.random.default_rng([self.cfg.seed, k])
            got = plan(self.cfg.picker, target.object.p_W, self.hand, cons,
                       target.sample_points_W, rng=rng)  # fmt: skip
            if got.best is not None:
                return target, got.best
            self.log.add(self.d.time, "no_grasp", reason=got.reason)
        return None

    def step(self) -> bool:
        """Look, pick the chosen object and put it away, return to ready. False when the look
        finds nothing the arm can grasp."""
        seen = self.eyes.look()
        self.st.run(self.cfg.latency_s)
        for item in seen.items:
            if item >= 0:
                self.ledger.seen(item)
        self.log.add(self.d.time, "look", objects=len(seen.objects))
        chosen = self.choose(seen)
        if chosen is None:
            return False
        target, grasp = chosen
        k = next(i for i, o in enumerate(seen.objects) if o is target.object)
        item = seen.items[k]
        lot = self.ledger.lot_of(item) if item >= 0 else None
        self.stats["grasps_attempted"] += 1
        if lot is not None:
            lot.grasps += 1
        self.log.add(self.d.time, "reach", lot=lot_number(lot), label=target.bin.value)
        hands_over = self.cfg.placement == "toss" and self.cfg.throw == "arc"
        out = pick(self.st, grasp, self.hand, self.cfg.grip_n, self.cfg.lift_m, hold_s=0.0,
                   speed_fraction=self.cfg.speed_fraction, tool=PICK_TOOL, settle_s=0.02,
                   preshape_margin_m=PRESHAPE_MARGIN_M,
                   handoff_m=HANDOFF_M if hands_over else None)  # fmt: skip
        if not out.holds:
            self.log.add(self.d.time, "grasp_failed", lot=lot_number(lot),
                         reason=out.reason or "nothing held")  # fmt: skip
            self.st.drive.gripper.open(self.d)
            self.misses.append(target.p_WO)
            self.back_to_ready()
            return True
        self.stats["grasps_succeeded"] += 1
        sc = self.st.scene
        held_item = sc.item_of_body(self.st.drive.gripper.held_body(self.d))  # the books' only
        if held_item != item:
            item = held_item
            lot = self.ledger.lot_of(item) if item >= 0 else None
        self.log.add(self.d.time, "grasped", lot=lot_number(lot), label=target.object.kind,
                     bin=target.bin.value)  # fmt: skip
        self.at_limit = False  # from the throw's swing through its stop and the way back
        site, held_at_open, reason = self.put_away(item, target.bin.value, target.object.kind)
        if site is None or not held_at_open:
            self.log.add(self.d.time, "dropped", lot=lot_number(lot),
                         reason=reason or "slipped before the release")  # fmt: skip
            self.st.drive.gripper.open(self.d)
            self.stats["dropped"] += 1
            if lot is not None:
                self.ledger.dropped(lot)
        else:
            self.stats["released"] += 1
            self.log.add(self.d.time, "released", lot=lot_number(lot), target=site.name)
            if lot is not None:
                self.ledger.released(lot, site.name, target.bin.value)
        if self.cfg.stream_pool and self.st.all_empty():
            # The stream sets new items while the arm is away over the bins: they settle as it
            # comes back, and the look at ready finds them.
            self.log.add(self.d.time, "fed", items=self.st.refill())
            self.ledger.sync()
        self.back_to_ready(after_release=True)
        return True

    def put_away(self, item: int, label: str, kind: str | None):
        """Throw the held item into the bin of `label`, or place it into the collection bin
        (placing, a label with no throw bin, or no throw the arm can run from here): (the bin
        it was let go over, or None; whether the pads held it when they opened; why not)."""
        st, cfg = self.st, self.cfg
        held = None if item < 0 else item  # what the books can name, for the throw to watch
        body = None if held is None else int(st.scene.item_body[held])
        if cfg.placement == "toss" and label in self.sites:
            target = self.targets[label]
            if cfg.throw == "arc":
                plans = arcs_for(st, target, self.residual.ratio(kind), cfg.speed_fraction,
                                 ARC_GRID, THROW_LIMITS)  # fmt: skip
                res, used = arc_toss(st, held, plans, float(target.p_W[2]),
                                     THROW_LIMITS, watch_s=0.0, speed_fraction=cfg.speed_fraction,
                                     nearest_within=cfg.toss_slack, ride_out=False,
                                     back_to=np.asarray(st.layout.arm_ready, float))  # fmt: skip
            else:
                res, used = keyframe_toss(st, held, target, cfg.speed_fraction, THROW_LIMITS)
            if used is not None:
                return self.sites[label], res.held_at_open, res.reason
            reason = res.reason
            if cfg.throw == "arc" and not plans:
                reason = why_no_arcs(st, target, cfg.speed_fraction, ARC_GRID)
            self.log.add(self.d.time, "place_instead", reason=reason)
        res = place(st, body, self.collect_target, above_m=0.12, speed_fraction=cfg.speed_fraction)
        return (self.collect if res.placed else None), res.held_at_open, res.reason

    def restock(self) -> bool:
        """The station's stream sets new items on the emptied pedestals and they settle; False
        when none could be set (no pedestal empty, or the pool used up)."""
        n = self.st.refill()
        self.log.add(self.d.time, "restock", items=n)
        if n:
            self.st.run(0.5)
            self.ledger.sync()
        return n > 0

    def back_to_ready(self, after_release: bool = False) -> None:
        """To the ready pose, leaning back clear of the items in the cameras' views. After a
        release, an arm that cannot get there within READY_WITHIN_S, or meets a torque limit or
        (since the throw began) a position limit on the way, counts as unstable."""
        drive, d = self.st.drive, self.d
        t0, clipped0 = d.time, drive.servo.demand.clipped_s
        q, qd, qdd = start_state(drive, d)  # a throw hands over its arm still braking
        q_ready = np.asarray(self.st.layout.arm_ready, float)
        move = plan_joint_move(q, q_ready, drive.limits_for(q, q_ready), self.cfg.speed_fraction,
                               qd_start=qd, qdd_start=qdd)  # fmt: skip
        if move.ok:
            follow(self.st, move, settle_s=0.1)
        at_ready = bool(np.abs(drive.state.q(d) - q_ready).max() < 0.02)
        clipped = drive.servo.demand.clipped_s > clipped0
        slow = d.time - t0 > READY_WITHIN_S
        if after_release and (not at_ready or clipped or slow or self.at_limit):
            self.stats["unstable_after_release"] += 1
        self.at_limit = None
        self.log.add(d.time, "ready", reached=at_ready, seconds=round(d.time - t0, 3))

    def finish(self, wall_s: float) -> RunResult:
        """Let what is in the air come down, then close the books."""
        self.ledger.wait_for_landings()
        self.eyes.close()
        self.log.close()
        cfg, lots = self.cfg, self.ledger.lots
        throw = cfg.throw if cfg.placement == "toss" else None
        settings = {"placement": cfg.placement, "throw": throw, "classifier": cfg.classifier,
                    "picker": cfg.picker, "masks": cfg.masks, "seed": cfg.seed}  # fmt: skip
        held = self.stats["grasps_succeeded"]
        released, in_target = self.ledger.released_lots(), self.ledger.landed_in_target()
        extras = {
            "items_total": len(lots),
            "items_attempted": sum(lot.grasps > 0 for lot in lots),
            # S1 and S2 as DrakeSort counts them: held until the release, then in the target.
            "s1_retention": fraction(self.stats["released"], held),
            "s2_in_target": fraction(in_target, len(released)),
            "landing_error_m_median": median(self.ledger.landing_errors()),
            "unstable_after_release": self.stats["unstable_after_release"],
        }
        sim_s, demand = self.d.time - self.t0, self.st.drive.servo.demand
        summary = summarize("pedestals", settings, self.ledger, self.stats, sim_s, wall_s,
                            demand, extras)  # fmt: skip
        summary |= self.eyes.report() | self.invariants.report() | self.faults.report()
        return run_result(self.st, self.ledger, self.log.events, summary, self.t0,
                          STATE_OF_EVENT, "look")  # fmt: skip


def run(cfg: PedestalsRunConfig, model: Path | None = None, out_dir: Path | None = None,
        progress=None, video=None) -> RunResult:  # fmt: skip
    """One episode; `video` (a `Video`) records it; `progress(seconds)` as simulated time goes."""
    wall0 = time.perf_counter()
    r = PedestalsRun(cfg, model, out_dir, progress)
    if video is not None:
        r.st.watchers.append(lambda: video.step(r.st))
    end = r.t0 + 60.0 * cfg.minutes
    while r.d.time < end and (cfg.items is None or r.ledger.settled() < cfg.items):
        r.ledger.sync()
        if not r.step() and not (cfg.stream_pool and r.restock()):
            break
    return r.finish(time.perf_counter() - wall0)
