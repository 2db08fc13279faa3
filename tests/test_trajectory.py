"""Joint moves stay in their limits and end where asked; vias are passed C¹; lines stay straight."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wastesort.errors import ConfigError
from wastesort.motion.cartesian import plan_line
from wastesort.motion.limits import IIWA14, LIMITS, PANDA, UR5E
from wastesort.motion.trajectory import (
    QuinticSegment,
    median_plan_us,
    plan_joint_move,
    plan_quintic,
    plan_stop,
    plan_via,
)

TOL = 1e-6
ROBOTS = sorted(LIMITS)
FAST = settings(max_examples=25, deadline=None)


def _q_in_limits(lim):
    """Joint vectors drawn uniformly-ish inside lim's position box."""
    return st.tuples(*(st.floats(lo, hi) for lo, hi in zip(lim.q_min, lim.q_max))).map(np.array)


def _assert_within(traj, lim, f=1.0):
    _, Q, QD, QDD = traj.sample(traj.duration / 400 if traj.duration > 0 else 1.0)
    assert np.all(np.array(lim.q_min) - TOL <= Q) and np.all(np.array(lim.q_max) + TOL >= Q)
    assert np.all(np.abs(QD) <= np.array(lim.v_max) * f + TOL)
    assert np.all(np.abs(QDD) <= np.array(lim.a_max) * f**2 + TOL)


@pytest.mark.parametrize("robot", ROBOTS)
def test_joint_move_respects_limits_and_ends_at_rest(robot):
    lim = LIMITS[robot]

    @FAST
    @given(q0=_q_in_limits(lim), q1=_q_in_limits(lim), f=st.floats(0.1, 1.0))
    def check(q0, q1, f):
        res = plan_joint_move(q0, q1, lim, speed_fraction=f)
        assert res.ok, res.reason
        _assert_within(res.trajectory, lim, f)
        q_end, qd_end, _ = res.trajectory.at(res.trajectory.duration + 1.0)
        np.testing.assert_allclose(q_end, q1, atol=TOL)
        np.testing.assert_allclose(qd_end, 0.0, atol=TOL)

    check()


@pytest.mark.parametrize("robot", ROBOTS)
def test_slower_speed_fraction_takes_longer(robot):
    lim = LIMITS[robot]

    @FAST
    @given(q0=_q_in_limits(lim), q1=_q_in_limits(lim))
    def check(q0, q1):
        if np.max(np.abs(q1 - q0)) < 1e-3:
            return
        fast = plan_joint_move(q0, q1, lim).trajectory.duration
        slow = plan_joint_move(q0, q1, lim.scaled(0.64)).trajectory.duration
        assert slow > fast
        # time scaling: the optimum under (v f, a f², j f³) is the full-speed one stretched by 1/f
        assert slow == pytest.approx(fast / 0.64, rel=1e-4)

    check()


def test_joint_move_with_boundary_velocities():
    q0, q1 = np.zeros(6), np.full(6, 1.0)
    qd0, qd1 = np.full(6, 0.5), np.full(6, -0.3)
    res = plan_joint_move(q0, q1, UR5E, qd_start=qd0, qd_goal=qd1)
    assert res.ok, res.reason
    np.testing.assert_allclose(res.trajectory.at(0.0)[1], qd0, atol=TOL)
    np.testing.assert_allclose(res.trajectory.at(res.trajectory.duration)[1], qd1, atol=TOL)
    _assert_within(res.trajectory, UR5E)


@pytest.mark.parametrize("robot", ROBOTS)
def test_via_chain_passes_every_via_and_is_c1(robot):
    lim = LIMITS[robot]

    @FAST
    @given(points=st.lists(_q_in_limits(lim), min_size=3, max_size=5))
    def check(points):
        res = plan_via(points, lim)
        assert res.ok, res.reason
        traj = res.trajectory
        assert len(traj.segments) == len(points) - 1
        for k, t0 in enumerate(traj.t_starts):
            np.testing.assert_allclose(traj.at(t0)[0], points[k], atol=TOL)
        np.testing.assert_allclose(traj.at(traj.duration)[0], points[-1], atol=TOL)
        for before, after in zip(traj.segments[:-1], traj.segments[1:]):
            _, qd_end, _ = before.at_time(before.duration)
            _, qd_start, _ = after.at_time(0.0)
            assert np.max(np.abs(np.subtract(qd_end, qd_start))) < TOL
        _assert_within(traj, lim)

    check()


def test_via_keeps_moving_through_a_monotone_via():
    points = [np.zeros(6), np.full(6, 1.0), np.full(6, 2.0)]
    traj = plan_via(points, UR5E).trajectory
    assert np.all(traj.at(traj.t_starts[1])[1] > 0.1)  # not a stop at the middle via
    stop = plan_via(points, UR5E, qd_via=[np.zeros(6)]).trajectory
    assert traj.duration < stop.duration


def test_via_reverses_with_zero_velocity():
    points = [np.zeros(6), np.full(6, 1.0), np.zeros(6)]
    traj = plan_via(points, UR5E).trajectory
    np.testing.assert_allclose(traj.at(traj.t_starts[1])[1], 0.0, atol=TOL)


def test_quintic_boundary_conditions_exact():
    q0, q1 = np.array([0.1, -0.4]), np.array([1.0, 0.3])
    seg = QuinticSegment(
        q0, q1, 1.7, qd0=[0.2, -0.1], qd1=[0.0, 0.5], qdd0=[1.0, 0.0], qdd1=[-2, 3]
    )
    for t, q, qd, qdd in ((0.0, q0, [0.2, -0.1], [1.0, 0.0]), (1.7, q1, [0.0, 0.5], [-2, 3])):
        got = seg.at(t)
        np.testing.assert_allclose(got[0], q, atol=1e-12)
        np.testing.assert_allclose(got[1], qd, atol=1e-12)
        np.testing.assert_allclose(got[2], qdd, atol=1e-11)


@pytest.mark.parametrize("lim", [UR5E, PANDA, IIWA14], ids=lambda lim: lim.robot)
def test_quintic_respects_limits_and_peak_velocity(lim):
    rng = np.random.default_rng(3)
    for _ in range(10):
        q0, q1 = (rng.uniform(lim.q_min, lim.q_max) for _ in range(2))
        res = plan_quintic(q0, q1, lim, speed_fraction=0.8)
        assert res.ok, res.reason
        traj = res.trajectory
        _assert_within(traj, lim, 0.8)
        T = traj.duration
        _, qd_mid, _ = traj.at(T / 2)  # the rest-to-rest quintic peaks in speed at mid-time
        np.testing.assert_allclose(qd_mid, 15 / 8 * (q1 - q0) / T, rtol=1e-9, atol=1e-12)
        QD = traj.sample(T / 500)[2]
        assert np.allclose(np.max(np.abs(QD), axis=0), 15 / 8 * np.abs(q1 - q0) / T, rtol=1e-9)


def _rot_z(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("v_end", [0.0, 0.6])
def test_line_stays_on_segment_and_ends_with_v_end(v_end):
    p0, p1 = np.array([0.4, -0.2, 0.3]), np.array([0.1, 0.5, 0.6])
    line = plan_line(p0, p1, np.eye(3), _rot_z(1.2), v_max=0.8, a_max=3.0, j_max=30.0, v_end=v_end)
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    for t in np.linspace(0.0, line.duration, 301):
        p, R, v = line.at(t)
        off = (p - p0) - np.dot(p - p0, u) * u
        assert np.linalg.norm(off) < 1e-9
        assert -1e-9 <= np.dot(p - p0, u) <= np.linalg.norm(p1 - p0) + 1e-9
        assert np.linalg.norm(v) <= 0.8 + 1e-9
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    p, R, v = line.at(line.duration)
    np.testing.assert_allclose(p, p1, atol=1e-9)
    np.testing.assert_allclose(R, _rot_z(1.2), atol=1e-9)
    np.testing.assert_allclose(v, v_end * u, atol=1e-9)


def test_line_refuses_v_end_it_cannot_reach():
    from wastesort.errors import ConfigError

    with pytest.raises(ConfigError, match="v_end"):
        plan_line([0, 0, 0], [0.001, 0, 0], np.eye(3), np.eye(3), v_max=2.0, v_end=2.0)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"q_goal": [0, 0, 0, math.nan, 0, 0, 0]}, ["q_goal", "nan"]),
        ({"q_goal": [0, 0, 0, math.inf, 0, 0, 0]}, ["q_goal", "inf"]),
        ({"q_goal": [0, 0, 0, 2.1, 0, 0, 0]}, ["q_goal[3]", "limit"]),
        ({"q_goal": [0, 0, 0, -1, 0, 0]}, ["q_goal", "shape"]),
        ({"q_start": [[0] * 7]}, ["q_start", "shape"]),
        ({"speed_fraction": 0.0}, ["speed_fraction"]),
        ({"speed_fraction": 1.5}, ["speed_fraction"]),
        ({"speed_fraction": math.nan}, ["speed_fraction"]),
        ({"qd_goal": [0, 0, 0, 0, 0, 0, 9.0]}, ["qd_goal[6]", "velocity"]),
    ],
)
def test_bad_input_is_a_reason_not_an_exception(kwargs, words):
    args = {"q_start": [0, 0, 0, -1, 0, 1, 0], "q_goal": [0.5, 0, 0, -2, 0, 1, 0]} | kwargs
    for plan in (plan_joint_move, plan_quintic):
        if plan is plan_quintic and "qd_goal" in kwargs:
            continue
        res = plan(limits=PANDA, **args)
        assert not res.ok and res.trajectory is None
        for word in words:
            assert word.lower() in res.reason.lower(), res.reason


def test_bad_via_input_is_a_reason():
    good = [0, 0, 0, -1, 0, 1, 0]
    for points, qd_via, word in (
        ([good], None, "at least 2"),
        ([good, [0, 0, 0, 2.1, 0, 0, 0]], None, "q_points[1][3]"),
        ([good, good, good], [], "qd_via"),
        ([good, good, good], [[math.nan] * 7], "nan"),
    ):
        res = plan_via(points, PANDA, qd_via=qd_via)
        assert not res.ok and word.lower() in res.reason.lower(), res.reason


def test_limits_check_and_scaling():
    assert UR5E.n == 6 and PANDA.n == 7 and IIWA14.n == 7
    assert UR5E.check(np.zeros(6)) is None
    assert "q[2]" in UR5E.check([0, 0, 3.2, 0, 0, 0])
    assert "nan" in UR5E.check([0, 0, math.nan, 0, 0, 0]).lower()
    assert "qd[0]" in UR5E.check(np.zeros(6), qd=[4.0, 0, 0, 0, 0, 0])
    half = PANDA.scaled(0.5)
    assert half.v_max[0] == pytest.approx(2.175 * 0.5)
    assert half.a_max[1] == pytest.approx(7.5 * 0.25)
    assert half.j_max[2] == pytest.approx(5000 * 0.125)


def test_median_plan_us_times_one_plan_in_microseconds():
    us = median_plan_us(UR5E, n_trials=20, seed=1)
    # One Ruckig plan takes tens of microseconds (ruckig_plan_us_median in docs/BENCHMARKS.md):
    # far from the fraction of a microsecond of an empty loop, and from a figure in ms or ns.
    assert 2.0 < us < 1000.0


def test_start_velocity_that_would_overshoot_a_limit_is_refused():
    # 3 rad/s towards a limit 1 mm away needs ≈ v²/2a = 0.56 rad to stop: past the limit
    q_start = np.array(UR5E.q_max) - 1e-3
    res = plan_joint_move(q_start, np.zeros(6), UR5E, qd_start=np.full(6, 3.0))
    assert not res.ok and res.trajectory is None and "overshoot" in res.reason, res.reason


def test_a_move_that_trips_ruckigs_step_one_is_still_planned():
    lim = LIMITS["iiwa14"]
    q0, q1 = np.zeros(7), np.zeros(7)
    q0[4], q1[4] = 0.8, 0.7
    r = plan_joint_move(q0, q1, lim)
    assert r.ok, r.reason
    q_end = r.trajectory.at(r.trajectory.duration)[0]
    assert np.allclose(q_end, q1, atol=1e-9) and 0.2 < r.trajectory.duration < 1.0


def test_joint_move_stretched_to_a_minimum_duration_arrives_then_with_its_goal_velocity():
    q0, q1, qd1 = np.zeros(6), np.full(6, 0.5), np.full(6, 0.2)
    fastest = plan_joint_move(q0, q1, UR5E, qd_goal=qd1)
    assert fastest.ok, fastest.reason
    T = fastest.trajectory.duration + 0.7
    res = plan_joint_move(q0, q1, UR5E, qd_goal=qd1, min_duration=T)
    assert res.ok, res.reason
    assert res.trajectory.duration == pytest.approx(T, abs=1e-6)
    q, qd = res.trajectory.at(T)[:2]
    np.testing.assert_allclose(q, q1, atol=TOL)
    np.testing.assert_allclose(qd, qd1, atol=TOL)
    _assert_within(res.trajectory, UR5E)
    # A minimum below the optimum changes nothing.
    short = plan_joint_move(q0, q1, UR5E, qd_goal=qd1, min_duration=0.01)
    assert short.trajectory.duration == pytest.approx(fastest.trajectory.duration, abs=1e-9)


def test_stop_from_moving_comes_to_rest_within_the_limits_and_refuses_an_overshoot():
    q, qd = np.zeros(6), np.array([2.5, -1.0, 0.5, 0.0, 0.0, -3.0])
    res = plan_stop(q, qd, UR5E)
    assert res.ok, res.reason
    q0, qd0 = res.trajectory.at(0.0)[:2]
    np.testing.assert_allclose(q0, q, atol=TOL)
    np.testing.assert_allclose(qd0, qd, atol=TOL)
    q_end, qd_end, qdd_end = res.trajectory.at(res.trajectory.duration)
    np.testing.assert_allclose(qd_end, 0.0, atol=TOL)
    np.testing.assert_allclose(qdd_end, 0.0, atol=TOL)
    assert np.all(np.sign(q_end - q)[qd != 0] == np.sign(qd[qd != 0]))  # it runs on as it brakes
    _assert_within(res.trajectory, UR5E)
    near_limit = np.array(UR5E.q_max) - 1e-3
    res = plan_stop(near_limit, np.full(6, 3.0), UR5E)
    assert not res.ok and "overshoot" in res.reason, res.reason


def test_a_gentler_stop_keeps_the_speed_limits_and_brakes_at_f_squared_the_acceleration():
    # As the arc's stop after a release: from joint speeds a slowed-down move could not have,
    # braking as that move would.
    q, qd = np.zeros(6), np.array([2.5, -1.0, 0.5, 0.0, 0.0, -3.0])
    gentle = UR5E.gentler(0.5)
    assert gentle.v_max == UR5E.v_max
    np.testing.assert_allclose(gentle.a_max, np.array(UR5E.a_max) / 4)
    np.testing.assert_allclose(gentle.j_max, np.array(UR5E.j_max) / 8)
    slow, brisk = plan_stop(q, qd, gentle), plan_stop(q, qd, UR5E)
    assert slow.ok and brisk.ok, (slow.reason, brisk.reason)
    assert not plan_stop(q, qd, UR5E, 0.5).ok  # scaled(0.5) also halves the speed limits
    assert slow.trajectory.duration > 1.9 * brisk.trajectory.duration
    _assert_within(slow.trajectory, gentle)
    with pytest.raises(ConfigError, match="fraction"):
        UR5E.gentler(0.0)


def test_a_move_that_takes_over_a_moving_arm_starts_in_its_state():
    # Mid-way through a move the arm is moving and accelerating; a new move from there must
    # ask for the same q, q̇ and q̈ at its start, or the servo's target jumps as it takes over.
    first = plan_joint_move(np.zeros(6), np.full(6, 1.5), UR5E)
    q, qd, qdd = first.trajectory.at(0.06)
    assert np.abs(qdd).max() > 1.0 and np.abs(qd).max() > 0.3  # still speeding up
    q_goal = np.full(6, -0.5)
    res = plan_joint_move(q, q_goal, UR5E, qd_start=qd, qdd_start=qdd)
    assert res.ok, res.reason
    for got, want in zip(res.trajectory.at(0.0), (q, qd, qdd)):
        np.testing.assert_allclose(got, want, atol=TOL)
    q_end, qd_end = res.trajectory.at(res.trajectory.duration)[:2]
    np.testing.assert_allclose(q_end, q_goal, atol=TOL)
    np.testing.assert_allclose(qd_end, 0.0, atol=TOL)
    _assert_within(res.trajectory, UR5E)
    # Without the start acceleration the move would begin at q̈ = 0: a jump.
    plain = plan_joint_move(q, q_goal, UR5E, qd_start=qd)
    np.testing.assert_allclose(plain.trajectory.at(0.0)[2], 0.0, atol=TOL)
