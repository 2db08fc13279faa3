"""GarbageNet's reach and grasp (sec. II-C, the `garbage_reach` and `garbage_grasp` states): a
mobile manipulator's TCP taken to a top-down grasp by the whole-body impedance controller, in
the paper's two sub-phases, then closed to a force and lifted.

  1. base priority (w_base 1, w_arm 3, K 500 N/m): to a pre-grasp `pre_m` above the grasp;
  2. arm priority (w_base 5, w_arm 1, K 1000 N/m): down onto the grasp, precisely;
  3. close until each pad presses `force_n` (3 N in the paper), lift `lift_m` under arm priority,
     and read the gripper: the robot believes what its pads and their gap say.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wastesort.grasp.candidate import Grasp
from wastesort.grasp.hand import HandGeometry
from wastesort.motion.control import rotation_error
from wastesort.motion.wholebody import (
    ARM_PRIORITY,
    BASE_PRIORITY,
    Reach,
    WholeBodyController,
    reach,
)

from .pick import flipped

REACH_S = (4.0, 2.5)  # the two sub-phases' durations: quintic over 3/4, then settling
# The posture the controller's null space pulls the arm toward while it reaches the floor: the
# TCP pointing down this far ahead of the arm's mount and this high over the floor.
FLOOR_POSTURE_AHEAD_M = 0.45
FLOOR_POSTURE_HIGH_M = 0.15
REACH_TOL_M = (0.02, 0.006)  # the TCP this near its set-point ends a sub-phase early


@dataclass(frozen=True)
class WholeBodyPick:
    reached: bool
    holds: bool  # what the gripper senses after the lift: the robot decides on this
    ee_error_m: float  # the TCP's distance from the grasp pose as the fingers close
    phases: tuple[Reach, ...]
    reason: str = ""


def _nearer_turn(hand: HandGeometry, X_WG: np.ndarray, R_now: np.ndarray) -> np.ndarray:
    """Of the grasp's two finger orders, the TCP pose that turns the wrist less from R_now."""
    poses = [hand.X_WT(X_WG), hand.X_WT(flipped(X_WG))]
    return min(poses, key=lambda X: float(np.linalg.norm(rotation_error(X[:3, :3], R_now))))


def whole_body_pick(station, ctl: WholeBodyController, grasp: Grasp, hand: HandGeometry,
                    force_n: float = 3.0, pre_m: float = 0.15, lift_m: float = 0.25,
                    close_s: float = 1.0, base_guard=None,
                    on_close=None) -> WholeBodyPick:  # fmt: skip
    """Reach `grasp` in the two sub-phases, close, lift, read the gripper. `base_guard` may cut
    the base's velocity (near a wall); `on_close(ee_error_m)` is told as the fingers start."""
    d = station.scene.data
    gripper = station.drive.gripper
    ctl.reset(d)
    X_grasp = _nearer_turn(hand, grasp.X_WG, ctl.X_WG(d)[:3, :3])
    X_pre = X_grasp.copy()
    X_pre[:3, 3] -= X_grasp[:3, 2] * pre_m
    ctl.phase = BASE_PRIORITY
    first = reach(station, ctl, X_pre, REACH_S[0], REACH_TOL_M[0], base_guard=base_guard)
    ctl.phase = ARM_PRIORITY
    second = reach(station, ctl, X_grasp, REACH_S[1], REACH_TOL_M[1], base_guard=base_guard)
    err = float(np.linalg.norm(ctl.X_WG(d)[:3, 3] - X_grasp[:3, 3]))
    if err > 0.03:
        _hold_still(station, ctl)
        return WholeBodyPick(False, False, err, (first, second), "the TCP did not reach the grasp")
    if on_close is not None:
        on_close(err)  # the reach is over: the grasp begins
    gripper.close(force_n)
    # The set-point stays at the grasp while the fingers close, until both pads press force_n.
    reach(station, ctl, X_grasp, close_s, done=lambda: gripper.holds(d, force_n),
          base_guard=base_guard)
    X_up = ctl.X_WG(d)
    X_up[2, 3] += lift_m
    reach(station, ctl, X_up, 1.2, 0.01, base_guard=base_guard)
    _hold_still(station, ctl)
    return WholeBodyPick(True, gripper.holds(d), err, (first, second))


def _hold_still(station, ctl: WholeBodyController) -> None:
    """Hand the arm back to the joint servo where it stands, the base stopped."""
    d = station.scene.data
    station.set_base_velocity((0.0, 0.0, 0.0))
    ctl.reset(d)
    station.drive.servo.hold(station.drive.state.q(d))


def floor_posture(station) -> np.ndarray | None:
    """Arm joints with the TCP pointing down over the floor ahead of the mount: the posture
    the whole-body controller's null space pulls toward while it reaches down. Pulled to the
    Menagerie home pose (the hand 0.9 m up), the base stood where the pre-grasp wanted it and
    the Panda's shoulder pressed on its stop 2 cm over a grasp on the floor (TCP errors 6–25 mm);
    pulled to this one, 1–2 mm (`tests/test_floor_parts.py`). One item a room, the base 0.95 m
    off, truth masks, with GPD's best 100 hands ordered upright first: 37 of 54 held over eight
    kinds, against 19 of 54 before (a script over `whole_body_pick`, 2026-12-22). IK in the base
    frame, from the station's calibrated mount; None where IK finds no such pose."""
    drive = station.drive
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])  # the TCP's z down, its closing axis across
    x, y, _ = drive.p_W_base
    X[:3, 3] = (x + FLOOR_POSTURE_AHEAD_M, y, FLOOR_POSTURE_HIGH_M)
    seed = np.asarray(station.layout.arm_ready, float)
    seed[0] = 0.0  # facing ahead of the base
    ik = drive.ik.solve(X, seed)
    return ik.q if ik.ok else None
