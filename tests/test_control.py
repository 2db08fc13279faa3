"""Torque control, trajectory tracking and grasping in real MuJoCo stations."""

import numpy as np
import pytest

from wastesort import stations
from wastesort.bench.motion import track_moves
from wastesort.grasp.hand import robotiq_2f85
from wastesort.motion.trajectory import plan_joint_move
from wastesort.world.config_file import station_layout


def test_tracking_reaches_within_5mm_and_respects_limits():
    result = track_moves("conveyor", moves=3, seed=1)
    assert result.moves >= 2
    assert result.ee_error_mm_max <= 5.0
    assert result.limit_violations == 0


def _move_tcp_to(st, X_goal, seconds_after=0.3):
    drive, d = st.drive, st.scene.data
    ik = drive.ik.solve(X_goal, drive.state.q(d))
    assert ik.ok, ik.reason
    plan = plan_joint_move(drive.state.q(d), ik.q, drive.servo.limits, 0.5)
    assert plan.ok, plan.reason
    drive.servo.follow(plan.trajectory, d.time)
    st.run(plan.trajectory.duration + seconds_after)


def _grip_scene(kind="drink_can"):
    layout = station_layout(
        "conveyor", belt_speed=0.0, items=1, items_on_belt=0, feed_rate=0.0, kinds=(kind,)
    )
    st = stations.build("conveyor", layout, seed=3)
    d = st.scene.data
    X_ready = st.drive.state.X_WG(d)
    item = st.scene.items[0]
    height = item.extents[2]
    # Upright, right under the gripper, on the stopped belt.
    p = (X_ready[0, 3], X_ready[1, 3], layout.belt_top_z + height / 2 + 0.002)
    st.scene.set_item_pose(0, p)
    st.scene.model.body_gravcomp[st.scene.item_body[0]] = 0.0
    st.run(0.3)
    return st, X_ready, height


def _mean_pad_forces(st, seconds):
    """Each pad's normal force averaged over every step of `seconds`, as a force sensor's
    filter would read it: while the no-slip pass runs, each step's forces jitter by about ±1 N at
    20 N (18.6 to 21.1 N on the lesser pad over 0.25 s) while the actuator force stays constant."""
    d, dt = st.scene.data, st.scene.model.opt.timestep
    forces = []
    for _ in range(round(seconds / dt)):
        st.run(dt)
        forces.append(st.drive.gripper.pad_forces(d)[:2])
    return tuple(np.mean(forces, axis=0))


@pytest.mark.parametrize("force_n", [3.0, 20.0])
def test_gripper_holds_its_grip_force_and_lifts_a_can(force_n):
    st, X_ready, height = _grip_scene()
    d = st.scene.data
    p_item = st.scene.p_W(0)
    X_grasp = X_ready.copy()
    X_grasp[:3, 3] = p_item + [0, 0, 0.02]
    _move_tcp_to(st, X_grasp)
    st.drive.gripper.close(force_n)
    st.run(0.9)
    fl, fr = _mean_pad_forces(st, 0.1)
    # Held at its target: the servo alone would push at its force limit, about 49 N a pad. The
    # grip holds the lesser pad's force.
    assert abs(min(fl, fr) - force_n) <= 0.5
    assert max(fl, fr) <= force_n + 1.0
    assert st.drive.gripper.held_body(d) == st.scene.item_body[0]
    assert st.drive.gripper.holds(d)  # what the robot senses agrees
    _move_tcp_to(st, X_ready)
    assert st.scene.p_W(0)[2] > p_item[2] + 0.1  # lifted with the gripper
    assert st.drive.gripper.held_body(d) == st.scene.item_body[0]
    assert st.drive.gripper.holds(d)
    assert st.scene.model.opt.noslip_iterations > 0  # while the pads hold
    st.drive.gripper.open(d)
    assert st.scene.model.opt.noslip_iterations == 0


@pytest.mark.parametrize("kind", ["drink_can", "plastic_bottle"])
def test_pads_that_hit_an_item_at_speed_keep_hold_of_it(kind):
    """From a preshape 2 cm wider than the item, as the run closes, the fingers reach it at
    speed. Once both pads are on it they stay on it, at most a few steps without their grip,
    and reach the grip force."""
    st, X_ready, _ = _grip_scene(kind)
    g, d = st.drive.gripper, st.scene.data
    p_item = st.scene.p_W(0)
    X_grasp = X_ready.copy()
    X_grasp[:3, 3] = p_item + [0, 0, 0.02]
    _move_tcp_to(st, X_grasp)
    width = float(min(st.scene.items[0].extents[:2]))
    g.preshape(d, 1.0 - (width + 0.02) / robotiq_2f85().max_stroke)
    st.run(0.5)
    g.close(25.0)
    held = []
    for _ in range(200):  # 0.4 s
        st.run(st.scene.model.opt.timestep)
        held.append(g.held_body(d, 5.0) is not None)
    first = held.index(True)
    assert first * st.scene.model.opt.timestep < 0.35
    assert held[first:].count(False) <= 5
    assert min(_mean_pad_forces(st, 0.05)) >= 20.0


def test_what_the_gripper_holds_is_decided_from_its_pad_forces_and_gap_alone():
    """The robot's reading of its hand: pad forces and the finger gap, no body identities. Two
    different bodies under the pads are held as one item is; a lone pad's force is not a grip."""
    from wastesort.motion.gripper import EMPTY_MARGIN_M, GripReading, reading_holds

    st, _, _ = _grip_scene()
    closed = st.drive.gripper.pads.closed_gap_m
    assert reading_holds(GripReading(5.0, 5.0, closed + 0.03), 0.5, closed)
    assert not reading_holds(GripReading(5.0, 0.2, closed + 0.03), 0.5, closed)
    assert not reading_holds(GripReading(5.0, 5.0, closed + EMPTY_MARGIN_M / 2), 0.5, closed)


def test_empty_close_holds_nothing():
    st, _, _ = _grip_scene()
    st.drive.gripper.close(3.0)
    st.run(1.0)
    d = st.scene.data
    assert st.drive.gripper.held_body(d) is None
    # Pads pressed on each other press on nothing that counts, and the fingers met.
    reading = st.drive.gripper.read(d)
    assert reading.left_n == reading.right_n == 0.0
    assert reading.gap_m <= st.drive.gripper.pads.closed_gap_m + 1e-3
    assert not st.drive.gripper.holds(d)
    assert st.scene.model.opt.noslip_iterations == 0  # pads on each other hold nothing
    assert d.ctrl[st.drive.gripper.act] == st.drive.gripper.pads.closed_ctrl  # ran to the end stop


def test_unreachable_target_leaves_the_arm_still():
    st = stations.build("pedestals", station_layout("pedestals"), seed=0)
    d = st.scene.data
    q0 = st.drive.state.q(d)
    X = st.drive.state.X_WG(d)
    X[:3, 3] += [3.0, 0, 0]
    ik = st.drive.ik.solve(X, q0)
    assert not ik.ok and ik.reason
    bad = plan_joint_move(q0, np.full_like(q0, np.nan), st.drive.servo.limits)
    assert not bad.ok and "nan" in bad.reason.lower()
    st.run(0.5)
    assert np.abs(st.drive.state.q(d) - q0).max() < 1e-6


def test_move_L_keeps_the_tool_on_the_straight_line():
    from wastesort.motion.cartesian import line_in_joint_space, plan_line

    st = stations.build("conveyor", station_layout("conveyor", items=1, items_on_belt=0), seed=0)
    d, drive = st.scene.data, st.drive
    X0 = drive.state.X_WG(d)
    p1 = X0[:3, 3] + [0.3, 0.1, -0.1]
    line = plan_line(X0[:3, 3], p1, X0[:3, :3], X0[:3, :3], v_max=0.5, a_max=3.0, j_max=30.0)
    plan = line_in_joint_space(drive.ik, line, drive.state.q(d))
    assert plan.ok, plan.reason
    drive.servo.follow(plan.trajectory, d.time)
    u = (p1 - X0[:3, 3]) / np.linalg.norm(p1 - X0[:3, 3])
    off_line = []
    for _ in range(int((plan.trajectory.duration + 0.3) / st.scene.model.opt.timestep)):
        st.step()
        r = drive.state.X_WG(d)[:3, 3] - X0[:3, 3]
        off_line.append(np.linalg.norm(r - (r @ u) * u))
    assert max(off_line) < 0.005
    assert np.linalg.norm(drive.state.X_WG(d)[:3, 3] - p1) < 0.005


def test_move_L_knot_rates_agree_with_the_knots_and_keep_accelerations_near_the_limits():
    # The knots hold the tool's orientation as well as its position: rates that solve only the
    # translational rows of J are about 1 rad/s off, and the quintics between the knots then
    # ask for some 300 rad/s²; with all six rows, 15–22, held here under 32 (a tenth of that).
    from wastesort.motion.cartesian import carried, line_in_joint_space, plan_line

    st = stations.build("conveyor", station_layout("conveyor", items=1, items_on_belt=0), seed=0)
    d, drive = st.scene.data, st.drive
    X0 = drive.state.X_WG(d)
    down = plan_line(X0[:3, 3], X0[:3, 3] - [0.0, 0.0, 0.1], X0[:3, :3], X0[:3, :3], 0.5, 4.0, 60.0)
    plan = line_in_joint_space(drive.ik, carried(down, [1.0, 0.0, 0.0], 0.2), drive.state.q(d))
    assert plan.ok, plan.reason
    segments = plan.trajectory.segments
    knots = np.array([s.at(0.0)[0] for s in segments])
    rates = np.array([s.at(0.0)[1] for s in segments])
    dt = segments[0].duration
    central = (knots[2:] - knots[:-2]) / (2 * dt)
    np.testing.assert_allclose(rates[1:-1], central, atol=0.05)
    qdd = plan.trajectory.sample(0.001)[3]
    assert np.abs(qdd).max() < 32.0


def test_move_L_ends_without_a_sliver_of_a_segment():
    # A 10 cm descent at 0.5 m/s and 8 m/s² lasts 0.3025 s: knots every 20 ms would leave a 2.5 ms
    # quintic at its end, between IK solutions it could not join smoothly (256 rad/s² there).
    from wastesort.motion.cartesian import carried, line_in_joint_space, plan_line

    st = stations.build("conveyor", station_layout("conveyor", items=1, items_on_belt=0), seed=0)
    d, drive = st.scene.data, st.drive
    X0 = drive.state.X_WG(d)
    p0, R = X0[:3, 3], X0[:3, :3]
    down = plan_line(p0, p0 - [0.0, 0.0, 0.1], R, R, 0.5, 8.0, 200.0)
    assert down.duration % 0.02 < 0.005  # the case: a grid that misses the end by a sliver
    plan = line_in_joint_space(drive.ik, carried(down, [1.0, 0.0, 0.0], 0.2), drive.state.q(d))
    assert plan.ok, plan.reason
    assert min(s.duration for s in plan.trajectory.segments) >= 0.01
    assert np.abs(plan.trajectory.sample(0.001)[3]).max() < 60.0


def test_cartesian_impedance_settles_on_its_target():
    from wastesort.motion.control import cartesian_impedance

    st = stations.build("pedestals", station_layout("pedestals"), seed=0)
    drive, d = st.drive, st.scene.data
    drive.enabled = False
    q_rest = drive.state.q(d)
    X_t = np.eye(4)
    X_t[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X_t[:3, 3] = st.pedestal_tops_W[1] + [0.0, 0.0, 0.3]
    for _ in range(int(3.0 / st.scene.model.opt.timestep)):
        tau = cartesian_impedance(drive.state, d, X_t, q_rest)
        drive.state.write(d, tau, drive.servo.limits)
        st.step()
    X = drive.state.X_WG(d)
    assert np.linalg.norm(X[:3, 3] - X_t[:3, 3]) < 0.005
    tcp_speed = np.linalg.norm((drive.state.jacobian(d) @ drive.state.qd(d))[:3])
    assert tcp_speed < 0.02  # the tool is still; the redundant iiwa may drift in its null space
