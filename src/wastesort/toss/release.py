"""The toss as the conveyor paper makes it: a straight move_L line at elevation θ toward the bin,
with the gripper opened on the way so that the item leaves at the speed that lands it on the
bin's centre.

The line starts at p_S (above the belt's height by at least `min_height_m`, at least
`min_radius_m` from the base) and never passes `boundary_m` from the base in plan view (the
paper's safety plane). Along it the tool accelerates to the release speed v, cruises while the
gripper opens (the Robotiq 2F-85 takes `open_delay_s` to let go), and brakes to a stop:

    s_open = s_R − v·t_open,   s_open ≥ d_acc(v),   s_R + v·t_margin + d_brake(v) ≤ L,

with d(v) the jerk-limited distance to reach v from rest (or to stop from it). Each release
point s_R on the line needs its own v(s_R) (ballistics.release_speed); the planner takes the
latest feasible one, nearest the bin, where the needed speed and so every error is smallest.
θ is chosen by maximising the chance of landing in the opening under Gaussian release noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wastesort.motion.trajectory import ramp_distance

from .ballistics import ReleaseNoise, direction, hit_probability, release_speed


@dataclass(frozen=True)
class TossLimits:
    v_max: float = 2.0  # m/s along the line
    a_max: float = 12.0
    j_max: float = 200.0
    min_height_m: float = 0.15  # of the start above the belt (the conveyor paper)
    min_radius_m: float = 0.2  # of the start from the base axis
    boundary_m: float = 0.7  # the tool stays within this distance of the base axis
    # From the open command until the item leaves the 2F-85's pads: 8–14 ms in MuJoCo over
    # eight held items (docs/design/toss.md); the paper's pneumatic gripper took 0.2 s.
    open_delay_s: float = 0.012
    margin_s: float = 0.02  # cruise kept after the release, for a late release
    # The arc's stop after that brakes as a move at this fraction of full speed would (a·f²,
    # j·f³: 8 rad/s² of the UR5e shoulder's 25). At the full limits the hand slowed faster than
    # the item fell out of the open pads, and a pad caught it (docs/design/toss.md).
    stop_fraction: float = 0.57
    # Where the tool can go, pointing down: a ball about a point below the shoulder (the wrist
    # sits above the TCP), in W; the default is no bound.
    reach_center_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reach_m: float = np.inf


@dataclass(frozen=True)
class TossPlan:
    """The line p_start_W + s·u_W and the arc lengths where things happen on it."""

    theta: float
    p_start_W: np.ndarray
    u_W: np.ndarray
    speed: float  # at release
    s_open: float  # the open command goes out
    s_release: float  # the item leaves the pads
    s_cruise_end: float
    s_stop: float
    hit_probability: float

    @property
    def p_release_W(self) -> np.ndarray:
        return self.p_start_W + self.s_release * self.u_W

    @property
    def v_release_W(self) -> np.ndarray:
        return self.speed * self.u_W


@dataclass(frozen=True)
class BinTarget:
    """Where the item should come down: the centre of the bin's opening, at its rim height."""

    p_W: np.ndarray
    yaw: float
    half_opening: tuple[float, float]


def _exit(a: float, b: float, c: float) -> float:
    """The larger root of a s² + b s + c (the line leaving a quadric it starts inside)."""
    if c > 0:
        return 0.0
    if a < 1e-12:
        return np.inf
    return float((-b + np.sqrt(b * b - 4 * a * c)) / (2 * a))


def line_length(p_S: np.ndarray, u: np.ndarray, limits: TossLimits) -> float:
    """How far the line from p_S along u runs before it leaves the cylinder of radius
    boundary_m about the base's vertical axis (the base at the origin of W) or the reach ball."""
    in_plan = _exit(
        u[0] ** 2 + u[1] ** 2, 2 * p_S[:2] @ u[:2], p_S[:2] @ p_S[:2] - limits.boundary_m**2
    )
    r = p_S - np.asarray(limits.reach_center_W)
    if not np.isfinite(limits.reach_m):
        return in_plan
    return min(in_plan, _exit(1.0, 2 * r @ u, r @ r - limits.reach_m**2))


def plan_release(
    p_S: np.ndarray,
    target: BinTarget,
    theta: float,
    limits: TossLimits,
    noise: ReleaseNoise,
    flight_ratio: float = 1.0,
) -> TossPlan | None:
    """The toss at elevation θ from p_S, or None if no release on the line lands on the target
    within the limits. An item that flies as if released at `flight_ratio` times the commanded
    speed (a learned residual, `residual.py`) is thrown that much faster."""
    p_S = np.asarray(p_S, float)
    u = direction(theta, target.p_W - p_S)
    L = min(line_length(p_S, u, limits), 2.0)
    s = np.linspace(0.0, L, 200)[::-1]  # latest first
    for s_R in s:
        p_R = p_S + s_R * u
        v_fly = release_speed(p_R, target.p_W, theta)
        if v_fly is None or v_fly / flight_ratio > limits.v_max:
            continue
        v = v_fly / flight_ratio
        acc = float(ramp_distance(v, limits.a_max, limits.j_max))
        s_open = s_R - v * limits.open_delay_s
        s_cruise_end = s_R + v * limits.margin_s
        s_stop = s_cruise_end + acc
        if s_open >= acc and s_stop <= L:
            p_hit = hit_probability(
                p_R, v_fly * u, target.p_W, target.yaw, target.half_opening, noise
            )
            return TossPlan(theta, p_S, u, v, s_open, s_R, s_cruise_end, s_stop, p_hit)
    return None


def best_toss(
    p_S: np.ndarray,
    target: BinTarget,
    limits: TossLimits = TossLimits(),
    noise: ReleaseNoise = ReleaseNoise(),
    thetas_deg: np.ndarray = np.arange(15.0, 75.1, 1.0),
) -> tuple[list[TossPlan], list[tuple[float, float]]]:
    """The feasible tosses over the θ grid, most likely hit first, and the sweep (θ in degrees,
    hit probability; 0 where no release is feasible), as the conveyor paper's Fig. 8. Of equally
    likely hits (to 0.1 %) the slower throw comes first: it asks less of the arm."""
    plans = [plan_release(p_S, target, float(np.radians(d)), limits, noise) for d in thetas_deg]
    sweep = [(float(d), p.hit_probability if p else 0.0) for d, p in zip(thetas_deg, plans)]
    feasible = [p for p in plans if p is not None]
    return sorted(feasible, key=lambda p: (-round(p.hit_probability, 3), p.speed)), sweep
