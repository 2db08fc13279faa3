"""IK with mink on the real Menagerie arms."""

import mujoco
import numpy as np
import pytest

from wastesort.motion.ik import ArmIK, HeldBox, arm_model, se3_error
from wastesort.motion.trajectory import plan_joint_move
from wastesort.world.robots import attach_iiwa_robotiq, attach_panda, attach_ur5e_robotiq

ARMS = {
    "ur5e": (attach_ur5e_robotiq, (-1.5708, -1.9, 1.9, -1.5708, -1.5708, 0.0)),
    "panda": (attach_panda, (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785)),
    "iiwa14": (attach_iiwa_robotiq, (0.0, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0)),
}


@pytest.fixture(scope="module", params=list(ARMS))
def arm(request):
    attach, q_ready = ARMS[request.param]
    model, unit = arm_model(attach, (0.0, 0.0, 0.75))
    return ArmIK(model, unit), np.array(q_ready)


def test_reaches_poses_near_the_ready_pose_to_1mm(arm):
    ik, q0 = arm
    rng = np.random.default_rng(0)
    ok = 0
    for _ in range(40):
        # Targets from forward kinematics of nearby joint angles are reachable by construction.
        q_goal = np.clip(q0 + rng.uniform(-0.4, 0.4, len(q0)), ik.limits.q_min, ik.limits.q_max)
        X_goal = ik.fk(q_goal)
        r = ik.solve(X_goal, q0)
        if r.ok:
            ok += 1
            dp, da = se3_error(X_goal, ik.fk(r.q))
            assert dp < 1e-3 and da < 1e-2
            assert ik.limits.check(r.q) is None
    assert ok >= 36  # ≥ 90 %


def test_unreachable_and_bad_targets_fail_with_a_reason(arm):
    ik, q0 = arm
    X = ik.fk(q0)
    far = X.copy()
    far[:3, 3] += [2.5, 0.0, 0.0]
    r = ik.solve(far, q0)
    assert not r.ok and "unreachable" in r.reason
    np.testing.assert_array_equal(r.q, q0)  # the seed comes back: nothing moves
    nan = X.copy()
    nan[0, 3] = np.nan
    assert "finite" in ik.solve(nan, q0).reason
    assert "seed" in ik.solve(X, q0[:-1]).reason


def test_a_path_that_folds_the_ur5e_onto_itself_is_found_where_it_first_touches():
    model, unit = arm_model(attach_ur5e_robotiq, (0.0, 0.0, 0.75))
    ik = ArmIK(model, unit)
    q_ready = np.array(ARMS["ur5e"][1])
    folded = q_ready + [0.0, 0.0, 1.1, 0.0, 0.0, 0.0]  # the elbow at 3.0 rad: forearm on arm
    assert not ik.touches_itself(q_ready) and ik.touches_itself(folded)
    fold = plan_joint_move(q_ready, folded, ik.limits)
    turn = plan_joint_move(q_ready, q_ready + [1.5, 0.3, -0.3, 0.5, 0.5, 0.5], ik.limits)
    t_touch = ik.first_self_touch(fold.trajectory)
    assert t_touch is not None and 0.0 < t_touch < fold.trajectory.duration
    assert ik.touches_itself(fold.trajectory.at(t_touch)[0])
    assert not ik.touches_itself(fold.trajectory.at(t_touch - 0.02)[0])
    assert ik.first_self_touch(turn.trajectory) is None


def _with_a_post(spec):
    """A fixed post 0.1 m across, its top 0.45 m up, 0.5 m out along the mount's x."""
    body = spec.add_body(name="post", pos=[0.5, 0.0, 0.2])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.25])


@pytest.mark.parametrize("name", list(ARMS))
def test_a_held_box_hanging_below_the_hand_touches_what_the_hand_clears(name):
    attach, q_ready = ARMS[name]
    ik = ArmIK(*arm_model(attach, (0.0, 0.0, 0.0), carried=_with_a_post))
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool down
    X[:3, 3] = (0.5, 0.0, 0.6)  # the TCP 0.15 m over the post's top
    r = ik.solve(X, np.array(q_ready))
    assert r.ok
    assert not ik.touches_itself(r.q)
    hanging = HeldBox.around(np.array([[0.03, 0.03, 0.0], [-0.03, -0.03, 0.2]]))
    assert np.allclose(hanging.half_T, [0.03, 0.03, 0.1]) and np.isclose(hanging.centre_T[2], 0.1)
    ik.hold(hanging)
    assert ik.touches_itself(r.q)  # 0.2 m below the TCP, 0.05 m into the post
    ik.hold(HeldBox.around(np.array([[0.03, 0.03, 0.0], [-0.03, -0.03, 0.1]])))
    assert not ik.touches_itself(r.q)  # 0.05 m above it
    ik.hold(None)
    assert not ik.touches_itself(r.q)
