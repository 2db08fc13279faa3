"""The main job: the conveyor paper's station sorting, closed-loop, for a stretch of simulated time.

The state machine, each state logged as an event:
  look ×2 (Δt = 1 s) → belt speed → [look → choose → pick (meet the item where it will be) →
  look → toss | place → look …], choosing again from the same look after a miss, and waiting
  beside the belt when nothing can be met.
Perception is one overhead RGB-D frame: detector masks (or the simulator's), the chosen material
classifier, back-projection onto the calibrated belt plane. Tracks carry each item's own
velocity from consecutive looks, about two seconds apart: one as the arm lifts an item away,
one after its release, when the arm is away from the belt and hides nothing; a look costs
`latency_s` of simulated time before anything acts on it. The arm tosses from where its grasp
ended and picks again from where its toss ended: there is no home pose in the cycle. With the
arc throw (the default) it is not even brought to rest: the throw takes over the lift 4 cm up,
and after the release the look, its latency and the move to the next item begin as it brakes,
each move taking over the running plan (`stage.start_state`).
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
from wastesort.perceive.occlusion import MAX_OCCLUDED
from wastesort.perceive.tracking import BeltSpeed, Track, estimate_belt_speed
from wastesort.perceive.vlm import VlmSettings
from wastesort.skills.arc_throw import arc_toss, arcs_for
from wastesort.skills.pick import ToolMoves, follow, pick_moving, solve_in_branch
from wastesort.skills.place import place
from wastesort.skills.throw import at_ratio, bin_target, toss, toss_limits, tosses_for
from wastesort.stations.stage import start_state
from wastesort.toss.ballistics import ReleaseNoise
from wastesort.toss.residual import TossResidual, load_residual
from wastesort.world.config_file import station_layout

from .eyes import Eyes, Seen
from .faults import FaultRate, Faults, check_faults
from .invariants import Invariants
from .ledger import EventLog, Ledger, lot_number
from .report import RunResult, run_result, summarize
from .schedule import SCHEDULES, choose
from .settings import check_choices, check_grip, check_length

PLACEMENTS = ("toss", "place")
THROWS = ("line", "arc")  # the conveyor paper's move_L toss, or a release at a joint move's end
CLASSIFIERS = ("detector", "vlm", "oracle")
PICKERS = ("center", "gpd")
ITEM_VELOCITIES = ("belt", "own")
NEAR_A_MISS_M = 0.15  # a missed grasp may have pushed items this close to it
LIFT_M = 0.10  # how far the pick lifts the item before the release move


@dataclass(frozen=True)
class RunConfig:
    placement: str = "toss"
    minutes: float = 2.0  # simulated; the run stops at this or at `items`, whichever comes first
    items: int | None = None  # stop once this many lots have a fate
    belt_speed: float = 0.2
    feed_rate: float = 1.0  # items per second onto the belt: more than one arm can take
    classifier: str = "detector"
    masks: str = "model"  # model: the shipped detector's; truth: the simulator's
    picker: str = "center"
    schedule: str = "fifo"
    seed: int = 0
    residual: bool = True
    speed_fraction: float = 1.0  # of the UR5e's datasheet joint limits
    grip_n: float = 25.0  # the toss bench's 15 N was for swings at 64 % speed; these run at 100 %
    latency_s: float = 0.15  # simulated time from a look to acting on it
    window_x: tuple[float, float] = (-0.55, 0.35)  # where along the belt the arm picks, m
    max_tries: int = 2  # grasps per item before it is let pass
    # The longest the arm dwells over the item for the pads to grip it; it lifts as soon as
    # they do. From 2 cm wider than the grasp both pads touch 0.07–0.24 s after the command.
    close_s: float = 0.35
    preshape_margin_m: float | None = 0.02  # fingers wait this much wider than the grasp
    # The UR5e datasheet's typical TCP speed, 1 m/s, reached at 16 m/s²: a 10 cm line in 0.2 s.
    # Faster than 0.5 m/s at 8 m/s² by some 0.1 s a line, within the joint torques
    # (docs/design/motion.md).
    tool: ToolMoves = ToolMoves(1.0, 16.0, 400.0, 0.0)
    toss_slack: float | None = 0.01  # take the nearest toss start within this chance of a hit
    # What carries a track on between looks: the belt's speed (a median over many items), or
    # each item's own move between two looks, which a centre off by a cm in either skews.
    item_velocity: str = "belt"
    max_occluded: float = MAX_OCCLUDED  # share of an item's outline hidden; more: it waits a look
    vlm: VlmSettings = field(default_factory=VlmSettings)
    # A TOML or YAML file of conveyor layout fields (bins, belt, camera, ...), as `render` takes.
    layout_file: str | None = None
    throw: str = "arc"  # how a toss lets go: THROWS
    # With the arc: the throw takes over the lift once the tool is this far up (m), instead of
    # waiting for the lift to end; None waits. Other releases always wait.
    lift_handoff_m: float | None = 0.04
    faults: tuple[FaultRate, ...] = ()  # injected into the run (runs/faults.py)

    def layout(self):
        """The station's layout: defaults, then `layout_file`, then the belt speed and feed
        rate, which the run's own fields set (a file that sets them too is refused)."""
        path = None if self.layout_file is None else Path(self.layout_file)
        return station_layout("conveyor", path, belt_speed=self.belt_speed,
                              feed_rate=self.feed_rate)  # fmt: skip

    def validate(self) -> None:
        check_choices(
            (
                ("placement", self.placement, PLACEMENTS),
                ("throw", self.throw, THROWS),
                ("classifier", self.classifier, CLASSIFIERS),
                ("masks", self.masks, ("model", "truth")),
                ("picker", self.picker, PICKERS),
                ("schedule", self.schedule, SCHEDULES),
                ("item_velocity", self.item_velocity, ITEM_VELOCITIES),
            )
        )
        check_length(self.minutes, self.items)
        check_grip("grip_n", self.grip_n, "2f85")
        if not 0 < self.belt_speed <= 0.6:
            raise ConfigError("belt_speed", f"must be in (0, 0.6] m/s, got {self.belt_speed}")
        if not 0 <= self.max_occluded <= 1:
            raise ConfigError("max_occluded", f"must be in [0, 1], got {self.max_occluded}")
        if not 0 < self.speed_fraction <= 1:
            raise ConfigError("speed_fraction", f"must be in (0, 1], got {self.speed_fraction}")
        if not 0 <= self.feed_rate <= 10:
            raise ConfigError("feed_rate", f"must be in [0, 10] items a second, got "
                              f"{self.feed_rate}")  # fmt: skip
        if self.lift_handoff_m is not None and not 0 < self.lift_handoff_m <= LIFT_M:
            raise ConfigError("lift_handoff_m", f"must be in (0, {LIFT_M}] m, got "
                              f"{self.lift_handoff_m}")  # fmt: skip
        check_faults(self.faults, "conveyor", self.classifier)
        self.layout()  # a missing or bad layout file fails here, before a run starts


class ConveyorRun:
    """One episode's state: the station, what the robot knows (tracks, belt speed), the books."""

    def __init__(self, cfg: RunConfig, model: Path | None, out_dir: Path | None, progress=None):
        cfg.validate()
        self.cfg = cfg
        layout = cfg.layout()
        self.st = st = stations.build("conveyor", layout, cfg.seed)
        self.d = st.scene.data
        self.t0 = float(self.d.time)
        self.log = EventLog(out_dir / "events.jsonl" if out_dir else None)
        self.ledger = Ledger(st, self.log)
        self.faults = Faults(cfg.faults, cfg.seed, self.log)
        self.faults.items(st.scene, float(self.d.time))
        self.eyes = Eyes(st, cfg.masks, cfg.classifier, model, cfg.vlm, faults=self.faults)
        self.hand = robotiq_2f85()
        self.residual = load_residual() if cfg.residual else TossResidual()
        self.limits, self.noise = toss_limits(st), ReleaseNoise()
        self.sites = {b.bin.value: b for b in self.ledger.sorting_bins}
        self.targets = {name: bin_target(st, site) for name, site in self.sites.items()}
        self.tosses = (
            {name: tosses_for(st, t) for name, t in self.targets.items()}
            if cfg.placement == "toss" and cfg.throw == "line"
            else {}
        )
        # Tool down 0.3 m over the belt's near edge, upstream of the middle, arm clear of it.
        X = np.eye(4)
        X[:3, :3] = np.diag([1.0, -1.0, -1.0])
        X[:3, 3] = [-0.25, st.belt.y_center - st.belt.width / 2 - 0.05, st.belt.top_z + 0.3]
        ready = np.asarray(layout.arm_ready, float)
        ik = solve_in_branch(st.drive, X, ready, ready)
        self.q_watch = None if ik is None else ik.q
        self.stats = {"grasps_attempted": 0, "grasps_succeeded": 0, "released": 0, "dropped": 0,
                      "idle_s": 0.0}  # fmt: skip
        self.misses: list[Track] = []  # items a grasp missed, as tracked when it was tried
        self.belt = BeltSpeed()  # the belt's speed, as the robot estimates it
        self.prev: Seen | None = None
        self.ledger.keep_up(progress)
        self.invariants = Invariants(self.st, self.ledger, self.log)
        self.invariants.keep_up()
        self.faults.keep_up(st, belt_estimate=lambda: self.speed)

    @property
    def speed(self) -> float:
        return self.belt.speed

    def look(self) -> Seen:
        """A look, its tracks given velocities from the previous look, the belt speed refined:
        one item seen twice over a second moves 0.2 m, so a centre off by a few mm in one view
        skews one sample; the median of the recent samples is the estimate."""
        return self._take(self.prev, self.eyes.look())

    def _take(self, prev: Seen | None, now: Seen) -> Seen:
        # Items on the belt only: one in the hand moves at the arm's speed.
        top = self.st.belt.top_z + 0.12
        now.tracks, changed = self.belt.refine([] if prev is None else prev.tracks, now.tracks,
                                               top)  # fmt: skip
        if changed is not None:
            self.log.add(self.d.time, "belt_speed", speed=round(changed.speed, 4),
                         pairs=changed.pairs, changed=True)  # fmt: skip
        if self.cfg.item_velocity == "belt":
            now.tracks = [replace(t, v_W=None) for t in now.tracks]
        self.prev = now
        for item in now.items:
            if item >= 0:
                self.ledger.seen(item)
        return now

    def estimate_belt_speed(self) -> Seen:
        """The paper's: the same items in two looks 1 s apart (again, until two looks share an
        item). Returns the second look."""
        # Items dropped as the run starts roll for a couple of seconds; the belt is measured
        # on what rides it.
        self.st.run(max(0.0, self.t0 + 2.0 - self.d.time))
        est = None
        while est is None and self.d.time < self.t0 + 30.0:  # until two looks share an item
            first = self.look()
            self.st.run(1.0)
            now = self.eyes.look()
            est = estimate_belt_speed(
                np.array([t.p_W for t in first.tracks]).reshape(-1, 3),
                np.array([t.p_W for t in now.tracks]).reshape(-1, 3),
                now.t - first.t,
            )
        self.belt.start(est.speed if est is not None else 0.0)
        self.log.add(self.d.time, "belt_speed", speed=round(self.speed, 4),
                     pairs=est.pairs if est else 0)  # fmt: skip
        return self._take(first, now)

    def candidates(self, now: Seen, fresh_misses=()) -> tuple[list[int], list]:
        """Tracks worth a grasp, and the best grasp on each: items of a bin the station has,
        not tried too often, in full view, with a grasp the planner finds; items of other bins
        ride on to the end of the line, as on a real one. Items near a miss made since `now` was
        seen are left for the next look: the fingers may have pushed them off their tracks."""
        cfg, t = self.cfg, self.d.time
        self.misses = [m for m in self.misses if t - m.t_seen < 20.0]  # long gone by now
        # The robot's own memory of its misses, by where each missed item should be now.
        missed_now = [m.at(t, self.speed)[:2] for m in self.misses]
        fresh_now = [m.at(t, self.speed)[:2] for m in fresh_misses]
        usable, grasps = [], []
        for k, (tr, o) in enumerate(zip(now.tracks, now.objects)):
            p = tr.at(t, self.speed)[:2]
            tried = sum(np.linalg.norm(q - p) < 0.08 for q in missed_now)
            pushed = any(np.linalg.norm(q - p) < NEAR_A_MISS_M for q in fresh_now)
            hidden = o.occluded > cfg.max_occluded  # its centre is the visible part's
            if tr.label not in self.sites or tried >= cfg.max_tries or pushed or hidden:
                continue
            others = [x.p_W for x in now.objects if x is not o]
            cons = GraspConstraints(support=self.eyes.settings.support,
                                    obstacles_W=np.vstack(others) if others else None,
                                    viewpoint_W=self.eyes.p_W_eye)  # fmt: skip
            g = plan(cfg.picker, o.p_W, self.hand, cons, o.p_W, rng=np.random.default_rng(k))
            if g.best is not None:
                usable.append(k)
                grasps.append(g.best)
        return usable, grasps

    def stand_aside(self) -> None:
        """To the watch pose, beside the belt: an arm left over the belt after a missed grasp
        hides the items under it from the overhead camera, look after look."""
        drive, d = self.st.drive, self.d
        q, qd, qdd = start_state(drive, d)
        if self.q_watch is None or np.abs(q - self.q_watch).max() < 0.05:
            return
        limits = drive.limits_for(q, self.q_watch)
        move = plan_joint_move(q, self.q_watch, limits, self.cfg.speed_fraction,
                               qd_start=qd, qdd_start=qdd)  # fmt: skip
        if move.ok:
            follow(self.st, move, settle_s=0.0)

    def _watch_the_close(self, item: int, track: Track, e: np.ndarray, lot, width: float):
        """A watcher that logs the close command as it goes out, with where the item really is
        against where the robot predicted it (ground truth, where the item is known): the
        intercept's aim error, and the offset from where the item was seen that a fixed-offset
        method (the paper's) would have had to guess. And what a miss may come of: the item's
        whole extent across the pads against the grasp's planned `width`, and whether a pad
        already touches it as the fingers start to close (it came down on the item)."""
        g, sc = self.st.drive.gripper, self.st.scene
        logged = False

        def watch():
            nonlocal logged
            if logged or not g.closing:
                return
            t, books, logged = float(sc.data.time), {}, True
            if item >= 0:
                p = sc.p_W(item)
                R_WT = self.st.drive.state.X_WG(sc.data)[:3, :3]
                closing_W = R_WT @ np.asarray(self.hand.closing_in_tcp)
                _, _, on_left, on_right = g.pad_forces(sc.data)
                books = {
                    "belt_speed": round(self.speed, 4),
                    "lead_s": round(t - track.t_seen, 3),
                    "needed_offset_m": round(float((p - track.p_W) @ e), 4),
                    "aim_error_m": round(float((p - track.at(t, self.speed)) @ e), 4),
                    "planned_width_m": round(width, 4),
                    "true_width_m": round(float(np.ptp(sc.item_vertices_W(item) @ closing_W)), 4),
                    "pad_on_item": bool(sc.item_body[item] in on_left | on_right),
                }
            self.log.add(t, "close", lot=lot_number(lot), **books)

        self.st.watchers.append(watch)
        return watch

    def step(self, now: Seen) -> Seen:
        """Act on a look: pick and release one item, or idle a moment; then look again. After
        a miss the look still tells where the other items are (they ride at the belt's speed),
        so the arm goes straight for the next one from where it is, without standing aside to
        look again."""
        cfg, st = self.cfg, self.st
        st.run(cfg.latency_s)
        fresh_misses = []
        while True:
            usable, grasps = self.candidates(now, fresh_misses)
            tracks = [now.tracks[k] for k in usable]
            pick_s = 1.2 * (1 + self.speed)  # down, close, lift (~1.1 s), with a margin
            choice = choose(st, self.hand, tracks, grasps, self.speed, cfg.window_x, pick_s,
                            cfg.schedule, cfg.speed_fraction) if tracks else None  # fmt: skip
            if choice is None:
                self.log.add(self.d.time, "idle", tracks=len(tracks))
                self.stand_aside()
                st.run(0.25)
                self.stats["idle_s"] += 0.25
                break
            if self.cycle(now, usable[choice.index], grasps[choice.index], choice):
                break
            fresh_misses.append(now.tracks[usable[choice.index]])
        return self.look()

    def cycle(self, now: Seen, k: int, grasp, choice) -> bool:
        """Pick the chosen item where it will be, then toss or place it. False if the grasp
        held nothing."""
        cfg, st, d, log, stats = self.cfg, self.st, self.d, self.log, self.stats
        track, item = now.tracks[k], now.items[k]
        lot = self.ledger.lot_of(item) if item >= 0 else None
        if choice.wait_s > 0:
            log.add(d.time, "wait", seconds=round(choice.wait_s, 3))
            stats["idle_s"] += choice.wait_s
            st.run(choice.wait_s)
        v = track.v_W if track.v_W is not None else np.array([self.speed, 0.0, 0.0])
        v_along = float(np.linalg.norm(v[:2]))
        e = v / v_along if v_along > 1e-3 else np.array([1.0, 0.0, 0.0])
        # How far the track's prediction is from the item now: ground truth, for the log only.
        p_true = st.scene.p_W(item) if item >= 0 else None
        err = (
            None if p_true is None else np.linalg.norm((track.at(d.time, self.speed) - p_true)[:2])
        )
        log.add(d.time, "reach", lot=lot_number(lot),
                p_meet=[round(float(x), 3) for x in choice.p_meet_W],
                track_error_m=None if err is None else round(float(err), 4))  # fmt: skip
        stats["grasps_attempted"] += 1
        if lot is not None:
            lot.grasps += 1
        watch_close = self._watch_the_close(item, track, e, lot, grasp.width)
        out = pick_moving(st, grasp, self.hand, track.t_seen, v_along, e, cfg.grip_n,
                          lift_m=LIFT_M, close_s=cfg.close_s, speed_fraction=cfg.speed_fraction,
                          preshape_margin_m=cfg.preshape_margin_m, tool=cfg.tool,
                          handoff_m=self._handoff_m())  # fmt: skip
        st.watchers.remove(watch_close)
        # The robot decides from its gripper's reading (both pads pressing, the fingers short
        # of meeting). The books follow what the pads hold in truth, which may be a neighbour of
        # the item aimed at, or nothing the books know.
        held_item = st.scene.item_of_body(st.drive.gripper.held_body(d))
        if out.holds and held_item >= 0 and held_item != item:
            log.add(d.time, "grasped_other", lot=lot_number(lot))
            item, lot = held_item, self.ledger.lot_of(held_item)
        if out.holds and (held_item < 0 or lot is None):  # the books watch nothing it throws
            log.add(d.time, "holds_unknown", lot=lot_number(lot))
            item, lot = None, None
        if not out.holds:  # empty pads, or pressing on each other
            _, _, left, right = st.drive.gripper.pad_forces(d)
            touched = sorted(st.scene.item_of_body(b) for b in left | right)
            log.add(d.time, "grasp_failed", lot=lot_number(lot),
                    reason=out.reason or "nothing held", touched=touched,
                    gap=round(st.drive.gripper.gap(d), 4))  # fmt: skip
            st.drive.gripper.open(d)
            self.misses.append(track)
            return False
        stats["grasps_succeeded"] += 1
        bin_name, kind = track.label, now.objects[k].kind
        log.add(d.time, "grasped", lot=lot_number(lot), label=kind, bin=bin_name)
        self.look()  # the arm is up and leaving: the look before the one after the release
        site, target = self.sites[bin_name], self.targets[bin_name]
        ran, reason = False, ""
        if cfg.placement == "toss":
            rim_z, ratio = float(target.p_W[2]), self.residual.ratio(kind)

            def throw(plans):
                return toss(
                    st, item, plans, rim_z, limits=self.limits, watch_s=0.0,
                    speed_fraction=cfg.speed_fraction, nearest_within=cfg.toss_slack,
                )  # fmt: skip

            if cfg.throw == "arc":
                res, used = arc_toss(
                    st, item, arcs_for(st, target, ratio, cfg.speed_fraction), rim_z,
                    self.limits, watch_s=0.0, speed_fraction=cfg.speed_fraction,
                    nearest_within=cfg.toss_slack, ride_out=False,
                )  # fmt: skip
            else:
                res, used = throw(
                    at_ratio(self.tosses[bin_name], target, self.limits, self.noise, ratio)
                )
                if used is None:  # a kind that flies short may need other lines: search once
                    res, used = throw(tosses_for(st, target, ratio))
            ran, held_at_open, reason = used is not None, res.held_at_open, res.reason
        if not ran:  # placing, or no toss fits from where the grasp ended: put it in instead
            if cfg.placement == "toss":
                log.add(d.time, "place_instead", lot=lot_number(lot), reason=reason)
            # Dropped from above the belt's height: a joint move down to the rim from the belt
            # swings the hand through the belt's edge.
            above = st.belt.top_z + 0.1 - float(target.p_W[2])
            body = None if item is None else st.scene.item_body[item]
            res = place(st, body, target, above, speed_fraction=cfg.speed_fraction)
            ran, held_at_open, reason = res.placed, res.held_at_open, res.reason
        if not ran or not held_at_open:  # no toss it could run, or it slipped out on the way
            log.add(d.time, "dropped", lot=lot_number(lot),
                    reason=reason or "slipped before the release")  # fmt: skip
            st.drive.gripper.open(d)
            stats["dropped"] += 1
            if lot is not None:
                self.ledger.dropped(lot)
            return True
        stats["released"] += 1
        log.add(d.time, "released", lot=lot_number(lot), target=site.name)
        if lot is not None:
            self.ledger.released(lot, site.name, bin_name)
        return True

    def _handoff_m(self) -> float | None:
        """How far the lift goes before the throw takes over: only the arc starts from a
        moving arm."""
        arc = self.cfg.placement == "toss" and self.cfg.throw == "arc"
        return self.cfg.lift_handoff_m if arc else None

    def finish(self, wall_s: float) -> RunResult:
        """Let what is in the air come down, then close the books."""
        self.ledger.wait_for_landings()
        self.eyes.close()
        self.log.close()
        cfg = self.cfg
        settings = {
            "placement": cfg.placement,
            "seed": cfg.seed,
            "masks": cfg.masks,
            "classifier": cfg.classifier,
            "picker": cfg.picker,
            "schedule": cfg.schedule,
            "belt_speed": cfg.belt_speed,
            "belt_speed_estimate": round(self.speed, 4),
        }
        # Ground truth: the belt ran below 80 % of its command this long (should be 0).
        belt = {"belt_slow_seconds": round(self.ledger.belt_slow_s, 2)}
        sim_s, demand = self.d.time - self.t0, self.st.drive.servo.demand
        summary = summarize("conveyor", settings, self.ledger, self.stats, sim_s, wall_s, demand,
                            belt)  # fmt: skip
        summary["pad_on_item_at_close"] = sum(
            e.get("pad_on_item", False) for e in self.log.events if e["event"] == "close"
        )
        summary |= self.eyes.report() | self.invariants.report() | self.faults.report()
        return run_result(self.st, self.ledger, self.log.events, summary, self.t0)


def run(cfg: RunConfig, model: Path | None = None, out_dir: Path | None = None,
        progress=None, video=None) -> RunResult:  # fmt: skip
    """One episode; `video` (a `Video`) records it; `progress(seconds)` as simulated time goes."""
    wall0 = time.perf_counter()
    r = ConveyorRun(cfg, model, out_dir, progress)
    if video is not None:
        r.st.watchers.append(lambda: video.step(r.st))
    end = r.t0 + 60.0 * cfg.minutes
    now = r.estimate_belt_speed()
    while True:
        r.ledger.sync()
        if r.d.time >= end or (cfg.items is not None and r.ledger.settled() >= cfg.items):
            break
        now = r.step(now)
    return r.finish(time.perf_counter() - wall0)
