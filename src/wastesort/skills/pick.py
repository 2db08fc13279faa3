"""Picking up a planned grasp with a station's arm: pre-grasp, straight-in approach, close to a
force, lift. The motions are the motion package's (IK, ruckig joint moves, move_L lines), run
on the simulated arm, so a grasp succeeds or fails for physical reasons.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wastesort.grasp.candidate import Grasp
from wastesort.grasp.hand import HandGeometry
from wastesort.motion.cartesian import carried, line_in_joint_space, plan_line
from wastesort.motion.trajectory import PlanResult, plan_joint_move
from wastesort.stations.stage import run_for, run_until, start_state

UNREACHABLE = "pre-grasp pose unreachable"
NO_MEETING = "no time found to meet the item: it moves away faster than the arm closes in"
PRE_GRASP_M = 0.10  # back along the approach, where the straight-in move starts
# The 2F-85 goes from open to a preshape within 1 mm in 0.27–0.36 s. The fingers start that late
# in the move to the item, not as it begins: an item just thrown may still be between them (a
# box 84 mm wide, caught again 0.16 s after its release, never left the hand: seed 7017).
PRESHAPE_LEAD_S = 0.35
FOREARM_CLIMB_M = 0.2  # how far above the elbow the wrist may stand
SPEED_FRACTION = 0.64  # of the arm's limits for free moves (the conveyor paper's choice)
# The lift from a moving item waits for each pad to press this share of the grip force. After a
# fixed dwell some lifts began before the pads reached the item (both touch 0.07–0.24 s after
# the close command); waiting held 393 of 426 grasps against 391 of 435
# (docs/design/conveyor_run.md).
GRIP_READY = 0.5


@dataclass(frozen=True)
class ToolMoves:
    """How the tool moves in its straight lines at the item: down, dwell, lift; and how long the
    arm holds still after the lift before it goes on."""

    v_max: float = 0.25  # m/s
    a_max: float = 1.5
    j_max: float = 15.0
    settle_s: float = 0.3


@dataclass(frozen=True)
class PickOutcome:
    reached: bool
    held_body: int | None  # what both pads hold after the lift: the simulator's, for the books
    reason: str = ""
    holds: bool = False  # what the gripper senses after the lift: the robot decides on this


def follow(station, plan: PlanResult, settle_s: float = 0.2) -> None:
    """Track the plan to its end, then `settle_s` more holding its last point."""
    station.drive.servo.follow(plan.trajectory, station.scene.data.time)
    run_for(station, plan.trajectory.duration + settle_s)


def flipped(X_WG: np.ndarray) -> np.ndarray:
    """The same parallel grasp with the fingers swapped: a half turn about the approach."""
    X = X_WG.copy()
    X[:3, :2] *= -1
    return X


def _line(station, p_goal_W: np.ndarray, speeds=(0.25, 0.12, 0.06), a_max=1.5, j_max=15.0
          ) -> PlanResult:  # fmt: skip
    """move_L to p_goal_W at the first tool speed whose joint motion stays within the limits
    (near a wrist singularity a line needs fast joints unless the tool slows down)."""
    drive, d = station.drive, station.scene.data
    X = drive.state.X_WG(d)
    for v in speeds:
        line = plan_line(X[:3, 3], p_goal_W, X[:3, :3], X[:3, :3], v_max=v, a_max=a_max,
                         j_max=j_max)  # fmt: skip
        plan = line_in_joint_space(drive.ik, line, drive.state.q(d))
        if plan.ok:
            break
    return plan


def same_branch(drive, q: np.ndarray, q_ref) -> bool:
    """Shoulder and elbow (joints 1 and 2) bent the way they are in q_ref, and the forearm not
    climbing steeply from the elbow to the wrist. From where a toss ended, IK can settle in the
    elbow-down branch, which sweeps the upper arm through the belt; or, for items near the base,
    fold the arm with its elbow out over the belt at the items' height and the wrist 0.4 m above
    it (poses that reach down to the belt keep the two within 0.1 m of a level)."""
    if drive.unit.robot != "ur5e":  # the rule is the UR5e's branches; others keep IK's seed
        return True
    q_ref = np.asarray(q_ref, float)
    if not np.all(np.sign(q[1:3]) == np.sign(q_ref[1:3])):
        return False
    p_elbow, p_wrist = drive.ik.joint_anchors_W(q)[2:4]
    return bool(p_wrist[2] - p_elbow[2] <= FOREARM_CLIMB_M)


def solve_in_branch(drive, X: np.ndarray, q0: np.ndarray, q_ref=None):
    """IK from q0, and from q_ref if that fails or leaves q_ref's branch; None if neither."""
    seeds = [q0] if q_ref is None else [q0, np.asarray(q_ref, float)]
    for seed in seeds:
        ik = drive.ik.solve(X, seed)
        if ik.ok and (q_ref is None or same_branch(drive, ik.q, q_ref)):
            return ik
    return None


def pre_grasp(drive, hand: HandGeometry, X_WG: np.ndarray, q0: np.ndarray, q_ref=None):
    """(X_WT at the grasp, IK at the pre-grasp) for the finger order whose wrist turns less of
    the two equivalent ones; None if neither pre-grasp is reachable (in q_ref's branch)."""
    best = None
    for X in (hand.X_WT(X_WG), hand.X_WT(flipped(X_WG))):
        X_pre = X.copy()
        X_pre[:3, 3] -= X[:3, 2] * PRE_GRASP_M
        ik = solve_in_branch(drive, X_pre, q0, q_ref)
        if ik is not None and (
            best is None or np.abs(ik.q - q0).sum() < np.abs(best[1].q - q0).sum()
        ):
            best = (X, ik)
    return best


def pick(
    station,
    grasp: Grasp,
    hand: HandGeometry,
    force_n: float = 3.0,
    lift_m: float = 0.10,
    hold_s: float = 2.0,
    speed_fraction: float = SPEED_FRACTION,
    tool: ToolMoves | None = None,
    close_s: float = 0.8,
    settle_s: float = 0.2,
    preshape_margin_m: float | None = None,
    handoff_m: float | None = None,
) -> PickOutcome:
    """Pick a resting item: joint move to the pre-grasp, straight in, close, lift `lift_m`, and
    hold `hold_s` (a slipping item shows in the gripper's reading). With `tool` the moves
    in and up go at its speeds and the lift starts as soon as the pads grip (at most `close_s`);
    without, at the slowest speeds `_line` tries first and after the full `close_s`. With
    `preshape_margin_m` the fingers close to the grasp's width plus that margin on the way in,
    so that closing on the item takes a fraction of a full stroke. With `handoff_m` it returns
    once the lift has raised the tool that far, the arm still lifting, as `pick_moving` does."""
    drive, d = station.drive, station.scene.data
    q0 = drive.state.q(d)
    best = pre_grasp(drive, hand, grasp.X_WG, q0)
    if best is None:
        return PickOutcome(False, None, UNREACHABLE)
    X, ik = best
    move = plan_joint_move(q0, ik.q, drive.limits_for(q0, ik.q), speed_fraction)
    if not move.ok:
        return PickOutcome(False, None, move.reason)
    follow(station, move, settle_s)
    line = {} if tool is None else {"speeds": (tool.v_max, tool.v_max / 2, tool.v_max / 4),
                                    "a_max": tool.a_max, "j_max": tool.j_max}  # fmt: skip
    approach = _line(station, X[:3, 3], **line)
    if not approach.ok:
        return PickOutcome(False, None, approach.reason)
    if preshape_margin_m is not None:
        drive.gripper.preshape(d, 1.0 - (grasp.width + preshape_margin_m) / hand.max_stroke)
    follow(station, approach, settle_s)
    drive.gripper.close(force_n)
    if tool is None:
        run_for(station, close_s)
    else:
        run_until(station, lambda: drive.gripper.holds(d, GRIP_READY * force_n), close_s)
    z_grasp = drive.ik.fk(drive.state.q(d))[2, 3]  # in the frame _time_risen reads
    lift = _line(station, drive.state.X_WG(d)[:3, 3] + [0.0, 0.0, lift_m], **line)
    if not lift.ok:
        return PickOutcome(True, None, lift.reason)
    if handoff_m is None:
        follow(station, lift, settle_s)
        run_for(station, hold_s)
    else:
        drive.servo.follow(lift.trajectory, d.time)
        run_for(station, _time_risen(drive, lift.trajectory, z_grasp + handoff_m))
    return _outcome(drive, d)


def pick_moving(
    station,
    grasp: Grasp,
    hand: HandGeometry,
    t_seen: float,
    v_belt: float,
    along_W=(1.0, 0.0, 0.0),
    force_n: float = 15.0,
    lift_m: float = 0.10,
    close_s: float = 0.8,
    speed_fraction: float = SPEED_FRACTION,
    preshape_margin_m: float | None = None,
    tool: ToolMoves = ToolMoves(),
    handoff_m: float | None = None,
) -> PickOutcome:
    """Pick an item that rides the belt: `grasp` was planned on it as seen at `t_seen`. The arm
    meets it at the pre-grasp, arriving with the belt's velocity (the meeting time found by
    iteration on the joint move's duration), then goes down, closes and lifts in the
    frame the belt carries, braking that frame to rest during the lift. It lifts once the pads
    grip (`GRIP_READY`), or after `close_s` if they never do. With
    `preshape_margin_m` the fingers close to the grasp's width plus that margin late on the way, so
    that `close_s` can be a fraction of a full stroke's time. With `handoff_m` it returns once
    the lift has raised the tool that far, the arm still lifting: the next move takes over
    from there (`stage.start_state`)."""
    drive, d = station.drive, station.scene.data
    e = np.asarray(along_W, float)
    q0, qd0, qdd0 = start_state(drive, d)  # from a moving arm, the move takes over its plan
    # The meeting time: each try plans the move to where the item will be at t_meet, stretched
    # to arrive no sooner. t_meet only grows, so a move whose time jumps with the grasp's pose
    # (the wrist's two finger orders) cannot make it oscillate and arrive off time.
    t_meet, plan = d.time, None
    for _ in range(8):
        X_WG = grasp.X_WG.copy()
        X_WG[:3, 3] += e * v_belt * (t_meet - t_seen)
        best = pre_grasp(drive, hand, X_WG, q0, station.layout.arm_ready)
        if best is None:
            return PickOutcome(False, None, UNREACHABLE)
        X, ik = best
        down = _carried_line(
            drive, X[:3, 3] - X[:3, 2] * PRE_GRASP_M, X[:3, 3], X[:3, :3], e, v_belt, ik.q, tool
        )
        if not down.ok:
            return PickOutcome(False, None, down.reason)
        q_pre, qd_pre = down.trajectory.at(0.0)[:2]
        plan = plan_joint_move(q0, q_pre, drive.limits_for(q0, q_pre), speed_fraction, qd_start=qd0,
                               qd_goal=qd_pre, min_duration=t_meet - d.time,
                               qdd_start=qdd0)  # fmt: skip
        if not plan.ok:
            return PickOutcome(False, None, plan.reason)
        t_next = d.time + plan.trajectory.duration
        if t_next - t_meet < 2e-3:
            break
        t_meet = t_next
    else:
        return PickOutcome(False, None, NO_MEETING)
    drive.servo.follow(plan.trajectory, d.time)
    t_move = plan.trajectory.duration
    if preshape_margin_m is not None:
        run_for(station, max(0.0, t_move - PRESHAPE_LEAD_S))
        drive.gripper.preshape(d, 1.0 - (grasp.width + preshape_margin_m) / hand.max_stroke)
        t_move = min(t_move, PRESHAPE_LEAD_S)
    run_for(station, t_move)
    follow(station, down, settle_s=0.0)
    return _close_and_lift(station, force_n, lift_m, close_s, e, v_belt, tool, handoff_m)


def _carried_line(
    drive, p0_W, p1_W, R_W, e_W, v_belt: float, q_start, tool: ToolMoves, seconds=None
) -> PlanResult:
    """move_L from p0_W to p1_W in the frame the belt carries, in joint space from q_start; at
    half the tool's speed where the full one needs a joint beyond its limit (near the base, the
    wrist turns fast for a small tool move)."""
    for k in (1.0, 0.5):
        v, a, j = k * tool.v_max, k * tool.a_max, k * tool.j_max
        line = plan_line(p0_W, p1_W, R_W, R_W, v_max=v, a_max=a, j_max=j)
        plan = line_in_joint_space(drive.ik, carried(line, e_W, v_belt, seconds), q_start)
        if plan.ok:
            break
    return plan


def _close_and_lift(
    station, force_n, lift_m, close_s, e_W, v_belt, tool, handoff_m=None
) -> PickOutcome:
    """Close while keeping station over the item until the pads grip it (at most `close_s`),
    then lift while braking to rest (or until the tool is `handoff_m` up)."""
    drive, d = station.drive, station.scene.data
    q = (
        drive.servo.trajectory.at(drive.servo.trajectory.duration)[0]
        if drive.servo.busy
        else drive.state.q(d)
    )
    X = drive.ik.fk(q)
    dwell = _carried_line(drive, X[:3, 3], X[:3, 3], X[:3, :3], e_W, v_belt, q, tool, close_s)
    if not dwell.ok:
        return PickOutcome(True, None, dwell.reason)
    drive.gripper.close(force_n)
    drive.servo.follow(dwell.trajectory, d.time)
    gripped = run_until(station, lambda: drive.gripper.holds(d, GRIP_READY * force_n), close_s)
    # The lift starts from the dwell where it was cut: both move with the belt there.
    q = dwell.trajectory.at(gripped)[0]
    X = drive.ik.fk(q)
    p_up = X[:3, 3] + [0, 0, lift_m]
    lift = _carried_line(drive, X[:3, 3], p_up, X[:3, :3], e_W, v_belt, q, tool, 0)
    if not lift.ok:
        return PickOutcome(True, None, lift.reason)
    if handoff_m is None:
        follow(station, lift, settle_s=tool.settle_s)
    else:
        drive.servo.follow(lift.trajectory, d.time)
        run_for(station, _time_risen(drive, lift.trajectory, X[2, 3] + handoff_m))
    return _outcome(drive, d)


def _outcome(drive, d) -> PickOutcome:
    """A pick that reached its item: what the gripper senses, and what it holds in truth."""
    return PickOutcome(True, drive.gripper.held_body(d), holds=drive.gripper.holds(d))


def _time_risen(drive, trajectory, z_W: float, dt: float = 0.01) -> float:
    """The first time, on a 10 ms grid, at which `trajectory` has the tool at or above z_W."""
    for t in np.arange(0.0, trajectory.duration, dt):
        if drive.ik.fk(trajectory.at(t)[0])[2, 3] >= z_W:
            return float(t)
    return trajectory.duration
