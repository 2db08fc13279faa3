"""Pick-and-place's second half: carry the held item over a bin, open, and let it drop in.

The baseline the conveyor paper compares tossing with. The bins stand beyond the arm's reach
for a point over their centre (0.85 m out, the TCP pointing down 0.1 m above the rim), so the
drop point is the farthest point over the opening, on the line from the base to the bin's
centre, that IK reaches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wastesort.motion.trajectory import plan_joint_move
from wastesort.toss.release import BinTarget

from .pick import SPEED_FRACTION, follow, solve_in_branch
from .stage import run_for, start_state
from .throw import base_turned, toss_rotations, touches_pads


@dataclass(frozen=True)
class PlaceOutcome:
    placed: bool  # the arm got over the bin and opened
    reason: str = ""
    held_at_open: bool = False  # the pads still held the item when the open command went out


def drop_pose(station, target: BinTarget, above_m: float, q0: np.ndarray):
    """(joints, X_WT) of the drop pose over `target`'s opening, or None if none is reachable:
    tool down, closing axis across or along the line from the base (whichever turns the wrist
    least), as far out as IK reaches."""
    drive = station.drive
    p_c = np.asarray(target.p_W, float)
    out = p_c[:2] / np.linalg.norm(p_c[:2])
    X_now = drive.ik.fk(q0)
    headings = toss_rotations(
        np.array([out[0], out[1], 0.0]), base_turned(X_now[:3, :3], X_now[:3, 3], p_c), (0, 1, 0)
    )
    # IK seeded from the ready pose turned on its base to face the bin finds what a seed on the
    # belt's side misses.
    q_ready = np.asarray(station.layout.arm_ready, float)
    turned = q_ready.copy()
    p_ready = drive.ik.fk(q_ready)[:3, 3]
    turned[0] += np.arctan2(p_c[1], p_c[0]) - np.arctan2(p_ready[1], p_ready[0])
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
    body: int,
    target: BinTarget,
    above_m: float = 0.12,
    open_s: float = 0.25,
    speed_fraction: float = SPEED_FRACTION,
) -> PlaceOutcome:
    """Move the held item over `target`, open, and wait `open_s` for the pads to let go. From a
    moving arm (a lift handed on to a throw that found no plan) the move takes over its plan."""
    drive, d = station.drive, station.scene.data
    q0, qd0, qdd0 = start_state(drive, d)
    pose = drop_pose(station, target, above_m, q0)
    if pose is None:
        return PlaceOutcome(False, "no reachable drop point over the bin")
    move = plan_joint_move(q0, pose[0], drive.limits_for(q0, pose[0]), speed_fraction, qd_start=qd0,
                           qdd_start=qdd0)  # fmt: skip
    if not move.ok:
        return PlaceOutcome(False, move.reason)
    follow(station, move, settle_s=0.05)
    held = touches_pads(drive.gripper, d, body)
    drive.gripper.open(d)
    run_for(station, open_s)
    return PlaceOutcome(True, "", held)
