"""Picking items that ride the belt: the arm meets each at its pre-grasp with the belt's
velocity and keeps station over it while it goes down, closes and lifts (real MuJoCo)."""

import numpy as np
import pytest

from wastesort import stations
from wastesort.dataset.generate import SENSOR_CAMERAS
from wastesort.grasp.candidate import GraspConstraints
from wastesort.grasp.hand import robotiq_2f85
from wastesort.grasp.planners import plan
from wastesort.motion.trajectory import plan_joint_move
from wastesort.perceive.classify import DetectorClassifier
from wastesort.perceive.oracle import GroundTruthMasks
from wastesort.perceive.pipeline import PerceptionSettings, perceive
from wastesort.sense.snapshot import capture_all
from wastesort.skills.pick import (
    PRESHAPE_LEAD_S,
    pick_moving,
    same_branch,
    solve_in_branch,
)
from wastesort.stations.calibration import support_plane
from wastesort.stations.stage import start_state
from wastesort.world.config_file import station_layout
from wastesort.world.spawn import drop_items


@pytest.mark.parametrize("seed", [0, 5])
def test_an_item_on_the_moving_belt_is_picked_where_it_has_got_to(seed):
    st, item, grasp, t_seen, v = _item_seen_on_the_belt(seed)
    sc = st.scene
    p_seen = sc.p_W(item)
    out = pick_moving(st, grasp.best, robotiq_2f85(), t_seen, v)
    assert out.reached and out.held_body == sc.item_body[item], out.reason
    # It was carried on a good way between being seen and being held: the arm followed it.
    assert sc.p_W(item)[0] - p_seen[0] > 0.3


def test_a_pick_takes_over_an_arm_still_moving_from_its_last_move():
    # As after an arc throw: the arm brakes under its last plan when the pick begins.
    st, item, grasp, t_seen, v = _item_seen_on_the_belt(0)
    drive, d = st.drive, st.scene.data
    q = drive.state.q(d)
    away = plan_joint_move(q, q + [-1.2, 0.3, -0.3, 0.0, 0.0, 0.5], drive.servo.limits)
    drive.servo.follow(away.trajectory, d.time)
    st.run(0.35)
    _, qd_now, _ = start_state(drive, d)
    assert np.abs(qd_now).max() > 1.0
    targets = []
    st.watchers.append(lambda: targets.append(drive.servo.target(d.time)[1].copy()))
    out = pick_moving(st, grasp.best, robotiq_2f85(), t_seen, v, speed_fraction=1.0)
    assert out.reached and out.held_body == st.scene.item_body[item], out.reason
    # One step after the pick took over, the commanded joint speeds have changed by no more than
    # the acceleration limit allows in a step: no jump. Planned from rest, they would drop to 0.
    step = np.abs(targets[0] - qd_now).max()
    assert step <= max(drive.servo.limits.a_max) * st.scene.model.opt.timestep * 1.01


def test_a_pick_handed_on_mid_lift_returns_with_the_item_held_and_the_arm_still_lifting():
    st, item, grasp, t_seen, v = _item_seen_on_the_belt(0)
    drive, d = st.drive, st.scene.data
    closes = []
    st.watchers.append(lambda: closes.append(drive.state.X_WG(d)[2, 3]) if drive.gripper.closing
                       and not closes else None)  # fmt: skip
    out = pick_moving(st, grasp.best, robotiq_2f85(), t_seen, v, handoff_m=0.04)
    assert out.reached and out.held_body == st.scene.item_body[item], out.reason
    risen = drive.state.X_WG(d)[2, 3] - closes[0]
    assert 0.035 <= risen < 0.08, risen  # on the 10 ms grid, the arm lagging its plan a little
    _, qd, _ = start_state(drive, d)
    assert drive.servo.planned(d.time) is not None and np.abs(qd).max() > 0.05  # still lifting


def test_the_lift_begins_once_the_pads_grip_not_after_the_longest_dwell():
    st, item, grasp, t_seen, v = _item_seen_on_the_belt(0)
    drive, d = st.drive, st.scene.data
    t = {}

    def watch():
        if drive.gripper.closing:
            t.setdefault("close", d.time)
            if drive.gripper.held_body(d, 0.5 * drive.gripper.target_force) is not None:
                t.setdefault("grip", d.time)
            if drive.state.X_WG(d)[2, 3] > t.setdefault("z", drive.state.X_WG(d)[2, 3]) + 0.01:
                t.setdefault("up", d.time)

    st.watchers.append(watch)
    out = pick_moving(st, grasp.best, robotiq_2f85(), t_seen, v, close_s=1.0, handoff_m=0.04)
    assert out.reached and out.held_body == st.scene.item_body[item], out.reason
    assert t["grip"] - t["close"] < 0.4
    # A cm up within 0.25 s of the grip (0.17 measured), not after the 1 s dwell.
    assert t["grip"] < t["up"] < t["grip"] + 0.25


def test_the_fingers_preshape_late_in_the_move_to_the_item_not_as_it_leaves_the_last_one():
    # An item just thrown may still be between the open fingers as the arm turns back.
    st, item, grasp, t_seen, v = _item_seen_on_the_belt(0)
    drive, d = st.drive, st.scene.data
    t_start, seen = d.time, {}

    def watch():
        if d.ctrl[drive.gripper.act] != drive.gripper.pads.open_ctrl:
            seen.setdefault("preshape", d.time)
        trajectory = drive.servo.trajectory
        if trajectory is not None and seen.setdefault("move", trajectory) is not trajectory:
            seen.setdefault("down", d.time)

    st.watchers.append(watch)
    out = pick_moving(st, grasp.best, robotiq_2f85(), t_seen, v, preshape_margin_m=0.02)
    assert out.reached and out.held_body == st.scene.item_body[item], out.reason
    assert seen["down"] - t_start > PRESHAPE_LEAD_S + 0.1  # a move long enough to tell (0.47 s)
    assert seen["down"] - seen["preshape"] == pytest.approx(PRESHAPE_LEAD_S, abs=0.005)


def _item_seen_on_the_belt(seed):
    v = 0.2
    layout = station_layout("conveyor", belt_speed=v, feed_rate=0.0, items_on_belt=0, items=8)
    st = stations.build("conveyor", layout, 100 + seed)
    sc, rng = st.scene, np.random.default_rng(seed)
    x_hand = st.drive.state.X_WG(sc.data)[0, 3]
    item = int(rng.integers(8))
    # Upstream, so that it has settled into riding the belt when the camera sees it.
    xy = np.array([[x_hand - 0.35 - 3.0 * v, st.belt.y_center + rng.uniform(-0.1, 0.1)]])
    drop_items(sc, rng, [item], xy, st.belt.top_z)
    st.run(4.0)
    t_seen = sc.data.time
    frames = capture_all(sc, 640, 480, SENSOR_CAMERAS["conveyor"])
    support = support_plane(st, "conveyor")
    masks = GroundTruthMasks([it.kind for it in sc.items])
    seen = perceive(frames, masks, DetectorClassifier(), PerceptionSettings(support=support))
    grasp = plan("center", seen.objects[0].p_W, robotiq_2f85(), GraspConstraints(support=support))
    return st, item, grasp, t_seen, v


def test_a_folded_arm_with_its_elbow_out_over_the_belt_is_not_taken_as_the_ready_branch():
    st = stations.build("conveyor", station_layout("conveyor"), 0)
    ready = np.asarray(st.layout.arm_ready)
    assert same_branch(st.drive, ready, ready)
    # IK can return this pre-grasp over an item near the base; its forearm sweeps the items on the
    # belt: shoulder and elbow signs as in the ready pose, but the elbow low and out in front.
    folded = np.array([-4.09, -2.82, 1.39, -0.09, -1.57, -2.28])
    p_elbow = st.drive.ik.joint_anchors_W(folded)[2]
    assert p_elbow[2] < st.belt.top_z + 0.35 and p_elbow[1] > st.belt.y_center - st.belt.width / 2
    assert not same_branch(st.drive, folded, ready)
    # IK from the folded pose to a pre-grasp over the belt's near side folds again; asked for
    # the ready branch it comes back with the elbow high behind the wrist.
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = np.diag([1.0, -1.0, -1.0]), [-0.04, 0.29, 1.0]
    assert not same_branch(st.drive, st.drive.ik.solve(X, folded).q, ready)
    ik = solve_in_branch(st.drive, X, folded, ready)
    assert ik is not None and same_branch(st.drive, ik.q, ready)
    assert st.drive.ik.joint_anchors_W(ik.q)[2][2] > p_elbow[2] + 0.2
