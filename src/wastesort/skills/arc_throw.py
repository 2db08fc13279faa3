"""The arc throw: the item let go at speed at the end of one joint move from where the grasp
ended, the base's turn, shoulder and elbow carrying it, instead of from a move_L line that the
arm first stops at the start of (the conveyor paper's toss, `throw.py`).

One time-optimal ruckig move runs to a release state (q_R, q̇_R): the tool pointing down at
p_R, its TCP moving at the velocity ballistics asks for and turning about the vertical only,

    J_v(q_R) q̇_R = v_R,    J_ω,xy(q_R) q̇_R = 0,

q̇_R the least-norm solution within the joint speed limits. The open command goes out as the
arm reaches the release state; the arm keeps q̇_R for a margin and then brakes, gently enough
that the item falls out of the open pads before they catch up with it. The release is
on the way, not at the end of a second move; and the run's next move takes over the braking arm
instead of waiting for it to stop (`ride_out=False`).

Release points are searched once per bin over a grid of bearings and radii about the base and
heights above the station's work surface (the belt, the pedestals), each with the elevations θ
ballistics allows; a point is kept where the arm can reach it
pointing down and reach the release speed within its joint limits from the ready pose. They are
ranked by the chance of a hit under the release noise, then by the time to the release, the
stop, and back to the ready pose; the run takes, of those about as likely as the best, the one
reached soonest from where the grasp ended.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linprog

from wastesort.motion.cartesian import tcp_jacobian
from wastesort.motion.trajectory import JointTrajectory, QuinticSegment, plan_joint_move, plan_stop
from wastesort.stations.stage import start_state
from wastesort.toss.ballistics import ReleaseNoise, hit_probability, release_velocity
from wastesort.toss.release import BinTarget, TossLimits

from .pick import SPEED_FRACTION, solve_in_branch
from .throw import (
    CLOSING_IN_TCP,
    TossOutcome,
    base_turned,
    let_go,
    soonest_likely,
    tool_pose,
    toss_limits,
    toss_rotations,
)

SPEED_MARGIN = 0.9  # of the joint speed limits at search: the run's own heading may need more


@dataclass(frozen=True)
class ArcGrid:
    """Release points around the base (bearing in W, radius, height above the station's work
    surface) and the elevations tried at each."""

    bearing_deg: tuple[float, ...] = tuple(float(b) for b in range(-180, 180, 10))
    radius_m: tuple[float, ...] = (0.4, 0.5, 0.6)
    above_work_m: tuple[float, ...] = (0.17, 0.3, 0.45)
    theta_deg: tuple[float, ...] = tuple(float(t) for t in range(-10, 61, 5))
    # Faster, items fly off the drag-free arc by more than the residual corrects: an aerosol
    # can thrown at 2.2 m/s came down 0.39 m wide of the metal bin, in the plastic one.
    max_speed: float = 1.5
    # Share the release velocity out over the joints so that the one nearest its limit is as far
    # from it as can be (a small linear programme), not the least-norm rates: a redundant arm
    # then reaches release speeds the least-norm rates put beyond one joint's limit.
    spread_rates: bool = False
    # Hold the tool pointing down at the release (it turns about the vertical only), or let it
    # pitch and roll as the rates that reach the speed turn it: the iiwa's wrist adds the speed
    # a throw of 1.5 m asks, which it cannot give while holding the tool level.
    level_tool: bool = True


@dataclass(frozen=True)
class ArcPlan:
    """Where and how fast the item is let go: at p_release_W, with the velocity of the drag-free
    flight to the bin, thrown 1/flight_ratio faster for an item that flies short."""

    theta: float
    p_release_W: np.ndarray
    v_flight_W: np.ndarray
    hit_probability: float
    flight_ratio: float = 1.0
    spread_rates: bool = False  # the grid's way of sharing the release speed over the joints
    level_tool: bool = True  # and whether the tool turns about the vertical only at the release
    R_WT_release: np.ndarray | None = None  # the tool's orientation the search found, if not level
    q_release: np.ndarray | None = None  # and the joints it found there: the IK's first seed

    @property
    def v_release_W(self) -> np.ndarray:
        """The TCP's velocity at the release: what the arm is asked for."""
        return self.v_flight_W / self.flight_ratio

    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.v_release_W))

    @property
    def u_W(self) -> np.ndarray:
        return self.v_release_W / self.speed


def release_rates(ik, q: np.ndarray, v_W: np.ndarray, v_max=None, level_tool: bool = True):
    """q̇ that moves the TCP at v_W (and, `level_tool`, turns it about the vertical only): the
    least-norm rates, or with `v_max` those whose largest share of its joint's limit,
    max |q̇_i| / v_max_i, is least (None if J q̇ = v has no solution)."""
    rows = 5 if level_tool else 3
    J = tcp_jacobian(ik, q)[:rows]  # linear, then the angular x and y rows
    b = np.r_[v_W, 0.0, 0.0][:rows]
    if v_max is None:
        return np.linalg.lstsq(J, b, rcond=None)[0]
    # Variables (q̇, t): minimise t with J q̇ = b and −t v_max ≤ q̇ ≤ t v_max.
    n, w = J.shape[1], np.asarray(v_max, float)
    A_ub = np.block([[np.eye(n), -w[:, None]], [-np.eye(n), -w[:, None]]])
    got = linprog(np.r_[np.zeros(n), 1.0], A_ub=A_ub, b_ub=np.zeros(2 * n),
                  A_eq=np.c_[J, np.zeros(rows)], b_eq=b, bounds=[(None, None)] * n + [(0, None)],
                  method="highs")  # fmt: skip
    return got.x[:n] if got.status == 0 else None


def release_state(drive, plan: ArcPlan, q0: np.ndarray, q_ready, v_max: np.ndarray):
    """(q_R, q̇_R) for `plan` from q0, the tool's heading nearest the one the base's turn brings
    it to, within the speed limits `v_max`; or why not."""
    X_now = drive.ik.fk(q0)
    R_ref = base_turned(X_now[:3, :3], X_now[:3, 3], plan.p_release_W, drive.p_W_base)
    reason = "release point unreachable"
    headings = toss_rotations(plan.u_W, R_ref, CLOSING_IN_TCP)
    if plan.R_WT_release is not None:  # the tool turns anyway: first what the search checked
        headings = [plan.R_WT_release, *headings]
    seed = q0 if plan.q_release is None else plan.q_release  # the rates the search checked
    v_cap = v_max if plan.spread_rates else None
    for R in headings:
        ik = solve_in_branch(drive, tool_pose(plan.p_release_W, R), seed, q_ready)
        if ik is None:
            continue
        qd = release_rates(drive.ik, ik.q, plan.v_release_W, v_cap, plan.level_tool)
        if qd is not None and np.all(np.abs(qd) <= v_max):
            return ik.q, qd
        reason = "release speed beyond the joint speed limits"
    return reason


def arc_trajectory(
    drive, q0, q_R, qd_R, limits: TossLimits, speed_fraction: float, qd0=None, qdd0=None
):
    """(the joint trajectory from (q0, qd0, qdd0): to the release state, on at q̇_R for the
    margin, the stop; the time of the release state), or why there is none."""
    out = plan_joint_move(q0, q_R, drive.limits_for(q0, q_R), speed_fraction, qd_start=qd0,
                          qd_goal=qd_R, qdd_start=qdd0)  # fmt: skip
    if not out.ok:
        return out.reason
    q_on = q_R + qd_R * limits.margin_s
    stop = stop_after_release(drive, q_on, qd_R, limits, speed_fraction, q_before=q_R)
    if not stop.ok:
        return stop.reason
    # Constant q̇: every coefficient past a1 is zero.
    on = QuinticSegment(q_R, q_on, limits.margin_s, qd_R, qd_R)
    legs = [*out.trajectory.segments, on, *stop.trajectory.segments]
    return JointTrajectory(legs), out.trajectory.duration


def stop_after_release(drive, q, qd, limits: TossLimits, speed_fraction: float, q_before=None):
    """The joints' stop from (q, q̇) after a release, gentler than a free move's
    (`TossLimits.stop_fraction`) so that the item falls out of the open pads first; under the
    limits of the move from `q_before` (q if None) to q."""
    q_before = q if q_before is None else q_before
    braking = drive.limits_for(q_before, q).scaled(speed_fraction).gentler(limits.stop_fraction)
    return plan_stop(q, qd, braking)


def plan_bin_arcs(
    station,
    target: BinTarget,
    limits: TossLimits,
    noise: ReleaseNoise,
    grid: ArcGrid = ArcGrid(),
    keep: int = 8,
    speed_fraction: float = SPEED_FRACTION,
    reach: dict | None = None,
) -> list[ArcPlan]:
    """The `keep` best release states for `target` over the grid (see the module's text), the
    arm at `speed_fraction` of its limits. They hold for an item that flies short, thrown faster
    (`ArcPlan.flight_ratio`), as far as the search's speed margin goes. `reach`, if given, gets
    `speed_share`: of the release speeds the grid's points need, the largest part the arm's
    joint speed limits give (1 or more where some throw is within them)."""
    drive = station.drive
    q_ready = np.asarray(station.layout.arm_ready, float)
    v_max = SPEED_MARGIN * np.asarray(drive.servo.limits.scaled(speed_fraction).v_max)
    X_ready = drive.ik.fk(q_ready)
    p_base = np.asarray(drive.p_W_base, float)
    v_cap = v_max if grid.spread_rates else None
    ranked, best_share = [], 0.0
    for b in np.radians(grid.bearing_deg):
        for r in grid.radius_m:
            for dz in grid.above_work_m:
                p_R = np.array([p_base[0] + r * np.cos(b), p_base[1] + r * np.sin(b),
                                station.work_surface_z + dz])  # fmt: skip
                R = base_turned(X_ready[:3, :3], X_ready[:3, 3], p_R, p_base)
                ik = solve_in_branch(drive, tool_pose(p_R, R), q_ready, q_ready)
                if ik is None:
                    continue
                for theta in np.radians(grid.theta_deg):
                    v_fly = release_velocity(p_R, target.p_W, theta)
                    if v_fly is None:
                        continue
                    qd = release_rates(drive.ik, ik.q, v_fly, v_cap, grid.level_tool)
                    if qd is None:
                        continue
                    share = 1.0 / max(float(np.max(np.abs(qd) / v_max)), 1e-9)
                    best_share = max(best_share, min(share, grid.max_speed / np.linalg.norm(v_fly)))
                    if np.linalg.norm(v_fly) > grid.max_speed or share < 1.0:
                        continue
                    t = _round_trip_s(drive, q_ready, ik.q, qd, limits, speed_fraction)
                    if t is None:
                        continue
                    p_hit = hit_probability(
                        p_R, v_fly, target.p_W, target.yaw, target.half_opening, noise
                    )
                    plan = ArcPlan(float(theta), p_R, v_fly, p_hit, spread_rates=grid.spread_rates,
                                   level_tool=grid.level_tool,
                                   R_WT_release=None if grid.level_tool else R,
                                   q_release=None if grid.level_tool else ik.q)  # fmt: skip
                    ranked.append(((-round(p_hit, 3), t), plan))
    ranked.sort(key=lambda x: x[0])
    if reach is not None:
        reach["speed_share"] = round(best_share, 3)
    return [plan for _, plan in ranked[:keep]]


def _round_trip_s(drive, q_ready, q_R, qd_R, limits: TossLimits, speed_fraction: float):
    """Seconds from the ready pose to the release, through the stop, and back; None if some leg
    cannot be had."""
    arc = arc_trajectory(drive, q_ready, q_R, qd_R, limits, speed_fraction)
    if isinstance(arc, str):
        return None
    trajectory, _ = arc
    q_stop = trajectory.at(trajectory.duration)[0]
    back = plan_joint_move(q_stop, q_ready, drive.limits_for(q_stop, q_ready), speed_fraction)
    return trajectory.duration + back.trajectory.duration if back.ok else None


_BOOK: dict[tuple, list[ArcPlan]] = {}  # per process: arcs found for each bin and fraction
_REACH: dict[tuple, dict] = {}  # and what the search found of the arm's speed there


def arcs_for(
    station,
    target: BinTarget,
    flight_ratio: float = 1.0,
    speed_fraction: float = SPEED_FRACTION,
    grid: ArcGrid = ArcGrid(),
    limits: TossLimits | None = None,
) -> list[ArcPlan]:
    """The bin's arc throws for items flying at `flight_ratio` of the commanded speed, the arm at
    `speed_fraction` (`limits`: the station's `toss_limits` if None); searched once per process
    for each arm, work surface, bin, fraction and grid."""
    key = _key(station, target, speed_fraction, grid)
    if key not in _BOOK:
        limits = toss_limits(station) if limits is None else limits
        _REACH[key] = {}
        _BOOK[key] = plan_bin_arcs(station, target, limits, ReleaseNoise(), grid,
                                   speed_fraction=speed_fraction, reach=_REACH[key])  # fmt: skip
    return [replace(p, flight_ratio=flight_ratio) for p in _BOOK[key]]


def why_no_arcs(station, target: BinTarget, speed_fraction: float, grid: ArcGrid) -> str:
    """Why `arcs_for` found no throw at `target` (after it has searched)."""
    key = _key(station, target, speed_fraction, grid)
    share = _REACH.get(key, {}).get("speed_share")
    if share is None or share >= 1.0:
        return "no arc throw planned"
    return (f"beyond the joint speed limits: the grid's release points give at most "
            f"{share:.2f} of the speed a throw needs")  # fmt: skip


def _key(station, target: BinTarget, speed_fraction: float, grid: ArcGrid) -> tuple:
    return (station.drive.unit.robot, *np.round(station.drive.p_W_base, 4),
            round(station.work_surface_z, 4), *np.round(target.p_W, 4), speed_fraction,
            grid)  # fmt: skip


def arc_toss(
    station,
    item: int,
    plans: list[ArcPlan],
    rim_z: float,
    limits: TossLimits = TossLimits(),
    watch_s: float = 2.0,
    speed_fraction: float = SPEED_FRACTION,
    nearest_within: float | None = None,
    ride_out: bool = True,
    back_to=None,
) -> tuple[TossOutcome, ArcPlan | None]:
    """Run the first of `plans` the arm can reach from where it is, with `item` in the hand, as
    `throw.toss` runs a line: of the plans about as likely as the best (`nearest_within`), the
    one whose release state comes soonest. Without `ride_out` it returns as the margin after
    the release ends, the arm braking under the servo: the next move takes over from there
    (`stage.start_state`) instead of starting from rest. With `back_to` (joint angles), the
    soonest is the one the arm is back there soonest after, from its release state on."""
    drive, d = station.drive, station.scene.data
    q0, qd0, qdd0 = start_state(drive, d)
    v_max = np.asarray(drive.servo.limits.scaled(speed_fraction).v_max)

    def attempt(plan):
        state = release_state(drive, plan, q0, station.layout.arm_ready, v_max)
        if isinstance(state, str):
            return state
        arc = arc_trajectory(drive, q0, *state, limits, speed_fraction, qd0, qdd0)
        if isinstance(arc, str):
            return arc
        if back_to is None:
            return arc[1], arc
        q_on = state[0] + state[1] * limits.margin_s
        back = plan_joint_move(q_on, back_to, drive.limits_for(q_on, back_to), speed_fraction,
                               qd_start=state[1])  # fmt: skip
        return (arc[1] + limits.margin_s + back.trajectory.duration if back.ok else np.inf), arc

    plan, got = soonest_likely(plans, nearest_within, attempt, "no arc throw planned")
    if plan is None:
        return TossOutcome(False, got), None
    trajectory, t_release = got
    drive.servo.follow(trajectory, d.time)
    # Opened at the release state, not the gripper's delay before it as on the line: an item
    # leaves at the velocity the TCP had as the pads began to part (their grip fades over the
    # 8 ms they take), and on the arc that velocity turns. Opened 12 ms early, items flew 3° off
    # heading, about 1° per rad/s of the base's turn, both ways round (11 throws of 4 kinds).
    t_open = t_release
    t_run = trajectory.duration if ride_out else t_release + limits.margin_s
    return let_go(station, item, t_open, t_run, rim_z, watch_s, d.time), plan
