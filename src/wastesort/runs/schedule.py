"""Which item on the belt to pick next: the conveyor paper's future work, multi-target scheduling.

Every candidate's meeting time comes from `perceive.tracking.intercept`, with the time to reach
an item at p being the time-optimal joint move from where the arm is now to the pre-grasp over
p. Items the arm can no longer meet inside its pick window are let pass.

- `fifo`: the item furthest downstream that the arm can still meet (the paper's order: first
  come, first picked, so that fewer items run out of reach);
- `nearest`: the item the arm can meet soonest (greedy throughput).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wastesort.grasp.candidate import Grasp
from wastesort.motion.trajectory import plan_joint_move
from wastesort.perceive.tracking import Track, intercept
from wastesort.skills.pick import pre_grasp
from wastesort.stations.stage import start_state

SCHEDULES = ("fifo", "nearest")


@dataclass(frozen=True)
class Choice:
    index: int  # into the candidates
    t_meet: float  # when the arm reaches the pre-grasp over it
    p_meet_W: np.ndarray
    wait_s: float  # idle time before the move, while the item rides into the pick window


def time_to_reach(station, hand, grasp: Grasp, track: Track, speed_fraction: float):
    """T(p) for `intercept`: seconds of the joint move to the pre-grasp of `grasp`, shifted to
    p, from where the arm is now and how it moves; None where IK finds no pre-grasp."""
    drive, d = station.drive, station.scene.data
    q0, qd0, qdd0 = start_state(drive, d)

    def T(p_W: np.ndarray) -> float | None:
        X_WG = grasp.X_WG.copy()
        X_WG[:3, 3] += p_W - track.p_W
        best = pre_grasp(drive, hand, X_WG, q0, station.layout.arm_ready)
        if best is None:
            return None
        q1 = best[1].q
        move = plan_joint_move(q0, q1, drive.limits_for(q0, q1), speed_fraction, qd_start=qd0,
                               qdd_start=qdd0)  # fmt: skip
        return move.trajectory.duration if move.ok else None

    return T


def choose(
    station,
    hand,
    tracks: list[Track],
    grasps: list[Grasp],
    speed: float,
    window_x: tuple[float, float],
    pick_s: float,
    policy: str,
    speed_fraction: float,
) -> Choice | None:
    """The next item to pick, or None when the arm can meet none in its window. `pick_s` is how
    long the item rides while the arm goes down, closes and lifts: the meeting must leave it
    that much room before the window's downstream end."""
    t_now = station.scene.data.time
    x_lo, x_hi = window_x
    order = sorted(range(len(tracks)), key=lambda i: -tracks[i].at(t_now, speed)[0])
    best = None
    for i in order:
        tr = tracks[i]
        v = speed if tr.v_W is None else float(tr.v_W[0])
        x_now = tr.at(t_now, speed)[0]
        if x_now + v * pick_s > x_hi:
            continue  # gone before the arm could finish with it
        wait = max(0.0, (x_lo - x_now) / v) if v > 1e-3 and x_now < x_lo else 0.0
        if x_now < x_lo and wait == 0.0:
            continue  # upstream and not moving: never enters
        T = time_to_reach(station, hand, grasps[i], tr, speed_fraction)
        met = intercept(tr, speed, t_now + wait, T)
        if met is None:
            continue
        t_meet, p_meet = met
        if p_meet[0] + v * pick_s > x_hi:
            continue
        c = Choice(i, t_meet, p_meet, wait)
        if policy == "fifo":
            return c
        if best is None or c.t_meet < best.t_meet:
            best = c
    return best
