"""The torques the UR5e's plans ask for, against its datasheet joint torques, in the real station:
the acceleration limits it plans with are ours (UR publishes only torques), so this is their
check."""

import dataclasses

import numpy as np
import pytest

from wastesort import stations
from wastesort.errors import ConfigError
from wastesort.motion.limits import InertiaBudget
from wastesort.motion.torque import TorqueCheck
from wastesort.motion.trajectory import plan_joint_move
from wastesort.skills.pick import solve_in_branch
from wastesort.world.config_file import station_layout


@pytest.fixture(scope="module")
def station():
    layout = station_layout("conveyor", items=1, items_on_belt=0, feed_rate=0.0)
    return stations.build("conveyor", layout, seed=0)


def _tool_down(st, yaw: float, p_W) -> np.ndarray | None:
    """The arm's joints (in its ready pose's branch) with the tool pointing down at p_W, turned
    `yaw` about the vertical; None where IK finds none."""
    c, s, ready = np.cos(yaw), np.sin(yaw), np.asarray(st.layout.arm_ready, float)
    X = np.eye(4)
    X[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = p_W
    ik = solve_in_branch(st.drive, X, ready, ready)
    return None if ik is None else ik.q


def _faster(limits, a_factor, j_factor):
    """`limits` with a_max and j_max multiplied by the factors (one, or one per joint)."""
    return dataclasses.replace(limits, a_max=tuple(np.multiply(limits.a_max, a_factor)),
                               j_max=tuple(np.multiply(limits.j_max, j_factor)))  # fmt: skip


def _pre_grasps(st, n: int, seed: int) -> list[np.ndarray]:
    """Joints with the tool pointing down over the belt's pick window, at random headings and
    heights: where the main job's moves start and end."""
    rng, out = np.random.default_rng(seed), []
    while len(out) < n:
        yaw = rng.uniform(-np.pi, np.pi)
        p_W = [rng.uniform(-0.55, 0.35), st.belt.y_center + rng.uniform(-0.2, 0.2),
               st.belt.top_z + rng.uniform(0.1, 0.3)]  # fmt: skip
        q = _tool_down(st, yaw, p_W)
        if q is not None:
            out.append(q)
    return out


def test_at_rest_the_check_asks_for_the_gravity_torque_the_simulation_has(station):
    drive, d = station.drive, station.scene.data
    plan = plan_joint_move(drive.state.q(d), drive.state.q(d) + 1e-9, drive.servo.limits)
    check = TorqueCheck(station.scene.model, drive.state, drive.servo.limits)
    gravity = np.abs(drive.state.bias(d)) / np.asarray(drive.servo.limits.tau_max)
    assert gravity[1] > 0.02  # the shoulder holds the arm up (7 N·m at the ready pose)
    np.testing.assert_allclose(check.peak_ratio(d, plan.trajectory), gravity, atol=0.01)


def test_a_payload_in_the_hand_loads_the_shoulder(station):
    drive, d = station.drive, station.scene.data
    plan = plan_joint_move(drive.state.q(d), drive.state.q(d) + 1e-9, drive.servo.limits)
    model, limits = station.scene.model, drive.servo.limits
    empty = TorqueCheck(model, drive.state, limits).peak_ratio(d, plan.trajectory)
    loaded = TorqueCheck(model, drive.state, limits, payload_kg=0.5).peak_ratio(d, plan.trajectory)
    assert loaded[1] > empty[1] + 0.005  # 0.5 kg at ≥ 0.3 m out: ≥ 1.5 N·m of 150


def test_full_speed_moves_over_the_belt_stay_within_the_ur5e_torques(station):
    """Moves between pick poses at the planning limits, holding the heaviest item (a 0.49 kg
    glass bottle), need less than every joint's torque; at four times the acceleration and
    jerk limits some need more, so the check can fail."""
    drive, d = station.drive, station.scene.data
    limits = drive.servo.limits
    check = TorqueCheck(station.scene.model, drive.state, limits, payload_kg=0.5)
    fast = _faster(limits, 4.0, 16.0)
    q = _pre_grasps(station, 16, seed=5)
    peaks, fast_peaks = [], []
    for q0, q1 in zip(q[::2], q[1::2]):
        for lim, out in ((limits, peaks), (fast, fast_peaks)):
            plan = plan_joint_move(q0, q1, lim)
            assert plan.ok, plan.reason
            out.append(check.peak_ratio(d, plan.trajectory).max())
    assert max(peaks) < 1.0, peaks
    assert max(fast_peaks) > 1.0, fast_peaks


def _out_over_the_bins(st) -> list[np.ndarray]:
    """Joints with the tool pointing down 0.75–0.85 m from the base, at the belt's height and
    0.1 m above it, all round the arm: where a place lets go over a bin, the arm at full reach."""
    poses = [_tool_down(st, b, [r * np.cos(b), r * np.sin(b), st.belt.top_z + dz])
             for r in (0.75, 0.85) for b in np.radians([-150, -100, -60])
             for dz in (0.0, 0.1)]  # fmt: skip
    return [q for q in poses if q is not None]


def test_each_joint_is_limited_by_what_its_own_torque_allows(station):
    """The acceleration limits are per joint. The base holds no weight, so it may accelerate
    faster than the shoulder, but its inertia grows with the reach: from pick poses out to full
    reach over a bin, holding 0.5 kg, its limit asks for more than 0.6 of its torque and less
    than 0.9 (0.82; the shoulder 0.80 at its own); at twice its limit, more than it has."""
    drive, d = station.drive, station.scene.data
    limits = drive.servo.limits
    check = TorqueCheck(station.scene.model, drive.state, limits, payload_kg=0.5)
    twice = np.array([2.0, 1, 1, 1, 1, 1])
    base_fast = _faster(limits, twice, twice)
    near, far = _pre_grasps(station, 8, seed=5), _out_over_the_bins(station)
    assert len(far) >= 4

    def peak(lim) -> np.ndarray:
        moves = [plan_joint_move(q0, q1, lim) for q0 in near for q1 in far]
        return np.max([check.peak_ratio(d, m.trajectory) for m in moves], axis=0)

    at_limit, fast = peak(limits), peak(base_fast)
    assert limits.a_max[0] > limits.a_max[1]
    assert 0.6 < at_limit[0] < 0.9 and at_limit[1] < 1.0, at_limit
    assert fast[0] > 1.0, fast


def test_the_base_accelerates_as_fast_as_its_torque_allows_at_each_pose(station):
    """The base's inertia over the belt is a quarter to three quarters of what it is at full
    reach, and its acceleration limit follows it (`PoseLimits`): between pick poses some moves
    may accelerate it faster than the box limit, and every move, near or out over a bin, holding
    0.5 kg, needs less than 0.9 of its torque. With the limit's cap everywhere the moves out to
    full reach would need more than the base has."""
    drive, d = station.drive, station.scene.data
    box = drive.servo.limits
    check = TorqueCheck(station.scene.model, drive.state, box, payload_kg=0.5)
    near, far = _pre_grasps(station, 8, seed=5), _out_over_the_bins(station)
    moves = list(zip(near[::2], near[1::2])) + [(q0, q1) for q0 in near for q1 in far]
    to_cap = np.array([drive.pose_limits.budget.a_max_cap / box.a_max[0], 1, 1, 1, 1, 1])
    capped = _faster(box, to_cap, to_cap)
    a_near = [drive.limits_for(q0, q1).a_max[0] for q0, q1 in moves[:4]]
    peaks = [check.peak_ratio(d, plan_joint_move(q0, q1, drive.limits_for(q0, q1)).trajectory)[0]
             for q0, q1 in moves]  # fmt: skip
    far_at_cap = [check.peak_ratio(d, plan_joint_move(q0, q1, capped).trajectory)[0]
                  for q0, q1 in moves[4:]]  # fmt: skip
    assert max(a_near) > 1.5 * box.a_max[0], a_near
    assert max(peaks) < 0.9, max(peaks)
    assert max(far_at_cap) > 1.0, max(far_at_cap)


def test_a_budget_outside_its_range_is_refused():
    with pytest.raises(ConfigError, match="torque_fraction"):
        InertiaBudget(joint=0, torque_fraction=1.2, a_max_cap=60.0, payload_kg=0.5)
    with pytest.raises(ConfigError, match="a_max_cap"):
        InertiaBudget(joint=0, torque_fraction=0.85, a_max_cap=0.0, payload_kg=0.5)


def test_the_servo_counts_the_time_a_plan_asks_beyond_the_torques(station):
    drive, d = station.drive, station.scene.data
    q0, q1 = _pre_grasps(station, 2, seed=7)
    limits = drive.servo.limits

    def run(lim) -> float:
        drive.servo.hold(q0)
        station.run(0.5)
        drive.servo.demand.clipped_s = 0.0
        plan = plan_joint_move(drive.state.q(d), q1, lim)
        drive.servo.follow(plan.trajectory, d.time)
        station.run(plan.trajectory.duration + 0.2)
        return drive.servo.demand.clipped_s

    assert run(limits) == 0.0
    too_fast = _faster(limits, 6.0, 36.0)
    assert run(too_fast) > 0.0
    assert drive.servo.demand.peak_ratio.max() > 1.0
