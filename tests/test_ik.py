"""IK with mink on the real Menagerie arms."""

import numpy as np
import pytest

from wastesort.motion.ik import ArmIK, arm_model, se3_error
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
