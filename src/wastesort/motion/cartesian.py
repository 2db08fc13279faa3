"""move_L: the tool on a straight line, timed jerk-limited in arc length, then put in joint space.

`plan_line` times the arc length s(t) with a 1-DoF ruckig profile, optionally ending at a release
speed along the line (how a toss lets go). `line_in_joint_space` takes knots every `dt` along
it: IK gives q_k (warm-started from q_{k−1}) and the joint velocity q̇_k = J⁺ v_k that produces the
line's tool velocity there; consecutive knots are joined by quintic segments matching q and q̇, so
the joint trajectory is C¹ and passes through every knot. The result is checked against the
arm's position and velocity limits before it is handed out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import ruckig
from scipy.spatial.transform import Rotation

from wastesort.errors import ConfigError
from wastesort.motion.ik import ArmIK
from wastesort.motion.trajectory import (
    POS_TOL,
    RUCKIG_OK,
    JointTrajectory,
    PlanResult,
    QuinticSegment,
    ramp_distance,
)


@dataclass(frozen=True)
class LinePath:
    """move_L's path: p_W(s) = p0_W + s·u_W with u_W = (p1_W − p0_W)/L, s ∈ [0, L], and the slerp
    R_W(s) = R0_W · Exp((s/L) · Log(R0_Wᵀ R1_W)), so the tool turns at a constant rate in s.
    """

    p0_W: np.ndarray
    p1_W: np.ndarray
    R0_W: np.ndarray
    R1_W: np.ndarray

    @cached_property
    def length(self) -> float:
        return float(np.linalg.norm(self.p1_W - self.p0_W))

    @cached_property
    def u_W(self) -> np.ndarray:
        """Unit direction of the line (zero for a zero-length line)."""
        return (self.p1_W - self.p0_W) / self.length if self.length > 0 else np.zeros(3)

    @cached_property
    def _w_0(self) -> np.ndarray:
        return Rotation.from_matrix(self.R0_W.T @ self.R1_W).as_rotvec()

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """p_W and R_W at arc length s."""
        frac = s / self.length if self.length > 0 else 1.0
        R_W = self.R0_W @ Rotation.from_rotvec(frac * self._w_0).as_matrix()
        return self.p0_W + s * self.u_W, R_W


class LineTrajectory:
    """The tool along `path` with arc length s(t) from 1-DoF jerk-limited ruckig profiles played
    back to back (one for a plain move_L; accelerate, cruise, brake for a toss)."""

    def __init__(self, path: LinePath, s_of_t: JointTrajectory):
        self.path = path
        self.s_of_t = s_of_t
        self.duration = s_of_t.duration

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """p_W, R_W and linear velocity v_W = ṡ·u_W at t, clamped to [0, duration]."""
        (s,), (sd,), _ = self.s_of_t.at(t)
        p_W, R_W = self.path.at(s)
        return p_W, R_W, sd * self.path.u_W


def _finite(x, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ConfigError(name, f"expected finite numbers of shape {shape}, got {x!r}")
    return a


def _rotation(R, name: str) -> np.ndarray:
    a = _finite(R, (3, 3), name)
    if not np.allclose(a.T @ a, np.eye(3), atol=1e-6) or np.linalg.det(a) < 0:
        raise ConfigError(name, "not a rotation (RᵀR ≠ I or det R < 0)")
    return a


def plan_line(
    p_start_W, p_goal_W, R_start_W, R_goal_W, v_max=1.0, a_max=4.0, j_max=40.0, v_end=0.0
) -> LineTrajectory:
    """move_L: the tool moves jerk-limited along the straight line from p_start_W to p_goal_W
    (|ṡ| ≤ v_max, |s̈| ≤ a_max, |s⃛| ≤ j_max), arriving with speed v_end along the line (a toss
    releases this way; v_end = 0 stops). Raises ConfigError naming the bad argument.
    """
    p0_W, p1_W = _finite(p_start_W, (3,), "p_start_W"), _finite(p_goal_W, (3,), "p_goal_W")
    path = LinePath(p0_W, p1_W, _rotation(R_start_W, "R_start_W"), _rotation(R_goal_W, "R_goal_W"))
    for name, x in (("v_max", v_max), ("a_max", a_max), ("j_max", j_max)):
        if not (math.isfinite(x) and x > 0):
            raise ConfigError(name, f"{x} must be finite and > 0")
    if not 0.0 <= v_end <= v_max or (v_end > 0 and path.length == 0):
        raise ConfigError(
            "v_end", f"{v_end} not in [0, v_max={v_max}] on a line of {path.length:.3g} m"
        )
    s_of_t = _arc_leg((0.0, 0.0), (path.length, float(v_end)), v_max, a_max, j_max)
    return LineTrajectory(path, JointTrajectory([s_of_t]))


def _arc_leg(start, goal, v_max: float, a_max: float, j_max: float) -> ruckig.Trajectory:
    """Arc length from (s, ṡ) = start to goal, jerk-limited, never leaving [start s, goal s]."""
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.current_velocity = [float(start[0])], [float(start[1])]
    inp.target_position, inp.target_velocity = [float(goal[0])], [float(goal[1])]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [j_max]
    s_of_t = ruckig.Trajectory(1)
    if ruckig.Ruckig(1).calculate(inp, s_of_t) not in RUCKIG_OK:
        raise ConfigError("v_end", "ruckig found no profile along the line")
    ext = s_of_t.position_extrema[0]
    # A short line cannot reach a high speed going forward only; ruckig would back up or
    # overshoot first, which leaves the segment, so we refuse it.
    if ext.min < start[0] - POS_TOL or ext.max > goal[0] + POS_TOL:
        raise ConfigError(
            "v_end", f"{goal[1]} m/s unreachable on a {goal[0] - start[0]:.3g} m line"
        )
    return s_of_t


def plan_toss_line(
    p_start_W, u_W, R_start_W, R_stop_W, v: float, s_open: float, s_cruise_end: float,
    s_stop: float | None, a_max: float, j_max: float,
) -> tuple[LineTrajectory, float]:  # fmt: skip
    """A toss along p_start_W + s·u_W, the tool turning from R_start_W to R_stop_W: accelerate
    to v by s_open, cruise at v to s_cruise_end (the gripper opens meanwhile), brake to rest by
    s_stop. With `s_stop` None the line ends at speed at s_cruise_end and the joints are left to
    brake (`trajectory.plan_stop`), in far less room than a straight line would. Returns the
    line and the time it reaches s_open, when the open command goes out."""
    p0 = _finite(p_start_W, (3,), "p_start_W")
    u = _finite(u_W, (3,), "u_W") / np.linalg.norm(u_W)
    R0, R1 = _rotation(R_start_W, "R_start_W"), _rotation(R_stop_W, "R_stop_W")
    if not 0 < s_open < s_cruise_end or (s_stop is not None and not s_cruise_end < s_stop):
        raise ConfigError("s_open", f"need 0 < {s_open} < {s_cruise_end} < {s_stop}")
    legs = [
        _arc_leg((0.0, 0.0), (s_open, v), v, a_max, j_max),
        _arc_leg((s_open, v), (s_cruise_end, v), v, a_max, j_max),
    ]
    if s_stop is not None:
        legs.append(_arc_leg((s_cruise_end, v), (s_stop, 0.0), v, a_max, j_max))
    path = LinePath(p0, p0 + (s_cruise_end if s_stop is None else s_stop) * u, R0, R1)
    return LineTrajectory(path, JointTrajectory(legs)), float(legs[0].duration)


def tcp_jacobian(ik: ArmIK, q: np.ndarray) -> np.ndarray:
    """Jacobian of the TCP in W by central differences of forward kinematics: 3 × n
    translational rows over 3 angular ones."""
    eps = 1e-6
    J = np.zeros((6, len(q)))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = eps
        X_plus, X_minus = ik.fk(q + dq), ik.fk(q - dq)
        J[:3, i] = (X_plus[:3, 3] - X_minus[:3, 3]) / (2 * eps)
        w = Rotation.from_matrix(X_plus[:3, :3] @ X_minus[:3, :3].T).as_rotvec()
        J[3:, i] = w / (2 * eps)
    return J


def _angular_velocity(line, t: float, R_W: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """ω_W of the tool along `line` at t, where its orientation is R_W, by a difference with its
    orientation h later (h earlier at the line's end)."""
    if t + h <= line.duration:
        R0, R1 = R_W, line.at(t + h)[1]
    else:
        R0, R1 = line.at(t - h)[1], R_W
    return Rotation.from_matrix(R1 @ R0.T).as_rotvec() / h


def line_in_joint_space(
    ik: ArmIK, line: LineTrajectory, q_start: np.ndarray, dt: float = 0.02
) -> PlanResult:
    """The joint trajectory that moves the TCP along `line`, or why there is none: IK at knots
    dt apart, joined by quintics whose knot rates solve J(q) q̇ = (v, ω), all six rows. Rates that
    solve the translational rows alone disagree with the knots (which also hold the tool's
    orientation) by about 1 rad/s, and the quintics between then ask for some 300 rad/s²."""
    times = np.arange(0.0, line.duration, dt)
    # A last knot a sliver before the end would make a quintic of a few ms between two IK solutions
    # that differ by more than it can move smoothly: 140–390 rad/s² as the hand reaches the item.
    if len(times) > 1 and line.duration - times[-1] < dt / 2:
        times = times[:-1]
    times = np.append(times, line.duration)
    knots_q, knots_qd = [], []
    q = np.asarray(q_start, float)
    for t in times:
        p_W, R_W, v_W = line.at(t)
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R_W, p_W
        r = ik.solve(X, q)
        if not r.ok:
            return PlanResult(False, f"move_L: at t={t:.2f} s {r.reason}", None)
        q = r.q
        knots_q.append(q)
        twist = np.r_[v_W, _angular_velocity(line, t, R_W)]
        knots_qd.append(np.linalg.pinv(tcp_jacobian(ik, q), rcond=1e-3) @ twist)
    segments = [
        QuinticSegment(
            knots_q[k], knots_q[k + 1], times[k + 1] - times[k], knots_qd[k], knots_qd[k + 1]
        )
        for k in range(len(times) - 1)
    ]
    trajectory = JointTrajectory(segments)
    _, Q, QD, _ = trajectory.sample(dt / 4)
    lim = ik.limits
    for row_q, row_qd in zip(Q, QD):
        reason = lim.check(row_q, row_qd)
        if reason:
            return PlanResult(False, f"move_L: {reason}; slow the line down", None)
    return PlanResult(True, "", trajectory)


class CarriedLine:
    """A line followed in a frame that the belt carries: the tool's pose is `line`'s plus the
    carrier's travel c(t) along e_W, so the tool keeps station over an item riding the belt.
    c(t) is a 1-DoF ruckig profile: steady at the belt's speed while the hand goes down and
    closes, braking to rest while it lifts (so the arm ends at rest, ready for a joint move)."""

    def __init__(self, line: LineTrajectory, e_W: np.ndarray, carrier: JointTrajectory):
        self.line, self.e_W, self.carrier = line, np.asarray(e_W, float), carrier
        self.duration = max(line.duration, carrier.duration)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p_W, R_W, v_W = self.line.at(t)
        (c,), (cd,), _ = self.carrier.at(t)
        return p_W + c * self.e_W, R_W, v_W + cd * self.e_W


def carried(
    line: LineTrajectory, e_W, v_belt: float, seconds: float | None = None, brake_a: float = 2.0
) -> CarriedLine:
    """`line` carried along e_W at v_belt for `seconds` (default: the line's duration), or, with
    seconds=0, braking from v_belt to rest at `brake_a` while the line runs."""
    if seconds == 0 and v_belt > 0:
        stop = float(ramp_distance(v_belt, brake_a, 10 * brake_a)) * (1 + 1e-6)
        leg = _arc_leg((0.0, v_belt), (stop, 0.0), v_belt, brake_a, 10 * brake_a)
    else:  # steady: a quintic with equal end speeds and no acceleration is the straight line
        T = seconds or line.duration
        leg = QuinticSegment([0.0], [v_belt * T], T, v_belt, v_belt)
    return CarriedLine(line, e_W, JointTrajectory([leg]))
