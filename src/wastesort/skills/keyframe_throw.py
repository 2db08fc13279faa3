"""DrakeSort's keyframed throw, run on a station's arm: the baseline our arc throw is measured
against (`toss/keyframes.py` plans it as the paper does, eq. 2–4).

The arm goes from where the grasp ended to throw_start, the gripper horizontal and pointing at
the target (the paper's wind-up pose), then moves in a straight line through throw_mid at the
snapped v_throw and lets go there. A Cartesian line cannot be at v_throw from rest within the
swing d_throw when its jerk-limited ramp is longer; the line then starts further back along the
same direction, the paper's optional throw_back keyframe. After throw_mid the line cruises for
the release margin and brakes to rest. The paper's 90° upward turn of the gripper as it opens
is not made: the line holds the gripper's orientation from throw_back to the stop (a turn
interpolated along the line would tilt it during the swing, not at the release).

The keyframes are fixed per target and take no learned correction: the paper's planner as it
is, whatever it gives.
"""

from __future__ import annotations

import numpy as np

from wastesort.motion.cartesian import line_in_joint_space, plan_toss_line
from wastesort.motion.trajectory import plan_joint_move, ramp_distance
from wastesort.toss.keyframes import KeyframeThrow, plan_keyframes
from wastesort.toss.release import BinTarget, TossLimits

from .pick import follow, solve_in_branch
from .throw import TossOutcome, let_go, tool_pose

# throw_start, from the base: at y = 0 as in the paper, in front of the base over the work
# surface, where the iiwa's wrist reaches with the gripper level.
START_FROM_BASE_M = (0.45, 0.0)
START_ABOVE_WORK_M = 0.3


def throw_start(station) -> np.ndarray:
    p_base = np.asarray(station.drive.p_W_base, float)
    x, y = START_FROM_BASE_M
    return np.array([p_base[0] + x, p_base[1] + y, station.work_surface_z + START_ABOVE_WORK_M])


def keyframes_for(station, target: BinTarget) -> KeyframeThrow | None:
    return plan_keyframes(throw_start(station), target.p_W)


def level_pointing(u_W: np.ndarray) -> np.ndarray:
    """R_WT with the tool's approach axis level along u_W's heading and its closing axis level
    across it: the gripper horizontal, as at the paper's throw_start."""
    z = np.array([u_W[0], u_W[1], 0.0])
    z /= np.linalg.norm(z)
    y = np.cross([0.0, 0.0, 1.0], z)
    return np.stack([np.cross(y, z), y, z], 1)


def keyframe_toss(
    station,
    item: int | None,
    target: BinTarget,
    speed_fraction: float,
    limits: TossLimits = TossLimits(),
    watch_s: float = 0.0,
) -> tuple[TossOutcome, KeyframeThrow | None]:
    """Run the keyframed throw at `target` with `item` in the hand, as `throw.toss` runs a line:
    (the outcome, the keyframes run; None when they could not be planned or followed)."""
    drive, d = station.drive, station.scene.data
    k = keyframes_for(station, target)
    if k is None:
        return TossOutcome(False, "keyframes: the target lies above the release line"), None
    v = k.v_throw
    u = (k.p_mid_W - k.p_start_W) / np.linalg.norm(k.p_mid_W - k.p_start_W)
    swing = float(np.linalg.norm(k.p_mid_W - k.p_start_W))
    ramp = float(ramp_distance(v, limits.a_max, limits.j_max))
    s_release = max(swing, ramp + v * limits.open_delay_s + 1e-3)  # from throw_back, if any
    p_back = k.p_mid_W - s_release * u
    s_cruise_end = s_release + v * limits.margin_s
    s_stop = s_cruise_end + ramp
    R = level_pointing(u)
    q0 = drive.state.q(d)
    ik = solve_in_branch(drive, tool_pose(p_back, R), q0)
    if ik is None:
        return TossOutcome(False, "keyframes: throw_start unreachable"), None
    line, t_open = plan_toss_line(p_back, u, R, R, v, s_release - v * limits.open_delay_s,
                                  s_cruise_end, s_stop, limits.a_max, limits.j_max)  # fmt: skip
    swing_q = line_in_joint_space(drive.ik, line, ik.q)
    if not swing_q.ok:
        return TossOutcome(False, f"keyframes: {swing_q.reason}"), None
    move = plan_joint_move(q0, ik.q, drive.limits_for(q0, ik.q), speed_fraction)
    if not move.ok:
        return TossOutcome(False, f"keyframes: {move.reason}"), None
    t_began = d.time
    follow(station, move, settle_s=0.05)
    drive.servo.follow(swing_q.trajectory, d.time)
    rim_z = float(target.p_W[2])
    out = let_go(station, item, t_open, swing_q.trajectory.duration, rim_z, watch_s, t_began)
    return out, k
