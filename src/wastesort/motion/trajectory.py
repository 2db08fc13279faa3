"""Joint trajectories: time-optimal jerk-limited moves (ruckig), via chains, quintics.

Ruckig (Berscheid & Kröger, RSS 2021) gives, per joint, the time-optimal third-order profile
from (q0, q̇0, q̈0) to (q1, q̇1, 0) under |q̇| ≤ v, |q̈| ≤ a, |q⃛| ≤ j: jerk piecewise constant in
{+j, 0, −j} over at most seven phases (jerk up, constant acceleration, jerk down, cruise, and the
mirror image), then re-times the faster joints to the slowest one's duration so all arrive
together. We call it offline (no control cycle). Via points are a chain of one ruckig leg per
pair of points, since ruckig's own intermediate waypoints need its cloud API.

The quintic (GarbageNet's planner) is q(τ) = Σₖ aₖ τᵏ, k = 0..5, τ ∈ [0, T], Δ = q1 − q0:
    a0 = q0,  a1 = q̇0,  a2 = q̈0 / 2,
    a3 = (20Δ − (8 q̇1 + 12 q̇0) T − (3 q̈0 − q̈1) T²) / (2T³),
    a4 = (−30Δ + (14 q̇1 + 16 q̇0) T + (3 q̈0 − 2 q̈1) T²) / (2T⁴),
    a5 = (12Δ − 6 (q̇1 + q̇0) T + (q̈1 − q̈0) T²) / (2T⁵).
Rest to rest it is q0 + Δ (10σ³ − 15σ⁴ + 6σ⁵), σ = τ/T, with peak |q̇| = 15/8·|Δ|/T at σ = 1/2,
peak |q̈| = 10/√3·|Δ|/T² at σ = 1/2 ∓ √3/6 and peak |q⃛| = 60|Δ|/T³ at the ends.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import ruckig

from wastesort.errors import ConfigError
from wastesort.motion.limits import JointLimits, speed_fraction_reason

RUCKIG_OK = (ruckig.Result.Working, ruckig.Result.Finished)
POS_TOL = 1e-9  # float slack when comparing computed position extrema with the limits
_VIA_SPEED_CAP = 0.5  # automatic via velocities stay below this fraction of v_max


@dataclass(frozen=True)
class PlanResult:
    """A trajectory, or the one-line reason there is none (e.g. "q_goal contains NaN at [2]")."""

    ok: bool
    reason: str
    trajectory: JointTrajectory | None


def _fail(reason: str) -> PlanResult:
    return PlanResult(ok=False, reason=reason, trajectory=None)


class QuinticSegment:
    """Fifth-order polynomial from (q0, q̇0, q̈0) to (q1, q̇1, q̈1) over T (coefficients above)."""

    def __init__(self, q0, q1, T, qd0=0.0, qd1=0.0, qdd0=0.0, qdd1=0.0):
        q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
        v0, v1, a0, a1 = (
            np.broadcast_to(np.asarray(x, float), q0.shape) for x in (qd0, qd1, qdd0, qdd1)
        )
        self.duration = float(T)
        a = np.zeros((6,) + q0.shape)
        if self.duration <= 0.0:
            a[0] = q1  # a zero-length segment just sits at its goal
        else:
            d, T = q1 - q0, self.duration
            a[0], a[1], a[2] = q0, v0, a0 / 2.0
            a[3] = (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
            a[4] = (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
            a[5] = (12 * d - 6 * (v1 + v0) * T + (a1 - a0) * T**2) / (2 * T**5)
        self._a = a

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ at t, clamped to [0, duration]."""
        tau = min(max(float(t), 0.0), self.duration)
        p = tau ** np.arange(6)  # 1, τ, ..., τ⁵
        k = np.arange(6)
        q = p @ self._a
        qd = (k[1:] * p[:5]) @ self._a[1:]
        qdd = (k[2:] * k[1:5] * p[:4]) @ self._a[2:]
        return q, qd, qdd


def _segment_at(seg, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(seg, ruckig.Trajectory):
        q, qd, qdd = seg.at_time(min(t, seg.duration))
        return np.array(q), np.array(qd), np.array(qdd)
    return seg.at(t)


class JointTrajectory:
    """Segments (each a ruckig.Trajectory or a QuinticSegment) played back to back.

    Segment k runs on [t_starts[k], t_starts[k] + segments[k].duration].
    """

    def __init__(self, segments: list):
        self.segments = tuple(segments)
        durations = [float(s.duration) for s in self.segments]
        self.t_starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        self.duration = float(sum(durations))

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈ at t, clamped to [0, duration]."""
        t = min(max(float(t), 0.0), self.duration)
        k = int(np.searchsorted(self.t_starts, t, side="right")) - 1
        return _segment_at(self.segments[k], t - self.t_starts[k])

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Times 0, dt, 2dt, ... and the end, with Q, QD, QDD stacked row per time."""
        if not dt > 0.0:
            raise ConfigError("dt", f"{dt} must be > 0")
        t = np.append(np.arange(0.0, self.duration, dt), self.duration)
        Q, QD, QDD = (np.array(x) for x in zip(*(self.at(ti) for ti in t)))
        return t, Q, QD, QDD


def _ruckig_leg(
    otg, lim: JointLimits, q0, qd0, q1, qd1, min_duration: float | None = None, qdd0=None
) -> tuple[ruckig.Trajectory | None, str]:
    """Time-optimal leg from (q0, qd0, qdd0 or 0) to (q1, qd1, 0), stretched to `min_duration`
    if it would be shorter; with q1 None, to velocity qd1 wherever that is reached. None and a
    reason if it can't be had."""
    inp = ruckig.InputParameter(lim.n)
    if min_duration is not None:
        inp.minimum_duration = float(min_duration)
    inp.current_position, inp.current_velocity = list(map(float, q0)), list(map(float, qd0))
    if qdd0 is not None:
        inp.current_acceleration = list(map(float, qdd0))
    if q1 is None:
        inp.control_interface = ruckig.ControlInterface.Velocity
    else:
        inp.target_position = list(map(float, q1))
    inp.target_velocity = list(map(float, qd1))
    inp.max_velocity, inp.max_acceleration = list(lim.v_max), list(lim.a_max)
    traj = ruckig.Trajectory(lim.n)
    # Ruckig's step 1 fails on rare inputs where its polynomial roots are degenerate (the iiwa's
    # joint 4 from 0.8 to 0.7 rad at rest does): the same move under a jerk limit a hair lower
    # has well-separated roots and an all but identical profile.
    for shave in (1.0, 1 - 1e-4, 1 - 1e-3):
        inp.max_jerk = [j * shave for j in lim.j_max]
        try:
            result = otg.calculate(inp, traj)
            break
        except ruckig.RuckigError as e:
            error = e
    else:
        return None, f"ruckig rejected the input: {str(error).strip()}"
    if result not in RUCKIG_OK:
        return None, f"ruckig failed: {result}"
    # Ruckig's free version ignores position limits; a leg that must overshoot its goal to shed
    # a target velocity can leave them, so we check its exact extrema and refuse such a leg.
    for i, (ext, lo, hi) in enumerate(zip(traj.position_extrema, lim.q_min, lim.q_max)):
        if ext.min < lo - POS_TOL or ext.max > hi + POS_TOL:
            span = f"[{ext.min:.4g}, {ext.max:.4g}]"
            return None, f"joint {i} would overshoot to {span} beyond limit [{lo:.4g}, {hi:.4g}]"
    return traj, ""


def ramp_distance(v, a_max: float, j_max: float) -> np.ndarray:
    """Distance to go from rest to speed v (or from v to rest), jerk-limited, symmetric ramps."""
    v = np.asarray(v, float)
    full = v >= a_max**2 / j_max  # the ramp reaches a_max
    return np.where(full, 0.5 * v * (v / a_max + a_max / j_max), v * np.sqrt(v / j_max))


def plan_joint_move(
    q_start,
    q_goal,
    limits: JointLimits,
    speed_fraction: float = 1.0,
    qd_start=None,
    qd_goal=None,
    min_duration: float | None = None,
    qdd_start=None,
) -> PlanResult:
    """move_p: the time-optimal jerk-limited joint move from q_start to q_goal, or one that
    takes `min_duration` where the optimum would arrive sooner (to meet something on time).

    Runs under `limits.scaled(speed_fraction)`; start and goal velocities default to rest and
    must lie within the scaled velocity limits. `qdd_start` (default 0) starts the move from
    the middle of another, braking or speeding up, so the two join without a jump in q̈.
    """
    reason = speed_fraction_reason(speed_fraction)
    if reason:
        return _fail(reason)
    lim = limits.scaled(speed_fraction)
    qd_start = np.zeros(lim.n) if qd_start is None else qd_start
    qd_goal = np.zeros(lim.n) if qd_goal is None else qd_goal
    reason = lim.check(q_start, qd_start, "q_start", "qd_start") or lim.check(
        q_goal, qd_goal, "q_goal", "qd_goal"
    )
    if reason:
        return _fail(reason)
    seg, reason = _ruckig_leg(
        ruckig.Ruckig(lim.n), lim, q_start, qd_start, q_goal, qd_goal, min_duration, qdd_start
    )
    return PlanResult(True, "", JointTrajectory([seg])) if seg else _fail(reason)


def plan_stop(q, qd, limits: JointLimits, speed_fraction: float = 1.0) -> PlanResult:
    """The time-optimal jerk-limited stop from moving at qd through q (and at rest in
    acceleration), wherever it comes to rest; refused where that overshoots a joint limit."""
    reason = speed_fraction_reason(speed_fraction)
    if reason:
        return _fail(reason)
    lim = limits.scaled(speed_fraction)
    reason = lim.check(q, qd, "q", "qd")
    if reason:
        return _fail(reason)
    seg, reason = _ruckig_leg(ruckig.Ruckig(lim.n), lim, q, qd, None, np.zeros(lim.n))
    return PlanResult(True, "", JointTrajectory([seg])) if seg else _fail(reason)


def _auto_via_velocities(Q: np.ndarray, lim: JointLimits) -> np.ndarray:
    """Velocities at the inner vias of Q (rows = points): per joint, 0 where the motion reverses
    or pauses, else the mean of the two neighbouring legs' average velocities Δq/T, clipped to
    ±cap·v_max. T is a leg's rest-to-rest time under v and a (jerk ignored: only an estimate),
    T = max_i (|Δq_i|/v_i + v_i/a_i if |Δq_i| > v_i²/a_i else 2√(|Δq_i|/a_i)).
    """
    v, a = np.array(lim.v_max), np.array(lim.a_max)
    D = np.diff(Q, axis=0)
    dist = np.abs(D)
    T_joint = np.where(dist > v**2 / a, dist / v + v / a, 2.0 * np.sqrt(dist / a))
    T = np.maximum(T_joint.max(axis=1), 1e-12)  # a leg with Δq = 0 has velocity 0, not 0/0
    v_leg = D / T[:, None]
    V = np.where(D[:-1] * D[1:] > 0.0, 0.5 * (v_leg[:-1] + v_leg[1:]), 0.0)
    return np.clip(V, -_VIA_SPEED_CAP * v, _VIA_SPEED_CAP * v)


def plan_via(
    q_points: list, limits: JointLimits, speed_fraction: float = 1.0, qd_via=None
) -> PlanResult:
    """Pass through every point of q_points, at rest at the first and the last.

    One ruckig leg per pair of points; inner via velocities come from `qd_via` (one per inner
    point) or from `_auto_via_velocities`. Each leg starts in the state the previous one ended in
    (q, q̇, and q̈ = 0), so the chain is C¹ (in fact C²) at the joins. Where an automatic choice
    makes a leg overshoot a position limit, the chain stops at that leg's vias instead.
    """
    reason = speed_fraction_reason(speed_fraction)
    points = list(q_points) if isinstance(q_points, list | tuple | np.ndarray) else []
    if reason or len(points) < 2:
        return _fail(reason or "q_points must be a list of at least 2 joint vectors")
    lim = limits.scaled(speed_fraction)
    reasons = (lim.check(q, name=f"q_points[{k}]") for k, q in enumerate(points))
    if qd_via is not None:
        if len(qd_via) != len(points) - 2:
            return _fail(f"qd_via has {len(qd_via)} entries, expected {len(points) - 2}")
        more = (lim.check_velocity(qd, f"qd_via[{k}]") for k, qd in enumerate(qd_via))
        reasons = (*reasons, *more)
    reason = next(filter(None, reasons), None)
    if reason:
        return _fail(reason)
    Q = np.array(points, dtype=float)
    V = _auto_via_velocities(Q, lim) if qd_via is None else np.reshape(qd_via, (-1, lim.n))
    QD = np.vstack([np.zeros(lim.n), V, np.zeros(lim.n)])
    otg = ruckig.Ruckig(lim.n)
    while True:
        legs = [_ruckig_leg(otg, lim, Q[k], QD[k], Q[k + 1], QD[k + 1]) for k in range(len(Q) - 1)]
        k, reason = next(((k, r) for k, (seg, r) in enumerate(legs) if seg is None), (None, ""))
        if k is None:
            return PlanResult(True, "", JointTrajectory([seg for seg, _ in legs]))
        if qd_via is not None or not QD[k : k + 2].any():
            return _fail(f"leg {k}: {reason}")
        QD[k : k + 2] = 0.0  # stop at this leg's vias rather than overshoot; ends at rest stay so


def plan_quintic(q_start, q_goal, limits: JointLimits, speed_fraction: float = 1.0) -> PlanResult:
    """GarbageNet's rest-to-rest quintic with the shortest T that respects v, a and j:
    T = max_i max(15/8·|Δq_i|/v_i, √(10/√3·|Δq_i|/a_i), ∛(60|Δq_i|/j_i)).
    """
    reason = speed_fraction_reason(speed_fraction)
    if reason:
        return _fail(reason)
    lim = limits.scaled(speed_fraction)
    reason = lim.check(q_start, name="q_start") or lim.check(q_goal, name="q_goal")
    if reason:
        return _fail(reason)
    q0, q1 = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    d = np.abs(q1 - q0)
    v, a, j = (np.array(x) for x in (lim.v_max, lim.a_max, lim.j_max))
    T = max(
        np.max(15 / 8 * d / v),
        np.max(np.sqrt(10 / math.sqrt(3) * d / a)),
        np.max(np.cbrt(60 * d / j)),
    )
    return PlanResult(True, "", JointTrajectory([QuinticSegment(q0, q1, float(T))]))


def median_plan_us(limits: JointLimits, n_trials: int = 200, seed: int = 0) -> float:
    """Median wall time (µs) of plan_joint_move between uniform random joint vectors in limits.

    A benchmark, not a test: the number depends on the machine.
    """
    rng = np.random.default_rng(seed)
    lo, hi = np.array(limits.q_min), np.array(limits.q_max)
    times = []
    for _ in range(n_trials):
        q0, q1 = rng.uniform(lo, hi), rng.uniform(lo, hi)
        t0 = time.perf_counter()
        plan_joint_move(q0, q1, limits)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e6
