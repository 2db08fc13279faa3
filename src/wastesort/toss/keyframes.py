"""DrakeSort's keyframed throw, planned as the paper plans it (sec. III-D, eq. 2–4, Table I).

The throw runs throw_start → throw_mid in a straight line at speed and lets go at throw_mid,
the gripper turning 90° up as it opens. Given the start p_S and the target p_T:

    d_throw = clip(0.4 ‖p_T − p_S‖, 0.25, 0.6)                                         (2)
    h_lift  = 0.7 d_throw            (a release elevation θ = atan(h_lift / d_throw) ≈ 35°)
    p_mid   = p_S + d_throw û + h_lift e_z,  û the level direction from p_S to p_T

    v_req = x / (cos θ √(2 (x tan θ − z) / g))                                          (3)

with x the level distance from p_mid to p_T and z the target's height above p_mid (the same
inverse ballistics as `ballistics.release_speed`), then the paper's "snap": v_throw =
max(v_min, k v_req) with its example values v_min = 2.5 m/s and k = 1.2, and the swing's time

    Δt_swing = d_throw / v_throw.                                                       (4)

The upper bound 0.6 is the paper's cap on the swing, which keeps the wind-up in the iiwa's
workspace. `TABLE_I` holds the paper's optimised values for its 20 targets, printed beside
ours by `wastesort bench throw-grid`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ballistics import release_speed

D_SCALE = 0.4
D_BOUNDS_M = (0.25, 0.6)
LIFT_RATIO = 0.7
V_MIN = 2.5  # m/s: the paper's minimum velocity clamp
OVERKILL = 1.2  # the paper's safety factor on v_req


@dataclass(frozen=True)
class KeyframeThrow:
    p_start_W: np.ndarray
    p_mid_W: np.ndarray  # the release point
    d_throw_m: float  # level distance from throw_start to throw_mid: the paper's opt_dist
    h_lift_m: float  # rise from throw_start to throw_mid: its opt_lift
    theta: float  # release elevation, rad
    v_req: float  # eq. 3, m/s
    v_throw: float  # after the snap
    t_swing_s: float  # eq. 4


@dataclass(frozen=True)
class TableRow:
    direction: str
    x: float
    y: float
    opt_dist: float
    opt_lift: float
    v_throw: float
    t_swing: float


def plan_keyframes(p_start_W, p_target_W, snap: bool = True) -> KeyframeThrow | None:
    """The keyframes for a throw from `p_start_W` at `p_target_W`; None when no release speed at
    that elevation reaches the target (it lies above the release line)."""
    p_S, p_T = np.asarray(p_start_W, float), np.asarray(p_target_W, float)
    d = float(np.clip(D_SCALE * np.linalg.norm(p_T - p_S), *D_BOUNDS_M))
    h = LIFT_RATIO * d
    level = (p_T - p_S)[:2]
    if np.linalg.norm(level) < 1e-9:
        return None
    u = np.array([*(level / np.linalg.norm(level)), 0.0])
    p_mid = p_S + d * u + np.array([0.0, 0.0, h])
    theta = float(np.arctan2(h, d))
    v_req = release_speed(p_mid, p_T, theta)
    if v_req is None:
        return None
    v = max(V_MIN, OVERKILL * v_req) if snap else v_req
    return KeyframeThrow(p_S, p_mid, d, h, theta, float(v_req), float(v), d / v)


# DrakeSort's Table I: the target's (x, y) (z = 0.2), opt_dist, opt_lift, v_throw, T_swing.
TABLE_I: list[TableRow] = [
    TableRow('left', 0.0, 0.5, 0.250, 0.175, 0.839, 0.3636),
    TableRow('left', 0.0, 1.0, 0.410, 0.287, 1.545, 0.3238),
    TableRow('left', 0.0, 1.5, 0.600, 0.420, 2.034, 0.3601),
    TableRow('left', 0.0, 2.0, 0.600, 0.420, 2.823, 0.2594),
    TableRow('right', 0.0, -0.5, 0.250, 0.175, 0.734, 0.4157),
    TableRow('right', 0.0, -1.0, 0.394, 0.276, 1.503, 0.3199),
    TableRow('right', 0.0, -1.5, 0.593, 0.415, 1.979, 0.3660),
    TableRow('right', 0.0, -2.0, 0.600, 0.420, 2.765, 0.2649),
    TableRow('forward', 0.5, 0.0, 0.250, 0.175, 0.479, 0.6366),
    TableRow('forward', 1.0, 0.0, 0.360, 0.252, 1.412, 0.3114),
    TableRow('forward', 1.5, 0.0, 0.560, 0.392, 1.906, 0.3587),
    TableRow('forward', 2.0, 0.0, 0.600, 0.420, 2.642, 0.2772),
    TableRow('left-forward', 0.5, 0.5, 0.262, 0.184, 1.122, 0.2854),
    TableRow('left-forward', 1.0, 1.0, 0.544, 0.381, 1.870, 0.3552),
    TableRow('left-forward', 1.5, 1.5, 0.600, 0.420, 2.886, 0.2537),
    TableRow('left-forward', 2.0, 2.0, 0.600, 0.420, 3.807, 0.1924),
    TableRow('right-forward', 0.5, -0.5, 0.250, 0.175, 1.082, 0.2821),
    TableRow('right-forward', 1.0, -1.0, 0.532, 0.373, 1.843, 0.3525),
    TableRow('right-forward', 1.5, -1.5, 0.600, 0.420, 2.844, 0.2575),
    TableRow('right-forward', 2.0, -2.0, 0.600, 0.420, 3.773, 0.1941),
]
TARGET_Z_M = 0.2  # the paper's z for every target
