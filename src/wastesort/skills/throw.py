"""Tossing a held item with a station's arm: to the toss start, along the planned line, open
the gripper on the way, and watch where the item comes down.

Everything physical is MuJoCo's: the pads let go as they open, air drag acts in flight (the
fluid model is on in every world), and the item lands in a bin, on its rim, or on the floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from wastesort.motion.cartesian import line_in_joint_space, plan_toss_line
from wastesort.motion.trajectory import plan_joint_move
from wastesort.toss.ballistics import ReleaseNoise
from wastesort.toss.release import BinTarget, TossLimits, TossPlan, plan_release
from wastesort.world.parts import WALL_M, BinSite

from .pick import SPEED_FRACTION, follow, solve_in_branch

CLOSING_IN_TCP = (0.0, 1.0, 0.0)  # the parallel grippers' closing axis in their TCP frame


@dataclass(frozen=True)
class TossOutcome:
    thrown: bool  # the arm ran the toss (start reachable, line within the joint limits)
    reason: str = ""
    held_at_open: bool = False  # the pads still held the item when the open command went out
    t_release: float = np.nan  # seconds from the open command until both pads let go
    p_release_W: np.ndarray | None = None  # the item's centre when it left the pads
    v_release_W: np.ndarray | None = None  # and its velocity
    p_land_W: np.ndarray | None = None  # where it came down through the target's height
    bin: str | None = None  # the bin it rests in, None if none
    arm_s: float = np.nan  # from the throw's first move until the arm is at rest, or handed on


@dataclass(frozen=True)
class TossGrid:
    """Where toss lines may start, relative to the bin's bearing from the base, and at what
    elevations: the search space of `plan_bin_tosses`. Starts sit 0.17 m or more above the belt
    (the paper asks ≥ 0.15 m) and well beyond its 0.2 m from the base; lines that leave the
    bearing sideways let the base joint carry the tool, which the UR5e does fastest."""

    radius_m: tuple[float, ...] = (0.5, 0.58)
    above_belt_m: tuple[float, ...] = (0.17, 0.25)
    bearing_deg: tuple[float, ...] = (-70.0, -50.0, 50.0, 70.0)
    theta_deg: tuple[float, ...] = tuple(float(t) for t in range(6, 61, 2))


def toss_limits(station) -> TossLimits:
    """The UR5e's toss limits on the conveyor's stand: its TCP, pointing down, reaches within
    0.75 m of a point 0.09 m below the mount (found by IK over a grid of heights and radii;
    lines beyond it end in IK failures or the elbow's speed limit)."""
    return TossLimits(reach_center_W=(0.0, 0.0, station.layout.belt_top_z - 0.09), reach_m=0.75)


def bin_target(station, site: BinSite, item_radius_m: float = 0.04) -> BinTarget:
    """The centre of a bin's opening at its rim height, the opening shrunk by an item's radius."""
    m, d = station.scene.model, station.scene.data
    b = m.body(site.body).id
    R = d.xmat[b].reshape(3, 3)
    p_W = d.xpos[b] + R[:, 2] * site.size[2]
    half = tuple(site.size[k] / 2 - WALL_M - item_radius_m for k in (0, 1))
    return BinTarget(p_W, float(np.arctan2(R[1, 0], R[0, 0])), half)


def toss_starts(station, target: BinTarget, grid: TossGrid) -> list[np.ndarray]:
    """The grid's start points for tosses at `target`, in W."""
    bearing = np.arctan2(target.p_W[1], target.p_W[0])
    return [
        np.array([r * np.cos(bearing + o), r * np.sin(bearing + o), station.belt.top_z + dz])
        for r in grid.radius_m
        for dz in grid.above_belt_m
        for o in np.radians(grid.bearing_deg)
    ]


def _likelier(p: TossPlan) -> tuple[float, float]:
    """Sort key: the likelier hit first; of equal ones, the slower throw."""
    return (-round(p.hit_probability, 3), p.speed)


def plan_bin_tosses(
    station,
    target: BinTarget,
    limits: TossLimits,
    noise: ReleaseNoise,
    grid: TossGrid = TossGrid(),
    closing_in_tcp=CLOSING_IN_TCP,
    keep: int = 3,
    flight_ratio: float = 1.0,
) -> list[TossPlan]:
    """The `keep` most likely hits over the grid (of equal ones, the slower throws) that the arm
    can follow within its joint limits, for items that fly at `flight_ratio` of the commanded
    speed. Checking a line costs an IK per knot, so this is done once per bin (and ratio) and the
    result reused for every item thrown there."""
    plans = []
    for p_S in toss_starts(station, target, grid):
        for theta in np.radians(grid.theta_deg):
            plan = plan_release(p_S, target, float(theta), limits, noise, flight_ratio)
            if plan is not None:
                plans.append(plan)
    plans.sort(key=_likelier)
    feasible = []
    # Checked from the ready pose, not from wherever the arm is: the result is cached for the
    # process, and would otherwise depend on what the process ran before.
    q_ready = np.asarray(station.layout.arm_ready, float)
    for p in plans:
        if can_follow(station, p, limits, closing_in_tcp, q_ready):
            feasible.append(p)
            if len(feasible) == keep:
                break
    return feasible


_BOOK: dict[tuple, list[TossPlan]] = {}  # per process: tosses found for each bin and ratio


def tosses_for(station, target: BinTarget, flight_ratio: float = 1.0) -> list[TossPlan]:
    """The bin's feasible tosses for items flying at `flight_ratio` of the commanded speed (a
    kind that flies short is thrown faster, which may need other lines than the plain ones),
    searched once per process for each bin and ratio."""
    key = (station.layout.belt_top_z, *np.round(target.p_W, 4), flight_ratio)
    if key not in _BOOK:
        _BOOK[key] = plan_bin_tosses(
            station, target, toss_limits(station), ReleaseNoise(), keep=8,
            flight_ratio=flight_ratio,
        )  # fmt: skip
    return _BOOK[key]


def at_ratio(
    plans: list[TossPlan], target: BinTarget, limits: TossLimits, noise: ReleaseNoise, ratio: float
) -> list[TossPlan]:
    """The same lines (start and θ) re-solved for an item flying at `ratio` of the commanded
    speed: cheap, where a fresh search per ratio costs seconds; `toss` checks each still fits
    the joint limits before it runs one."""
    out = [plan_release(p.p_start_W, target, p.theta, limits, noise, ratio) for p in plans]
    return sorted((p for p in out if p is not None), key=_likelier)


def can_follow(
    station, plan: TossPlan, limits: TossLimits, closing_in_tcp=CLOSING_IN_TCP, q0=None
) -> bool:
    """Can the arm, from q0 (where it stands now if None), run this toss within its limits?"""
    q0 = station.drive.state.q(station.scene.data) if q0 is None else q0
    swing = _swing(station.drive, plan, q0, closing_in_tcp, limits, station.layout.arm_ready)
    return not isinstance(swing, str)


def base_turned(R_W: np.ndarray, p_from_W, p_to_W, p_W_base=(0.0, 0.0, 0.0)) -> np.ndarray:
    """R_W carried about the vertical by the base's turn from p_from_W's bearing to p_to_W's (both
    from the base at p_W_base): the heading a tool pointing down keeps in the base's frame when
    the wrist's last joint holds."""
    a = np.asarray(p_from_W, float)[:2] - np.asarray(p_W_base, float)[:2]
    b = np.asarray(p_to_W, float)[:2] - np.asarray(p_W_base, float)[:2]
    turn = np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])
    c, s = np.cos(turn), np.sin(turn)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_W


def toss_rotations(u_W: np.ndarray, R_now: np.ndarray, closing_in_tcp) -> list[np.ndarray]:
    """The tool pointing straight down with its closing axis level, across or along the throw,
    nearest R_now first. Either way the opening pads push the item to neither side: across, they
    part sideways; along, the front pad runs ahead of the item and the rear one falls back. Four
    headings a quarter turn apart leave the wrist at most an eighth of a turn from R_now, where
    across alone asks up to a quarter: that made the last wrist joint the slowest one of the
    move from grasp to toss."""
    z = np.array([0.0, 0.0, -1.0])
    across = np.cross([0.0, 0.0, 1.0], u_W)
    across /= np.linalg.norm(across)
    along = np.cross(across, z)
    c = np.asarray(closing_in_tcp, float)
    out = []
    for y in (across, -across, along, -along):
        # Columns of R_WT so that R_WT @ closing_in_tcp = y and R_WT @ e_z = z.
        x = np.cross(y, z) if abs(c[1]) > 0.5 else y
        out.append(np.stack([x, np.cross(z, x), z], 1))
    return sorted(out, key=lambda R: -np.trace(R_now.T @ R))


def tool_pose(p_W: np.ndarray, R_W: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R_W, p_W
    return X


def toss(
    station,
    item: int,
    plans: list[TossPlan],
    rim_z: float,
    closing_in_tcp=CLOSING_IN_TCP,
    limits: TossLimits = TossLimits(),
    watch_s: float = 2.0,
    speed_fraction: float = SPEED_FRACTION,
    nearest_within: float | None = None,
) -> tuple[TossOutcome, TossPlan | None]:
    """Run the first of `plans` the arm can follow within its joint limits, with `item` in the
    hand; `rim_z` is the height at which the landing point is taken (the target bin's rim).
    With `nearest_within`, of the plans whose chance of a hit is within that of the best one
    the arm can follow, the one whose start the arm reaches soonest from where it is: the toss
    starts from where the grasp ended, not from a fixed pose. With `watch_s` = 0 it returns as
    the line ends, the item still in the air."""
    drive, d = station.drive, station.scene.data
    q0 = drive.state.q(d)

    def attempt(plan):
        swing = _swing(drive, plan, q0, closing_in_tcp, limits, station.layout.arm_ready)
        if isinstance(swing, str):
            return swing
        move = plan_joint_move(q0, swing[0], drive.limits_for(q0, swing[0]), speed_fraction)
        return (move.trajectory.duration, (move, swing)) if move.ok else move.reason

    plan, got = soonest_likely(plans, nearest_within, attempt, "no toss planned")
    if plan is None:
        return TossOutcome(False, got), None
    move, (start, line, t_open) = got
    t_began = d.time
    follow(station, move, settle_s=0.05)
    drive.servo.follow(line, d.time)
    return let_go(station, item, t_open, line.duration, rim_z, watch_s, t_began), plan


def soonest_likely(plans: list, nearest_within: float | None, attempt, none_reason: str):
    """Of `plans` (likeliest hit first), the one `attempt` can run soonest among those whose
    chance of a hit is within `nearest_within` of the first it can run (that one alone with
    None): (plan, what `attempt` gave for it). `attempt(plan)` gives (seconds until the throw
    lets go or starts, anything) or why not; (None, the last reason) if no plan runs."""
    reason, chosen, best_p = none_reason, None, None
    for plan in plans:
        if best_p is not None and (
            nearest_within is None or plan.hit_probability < best_p - nearest_within
        ):
            break
        got = attempt(plan)
        if isinstance(got, str):
            reason = got
            continue
        best_p = plan.hit_probability if best_p is None else best_p
        if chosen is None or got[0] < chosen[0]:
            chosen = (got[0], plan, got[1])
    return (None, reason) if chosen is None else chosen[1:]


def let_go(
    station,
    item: int | None,
    t_open: float,
    t_run: float,
    rim_z: float,
    watch_s: float,
    t_began: float,
) -> TossOutcome:
    """With the arm on a throw that runs `t_run` from now: the open command `t_open` from now,
    then watch the item leave the pads, come down through `rim_z` and come to rest (for
    `watch_s` after the throw ends). `t_began`: when the throw's first move began. The watching
    is the books' (the simulator's truth); `item` None watches nothing."""
    sc, gripper = station.scene, station.drive.gripper
    d = sc.data
    arm_s = d.time - t_began + t_run
    steps = lambda s: range(round(s / sc.model.opt.timestep))  # noqa: E731
    for _ in steps(t_open):
        station.step()
    if item is None:  # the hand holds what the books cannot name: throw it, watch nothing
        held_at_open = gripper.holds(d)
        gripper.open(d)
        for _ in steps(t_run - t_open + watch_s):
            station.step()
        return TossOutcome(True, "", held_at_open, arm_s=arm_s)
    body = sc.item_body[item]
    held_at_open = touches_pads(gripper, d, body)  # else it slipped out on the way
    gripper.open(d)
    t0, released = d.time, None
    p_prev, p_land = sc.p_W(item), None
    for _ in steps(t_run - t_open + watch_s):
        station.step()
        p = sc.p_W(item)
        if released is None and not touches_pads(gripper, d, body):
            released = (d.time - t0, p.copy(), _linear_velocity(sc.model, d, body))
        if p_land is None and released and p_prev[2] >= rim_z > p[2]:
            f = (p_prev[2] - rim_z) / (p_prev[2] - p[2])
            p_land = p_prev + f * (p - p_prev)
        p_prev = p
    rest = sc.p_W(item)
    in_bin = next((b.name for b in sc.bins if b.contains(sc.model, d, rest)), None)
    t_rel, p_rel, v_rel = released or (np.nan, None, None)
    return TossOutcome(True, "", held_at_open, t_rel, p_rel, v_rel, p_land, in_bin, arm_s)


def _swing(drive, plan: TossPlan, q0, closing_in_tcp, limits: TossLimits, q_ready=None):
    """(start joints, the line in joint space, time of the open command), or why not."""
    X_now = drive.ik.fk(q0)
    # Nearest the heading the base's own turn brings the tool to, since a heading differs from
    # that by the last wrist joint's turn; nearest in W, that turn would be as large as the base's.
    R_ref = base_turned(X_now[:3, :3], X_now[:3, 3], plan.p_start_W)
    for R in toss_rotations(plan.u_W, R_ref, closing_in_tcp):
        swing = _swing_at(drive, plan, R, q0, limits, q_ready)
        if not isinstance(swing, str):
            return swing
    return swing


def _swing_at(drive, plan: TossPlan, R: np.ndarray, q0, limits: TossLimits, q_ready):
    ik = solve_in_branch(drive, tool_pose(plan.p_start_W, R), q0, q_ready)
    if ik is None:
        return "toss start unreachable"
    # The tool turns with the base about the vertical: holding its heading in W instead would
    # ask the last wrist joint to spin against the base at the base's rate.
    R_stop = base_turned(R, plan.p_start_W, plan.p_start_W + plan.s_stop * plan.u_W)
    line, t_open = plan_toss_line(
        plan.p_start_W, plan.u_W, R, R_stop, plan.speed, plan.s_open, plan.s_cruise_end,
        plan.s_stop, limits.a_max, limits.j_max,
    )  # fmt: skip
    swing = line_in_joint_space(drive.ik, line, ik.q)
    if not swing.ok:
        return swing.reason
    return ik.q, swing.trajectory, t_open


def touches_pads(gripper, d: mujoco.MjData, body: int) -> bool:
    _, _, left, right = gripper.pad_forces(d)
    return body in left or body in right


def _linear_velocity(m: mujoco.MjModel, d: mujoco.MjData, body: int) -> np.ndarray:
    v = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, v, 0)
    return v[3:].copy()
