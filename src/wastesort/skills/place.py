"""Pick-and-place's second half: carry the held item over a bin, open, and let it drop in.

The baseline the conveyor paper compares tossing with. The bins stand beyond the arm's reach
for a point over their centre (0.85 m out, the TCP pointing down 0.1 m above the rim), so the
drop point is the farthest point over the opening, on the line from the base to the bin's
centre, that IK reaches.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from wastesort.motion.ik import HeldBox
from wastesort.motion.trajectory import PlanResult, plan_joint_move
from wastesort.stations.stage import run_for, start_state
from wastesort.toss.release import BinTarget

from .pick import SPEED_FRACTION, follow, solve_in_branch
from .throw import CLOSING_IN_TCP, base_turned, toss_rotations, touches_pads


@dataclass(frozen=True)
class PlaceOutcome:
    placed: bool  # the arm got over the bin and opened
    reason: str = ""
    held_at_open: bool = False  # the pads still held the item when the open command went out


def ready_facing(station, p_W) -> np.ndarray:
    """The arm's ready pose turned on its base to face p_W."""
    q_ready = np.asarray(station.layout.arm_ready, float)
    base = station.drive.p_W_base[:2]
    p_ready = station.drive.ik.fk(q_ready)[:2, 3] - base
    p_to = np.asarray(p_W, float)[:2] - base
    turned = q_ready.copy()
    turned[0] += np.arctan2(p_to[1], p_to[0]) - np.arctan2(p_ready[1], p_ready[0])
    return turned


# An opening this much longer one way than the other has a long side to drop along; nearer
# square (the conveyor's bins, 1.3), the heading that turns the wrist least serves.
OBLONG = 1.5


def long_side(target: BinTarget) -> np.ndarray | None:
    """The level unit vector along the longer side of `target`'s opening in W, or None if the
    opening is about square."""
    hx, hy = target.half_opening
    if max(hx, hy) < OBLONG * min(hx, hy):
        return None
    yaw = target.yaw + (0.0 if hx >= hy else np.pi / 2)
    return np.array([np.cos(yaw), np.sin(yaw), 0.0])


def drop_pose(station, target: BinTarget, above_m: float, q0: np.ndarray):
    """(joints, X_WT) of the drop pose over `target`'s opening, or None if none is reachable:
    tool down, closing axis across or along the line from the base (whichever turns the wrist
    least), or across the opening's long side where it has one; as far out as IK reaches."""
    drive = station.drive
    p_c = np.asarray(target.p_W, float)
    out = (p_c[:2] - drive.p_W_base[:2]) / np.linalg.norm(p_c[:2] - drive.p_W_base[:2])
    X_now = drive.ik.fk(q0)
    R_ref = base_turned(X_now[:3, :3], X_now[:3, 3], p_c, drive.p_W_base)
    headings = toss_rotations(np.array([out[0], out[1], 0.0]), R_ref, CLOSING_IN_TCP)
    long_W = long_side(target)
    if long_W is not None:
        # What a parallel grasp holds is longest across the closing axis: laid along the
        # opening's long side, not across its short one (a box 0.2 m long came to rest on the
        # rims of a bin 0.19 m across, seed 9301).
        headings = [R for R in toss_rotations(long_W, R_ref, CLOSING_IN_TCP)
                    if abs(long_W @ R @ CLOSING_IN_TCP) < 0.5]  # fmt: skip
    # IK seeded from the ready pose turned on its base to face the bin finds what a seed on the
    # belt's side misses.
    turned = ready_facing(station, p_c)
    inset = min(target.half_opening) * 0.9
    for back in np.linspace(0.0, inset, 6):  # from over the centre toward the near rim
        for R_WT in headings:
            X = np.eye(4)
            X[:3, :3] = R_WT
            X[:3, 3] = [*(p_c[:2] - back * out), p_c[2] + above_m]
            ik = solve_in_branch(drive, X, q0, turned)
            if ik is not None:
                return ik.q, X
    return None


def place(
    station,
    body: int | None,
    target: BinTarget,
    above_m: float = 0.12,
    open_s: float = 0.25,
    speed_fraction: float = SPEED_FRACTION,
    held: HeldBox | None = None,
) -> PlaceOutcome:
    """Move the held item over `target`, open, and wait `open_s` for the pads to let go. From a
    moving arm (a lift handed on to a throw that found no plan) the move takes over its plan.
    `body` (the simulator's, for the books) says whether the pads still held it at the open;
    None where the books cannot name it, and the gripper's reading says instead. `held`, the
    item's box in the TCP's frame where the robot knows it, is kept off the parts the arm
    carries on the way."""
    drive, d = station.drive, station.scene.data
    q0, qd0, qdd0 = start_state(drive, d)
    pose = drop_pose(station, target, above_m, q0)
    if pose is None:
        return PlaceOutcome(False, "no reachable drop point over the bin")
    # The straight way would press the wrist into the gripper, and the servo would push on at
    # its torque limit (seed 7005): go round by the ready pose facing the bin; a held item
    # hanging below the hand met a bin's wall the hand cleared (seed 9307): rise first. From the
    # floor to the bins on a robot's back, every one of those swept the held item through the
    # chassis or another bin (seed 9311): rise, cross over the bin, and come down onto it.
    vias = itertools.chain([[]], _rises(drive, q0), [[ready_facing(station, target.p_W)]],
                           _over_the_drop(drive, q0, pose[0]))  # fmt: skip
    drive.ik.hold(held)
    try:
        moves = clear_way(drive, ([q0, *via, pose[0]] for via in vias), qd0, qdd0,
                          speed_fraction)  # fmt: skip
    finally:
        drive.ik.hold(None)
    if isinstance(moves, PlanResult):
        return PlaceOutcome(False, moves.reason)
    for m in moves[:-1]:
        follow(station, m, settle_s=0.0)
    follow(station, moves[-1], settle_s=0.05)
    held_now = drive.gripper.holds(d) if body is None else touches_pads(drive.gripper, d, body)
    drive.gripper.open(d)
    run_for(station, open_s)
    return PlaceOutcome(True, "", held_now)


def clear_way(drive, ways, qd0=None, qdd0=None, speed_fraction: float = SPEED_FRACTION):
    """Of the joint-space `ways` (each a list of joint points, the first where the arm stands),
    the moves of the first one planned that touches neither the arm nor what it carries; the
    first one planned if all touch; or the first failed plan if none could be planned."""
    first = failed = None
    for way in ways:
        moves = joint_moves(drive, way, qd0, qdd0, speed_fraction)
        if isinstance(moves, PlanResult):
            failed = failed or moves
            continue
        if all(drive.ik.first_self_touch(m.trajectory) is None for m in moves):
            return moves
        first = first or moves
    return first or failed


def joint_moves(
    drive, q_points, qd0=None, qdd0=None, speed_fraction: float = SPEED_FRACTION
) -> list[PlanResult] | PlanResult:
    """Joint moves through `q_points`, from (q̇0, q̈0) at the first, at rest at each after it;
    or the first move that failed."""
    moves = []
    for k, (qa, qb) in enumerate(zip(q_points[:-1], q_points[1:])):
        start = (qd0, qdd0) if k == 0 else (None, None)
        move = plan_joint_move(qa, qb, drive.limits_for(qa, qb), speed_fraction,
                               qd_start=start[0], qdd_start=start[1])  # fmt: skip
        if not move.ok:
            return move
        moves.append(move)
    return moves


# Rises of the TCP, straight up, tried before the way back to ready from over a bin on the
# robot's back, where the straight joint move would sweep the hand through a bin's wall.
CLEAR_RISES_M = (0.1, 0.2, 0.3)


def back_to_ready(station, speed_fraction: float = SPEED_FRACTION) -> bool:
    """From where the arm stands to its ready pose by a move that touches neither the arm nor
    the parts it carries (the bins on a mobile base), rising first if the straight one would;
    the straight move if no rise clears. False if no move could be planned."""
    drive, d = station.drive, station.scene.data
    q0 = start_state(drive, d)[0]
    q_ready = np.asarray(station.layout.arm_ready, float)
    vias = itertools.chain([[]], _rises(drive, q0))
    moves = clear_way(drive, ([q0, *via, q_ready] for via in vias), speed_fraction=speed_fraction)
    if isinstance(moves, PlanResult):
        return False
    for m in moves[:-1]:
        follow(station, m, settle_s=0.0)
    follow(station, moves[-1], settle_s=0.1)
    return True


def _over_the_drop(drive, q0: np.ndarray, q_drop: np.ndarray):
    """[rise over q0, rise over q_drop] for each pair of CLEAR_RISES_M, as they are asked for:
    up from where the arm stands, across, and down onto the drop; each rise's IK solved once."""
    overs = None
    for up in _rises(drive, q0):
        overs = list(_rises(drive, q_drop)) if overs is None else overs
        for over in overs:
            yield up + over


def _rises(drive, q0: np.ndarray):
    """For each of CLEAR_RISES_M in turn, as it is asked for: [joints] with the TCP that far
    straight above where q0 has it; rises IK finds no joints for are left out."""
    X0 = drive.ik.fk(q0)
    for rise_m in CLEAR_RISES_M:
        X = X0.copy()
        X[2, 3] += rise_m
        ik = drive.ik.solve(X, q0)
        if ik.ok:
            yield [ik.q]
