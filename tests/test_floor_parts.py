"""The floor station's parts for its closed loop: the room's obstacles, the occupancy grid from
the head camera, the base's paths, and the whole-body reach and grasp."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from wastesort import stations
from wastesort.errors import ConfigError
from wastesort.motion.base_path import BaseLimits, inflate, reachable, velocity_toward
from wastesort.sense.camera import RGBDCamera
from wastesort.sense.occupancy import GridSpec, OccupancyGrid
from wastesort.stations.floor import ITEM_OBSTACLE_GAP_M, _gap_to_box
from wastesort.world.config_file import station_layout


def _floor(seed=3, **changes):
    return stations.build("floor", replace(station_layout("floor"), **changes), seed)


@pytest.mark.parametrize(
    "box, says",
    [
        ((0.3, 0.0, 0.4, 0.4, 0.5), "overlaps the robot's start"),
        ((3.9, 0, 0.5, 0.5, 0.5), "outside"),
    ],
)
def test_an_obstacle_on_the_robot_or_outside_the_room_is_refused_by_name(box, says):
    layout = replace(station_layout("floor"), obstacles=(box,))
    with pytest.raises(ConfigError, match=rf"obstacles\[0\].*{says}"):
        layout.validate()


def test_items_never_spawn_on_or_under_an_obstacle():
    st = _floor(seed=11, random_obstacles=4, obstacles=((2.0, 0.0, 0.8, 0.8, 0.7),))
    assert len(st.obstacles) == 5
    for it in st.scene.items:
        p = st.scene.p_W(it.id)
        assert min(_gap_to_box(p, b) for b in st.obstacles) >= ITEM_OBSTACLE_GAP_M - 0.05


def _head_frame(st, yaw):
    d = st.scene.data
    d.joint("base/yaw").qpos[0] = yaw
    mujoco.mj_forward(st.scene.model, d)
    cam = RGBDCamera(st.scene.model, "head", 320, 240)
    try:
        return cam.capture(d, st.scene.geom_item)
    finally:
        cam.close()


def test_the_grid_marks_an_obstacle_ahead_occupied_and_the_floor_before_it_seen():
    st = _floor(obstacles=((2.2, 0.0, 0.6, 0.6, 0.6),), items=1)
    grid = OccupancyGrid(GridSpec(8.0))
    assert grid.add(_head_frame(st, 0.0)) > 50
    spec = grid.spec
    (bx, by), (fx, fy), (sx, sy) = spec.index(np.array([[1.95, 0.0], [1.3, 0.0], [-2.0, 0.0]]))
    assert grid.occupied[bx, by] and grid.seen[fx, fy] and not grid.occupied[fx, fy]
    assert not grid.seen[sx, sy]  # behind the robot
    free = np.ones_like(grid.seen)
    before = grid.coverage(free)
    grid.add(_head_frame(st, np.pi))
    assert grid.seen[sx, sy] and grid.coverage(free) > before


def test_a_path_keeps_the_base_off_the_inflated_obstacles_and_none_leads_into_a_closed_room():
    spec = GridSpec(8.0)
    blocked = np.zeros((spec.n, spec.n), bool)
    blocked[[0, -1], :] = blocked[:, [0, -1]] = True
    blocked[35:45, 10:70] = True  # a wall across the middle, open at both ends
    free = ~inflate(blocked, 0.5, spec.cell)
    r = reachable(spec, free, (-2.0, 0.0))
    path = r.path_to(*spec.index(np.array([2.0, 0.0]))[0])
    assert path is not None and len(path) >= 3
    for a, b in zip(path[:-1], path[1:]):  # every point along each leg stays on free cells
        for t in np.linspace(0, 1, 50):
            ix, iy = spec.index(a + t * (b - a))[0]
            assert free[ix, iy]
    blocked[35:45, :] = True  # now closed off
    r = reachable(spec, ~inflate(blocked, 0.5, spec.cell), (-2.0, 0.0))
    assert r.path_to(*spec.index(np.array([2.0, 0.0]))[0]) is None


def test_the_base_velocity_law_keeps_its_limits_and_turns_before_it_drives():
    lim = BaseLimits(speed=1.0, turn_rate=1.0, accel=1.0)
    v = velocity_toward(np.zeros(3), (5.0, 0.0), None, lim, v_now=1.0, dt=0.01)
    assert np.hypot(*v[:2]) <= 1.0 + 1e-9 and abs(v[2]) <= 1.0
    behind = velocity_toward(np.zeros(3), (-5.0, 0.0), None, lim, v_now=0.0, dt=0.01)
    assert np.hypot(*behind[:2]) == 0.0 and abs(behind[2]) == pytest.approx(1.0)


def _seen_from_a_standoff(st, item: int):
    """(fused object, its cloud, the eyes) of `item` seen by the head camera, truth masks, the
    base set 0.95 m from it facing it."""
    from wastesort.perceive.pipeline import by_nearness
    from wastesort.runs.eyes import Eyes

    sc, d = st.scene, st.scene.data
    p = sc.p_W(item)
    u = p[:2] / np.linalg.norm(p[:2])
    for j, v in zip(
        ("base/x", "base/y", "base/yaw"), (*(p[:2] - 0.95 * u), np.arctan2(u[1], u[0]))
    ):
        d.joint(j).qpos[0] = v
    mujoco.mj_forward(sc.model, d)
    st.run(0.3)
    eyes = Eyes(st, "truth", "oracle", None, None, ("head",), "floor")
    seen = eyes.look()
    eyes.close()
    obj = seen.objects[seen.items.index(item)]
    near = next(n for n in by_nearness(seen.objects, p) if n.object is obj)
    return obj, near.sample_points_W, eyes


def test_a_whole_body_grasp_from_the_head_cameras_cloud_reaches_a_cups_rim_and_reads_its_hold():
    """The run's controller (pulled to the floor posture, at half the joints' speed) on GPD's
    best grasp of a cup seen by the head camera. The tilted rim grasp stops 13.5 mm short,
    where the pads meet the cup, and this cup slips from it (unsaturated pull: 5.4 mm, held;
    docs/design/motion.md weighs the two on the floor bench); whichever, what the gripper
    reads is what happened."""
    from wastesort.grasp.candidate import GraspConstraints
    from wastesort.grasp.hand import panda_hand
    from wastesort.grasp.planners import plan
    from wastesort.motion.wholebody import WholeBodyController
    from wastesort.skills.whole_body_pick import floor_posture, whole_body_pick

    st = _floor(seed=4)
    sc, d = st.scene, st.scene.data
    cup = 2
    assert sc.items[cup].kind == "plastic_cup"
    obj, cloud, eyes = _seen_from_a_standoff(st, cup)
    cons = GraspConstraints(support=eyes.settings.support, viewpoint_W=eyes.p_W_eye)
    got = plan("gpd", obj.p_W, panda_hand(), cons, cloud, np.random.default_rng(0))
    ctl = WholeBodyController(sc.model, st.arm, q_posture=floor_posture(st))
    out = whole_body_pick(st, ctl, got.best, panda_hand(), force_n=3.0, close_s=1.5)
    assert out.reached and out.ee_error_m < 0.02
    assert out.holds == (st.drive.gripper.held_body(d) == sc.item_body[cup])
    # Base priority moves the base more than arm priority does.
    assert out.phases[0].base_share > out.phases[1].base_share + 0.1


def test_a_long_box_is_dropped_along_the_bins_long_side_whatever_the_wrist_held():
    from wastesort.bench.throw_grid import hand_over
    from wastesort.motion.trajectory import plan_joint_move
    from wastesort.runs.floor import bin_targets_B
    from wastesort.skills.pick import follow
    from wastesort.skills.place import drop_pose, long_side, place

    lay = replace(station_layout("floor"), items=1, kinds=("cardboard_box",))
    st = stations.build("floor", lay, 41)
    sc, d, drive = st.scene, st.scene.data, st.drive
    assert max(sc.items[0].extents) > 0.2  # longer than the bin is wide (0.19 m)
    # The wrist a quarter turn from ready: the heading nearest it lays the box across the bin.
    q = drive.state.q(d).copy()
    q_turned = q + np.eye(len(q))[6] * np.pi / 2
    follow(st, plan_joint_move(q, q_turned, drive.limits_for(q, q_turned), 0.5), 0.2)
    assert hand_over(st, 0, 3.0)
    target = bin_targets_B(st)["paper"]
    _, X = drop_pose(st, target, 0.22, drive.state.q(d))
    assert abs(X[:3, 1] @ long_side(target)) < 1e-6  # the pads close across the long side
    assert place(st, None, target, above_m=0.22, open_s=0.6).held_at_open
    st.run(2.0)
    assert [b.name for b in sc.bins if b.contains(sc.model, d, sc.p_W(0))] == ["bin_paper"]


def _base_beside_a_wall():
    """A room's station with its base's long side 0.05 m off the wall, and its navigator."""
    from wastesort.skills.navigate import Navigator

    st = _floor(items=1)
    d = st.scene.data
    d.joint("base/y").qpos[0] = -4.0 + 0.36  # the long side 0.05 m off the wall
    mujoco.mj_forward(st.scene.model, d)
    grid = OccupancyGrid(GridSpec(st.layout.room_size))
    r_base = float(np.hypot(*st.layout.base_footprint) / 2)
    nav = Navigator(st, grid, BaseLimits(), r_base)
    return st, nav


def test_a_base_left_nearer_a_wall_than_its_margin_can_still_drive_away_but_not_closer():
    st, nav = _base_beside_a_wall()
    spec, p = nav.grid.spec, st.base_pose()[:2]
    r = reachable(spec, nav._free_from_here([]), p)
    assert r.path_to(*spec.index(np.array([p[0], 0.0]))[0]) is not None  # out to the room
    assert r.path_to(*spec.index(np.array([p[0], -3.8]))[0]) is None  # not into the wall


def test_the_arm_plans_round_the_bins_it_carries_and_its_shut_fingers_are_no_touch():
    """The arm-only model the plans are checked in holds the bins on the base: the way back to
    ready from a drop that the straight joint move would take through a bin's wall (seed 9308's
    drop joints) rises first, and the open hand touches no bin on the way."""
    from wastesort.motion.trajectory import plan_joint_move
    from wastesort.skills.pick import follow
    from wastesort.skills.place import back_to_ready

    st = _floor(items=1)
    d, drive, m = st.scene.data, st.drive, st.scene.model
    q_ready = np.asarray(st.layout.arm_ready, float)
    assert not drive.ik.touches_itself(q_ready)  # the Panda's fingers shut on each other
    q_drop = np.array([-0.6086, 0.7766, -2.321, -2.2163, 0.5391, 1.6185, 0.8017])
    follow(st, plan_joint_move(drive.state.q(d), q_drop, drive.limits_for(q_ready, q_drop), 0.5),
           0.2)  # fmt: skip
    straight = plan_joint_move(q_drop, q_ready, drive.limits_for(q_drop, q_ready), 0.8)
    assert drive.ik.first_self_touch(straight.trajectory) is not None
    bins = {m.body(b.name).id for b in st.scene.bins}
    touched = []

    def on_bins():
        _, _, left, right = drive.gripper.pad_forces(d)
        touched.extend((left | right) & bins)

    st.watchers.append(on_bins)
    assert back_to_ready(st, 0.8)
    assert not touched
    assert np.abs(drive.state.q(d) - q_ready).max() < 0.02


def test_a_base_near_a_wall_drives_out_as_it_stands_before_it_turns():
    """Nearer a wall than its circle's radius, a turn would sweep the chassis's corners into the
    wall: the base drives out sideways first, and touches nothing on its way."""
    from wastesort.runs.collisions import Collisions

    st, nav = _base_beside_a_wall()
    hits = Collisions(st)
    st.watchers.append(hits)
    p = st.base_pose()[:2]
    assert nav.go_to(p + (1.0, 1.2), np.pi / 2)
    assert hits.count == 0
    assert np.linalg.norm(st.base_pose()[:2] - (p + (1.0, 1.2))) < 0.05


def test_the_velocity_law_without_turning_keeps_its_heading_and_goes_any_way():
    v = velocity_toward(np.array([0.0, 0.0, 0.0]), np.array([-2.0, 0.0]), None, BaseLimits(),
                        1.0, 0.05, turn=False)  # fmt: skip
    assert v[2] == 0.0 and v[0] < -0.5  # backwards, at speed, not turning round first


@pytest.mark.parametrize("floor_pulled", [True, False])
def test_a_reach_to_the_floor_lands_on_its_grasp_with_the_arm_pulled_to_the_floor_posture(
    floor_pulled,
):
    """Pulled toward the home pose, the base stands where the pre-grasp wants it and the
    Panda's shoulder meets its stop short of a grasp on the floor 0.95 m ahead; pulled toward
    the floor posture, the TCP lands on it, no joint faster than its datasheet speed on the way
    (the pull from the folded ready pose crosses 2.26 rad of the shoulder)."""
    from wastesort.grasp.candidate import Grasp
    from wastesort.grasp.hand import panda_hand
    from wastesort.motion.wholebody import WholeBodyController
    from wastesort.skills.whole_body_pick import REACH_TOL_M, floor_posture, whole_body_pick

    st = _floor(items=1)
    X = np.eye(4)
    X[:3, :3] = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]  # approach down, closing across the base
    X[:3, 3] = (0.95, 0.0, 0.02)  # the floor within 1 m of the start is clear of items
    posture = floor_posture(st) if floor_pulled else None
    ctl = WholeBodyController(st.scene.model, st.arm, q_posture=posture)
    v_max = np.asarray(st.drive.servo.limits.v_max)
    fastest = np.zeros(7)

    def watch():
        np.maximum(fastest, np.abs(st.drive.state.qd(st.scene.data)) / v_max, out=fastest)

    st.watchers.append(watch)
    out = whole_body_pick(st, ctl, Grasp(X, 0.05, 1.0, "test"), panda_hand())
    if floor_pulled:
        assert out.reached and out.ee_error_m < 0.005
        assert fastest.max() < 1.0, fastest
    else:  # short of the tolerance the arm-priority phase settles to
        assert out.ee_error_m > REACH_TOL_M[1]


def test_grasps_are_ranked_by_how_near_the_pads_close_to_the_items_mid_height():
    from wastesort.grasp.candidate import Grasp
    from wastesort.runs.floor import mid_height_first
    from wastesort.sense.cloud import Plane

    def hand(z, tilt_deg):
        a = np.radians(tilt_deg)
        X = np.eye(4)
        X[:3, :3] = [[1, 0, 0], [0, -np.cos(a), np.sin(a)], [0, -np.sin(a), -np.cos(a)]]
        X[:3, 3] = 1.0, 0.0, z
        return Grasp(X, 0.05, 1.0, "test")

    # The top of a can 65 mm across lying along W's y: its middle is 32.5 mm up.
    a = np.linspace(-1.2, 1.2, 50)
    cloud = np.c_[1.0 + 0.0325 * np.sin(a), np.zeros(50), 0.0325 + 0.0325 * np.cos(a)]
    floor = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    high, level_tilted, level = hand(0.059, 0), hand(0.034, 10), hand(0.031, 0)
    assert mid_height_first([high, level_tilted, level], cloud, floor) == [
        level,
        level_tilted,
        high,
    ]


def test_a_lying_can_grasped_level_with_its_middle_is_still_held_over_the_bin():
    """Of GPD's hands on seed 9301's lying can, the first taken closes level with its middle
    (straight down first, the hand taken closed 27 mm above it, where the pads meet the curve at
    45°), and the can rides on it from the floor to the bin."""
    from wastesort.grasp.candidate import GraspConstraints
    from wastesort.grasp.hand import panda_hand
    from wastesort.grasp.planners import plan
    from wastesort.motion.wholebody import WholeBodyController
    from wastesort.runs.floor import GRASPS_RANKED, bin_targets_B, mid_height_first
    from wastesort.skills.place import place
    from wastesort.skills.whole_body_pick import floor_posture, whole_body_pick

    st = _floor(seed=9301)
    sc = st.scene
    can = 5
    assert sc.items[can].kind == "drink_can"
    obj, cloud, eyes = _seen_from_a_standoff(st, can)
    support = eyes.settings.support
    cons = GraspConstraints(support=support, viewpoint_W=eyes.p_W_eye, max_grasps=GRASPS_RANKED)
    got = plan("gpd", obj.p_W, panda_hand(), cons, cloud, np.random.default_rng(0))
    mid = 0.5 * float(np.percentile(support.height(cloud), 98))
    grasp = mid_height_first(got.grasps, cloud, support)[0]
    assert abs(float(support.height(grasp.X_WG[:3, 3])) - mid) < 0.01
    ctl = WholeBodyController(sc.model, st.arm, q_posture=floor_posture(st))
    out = whole_body_pick(st, ctl, grasp, panda_hand())
    assert out.holds
    body = int(sc.item_body[can])
    res = place(st, body, bin_targets_B(st)["metal"], above_m=0.22, open_s=0.6)
    assert res.placed and res.held_at_open


def test_the_held_box_reaches_from_the_seen_top_down_to_the_floor_the_item_stood_on():
    from wastesort.runs.floor import HELD_MARGIN_M, held_box
    from wastesort.sense.cloud import Plane

    # The top of a standing can 0.12 m tall, 66 mm across, as the head camera sees it.
    a = np.linspace(0, 2 * np.pi, 50)
    top = np.c_[1.0 + 0.033 * np.cos(a), 0.2 + 0.033 * np.sin(a), np.full(50, 0.12)]
    X_WT = np.eye(4)
    X_WT[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool down
    X_WT[:3, 3] = (1.0, 0.2, 0.1)  # the pads 2 cm below its rim
    box = held_box(X_WT, top, Plane(np.array([0.0, 0.0, 1.0]), 0.0))
    lo, hi = box.centre_T - box.half_T, box.centre_T + box.half_T
    assert np.isclose(hi[2], 0.1 + HELD_MARGIN_M)  # down to the floor, 0.1 m below the TCP
    assert np.isclose(lo[2], -0.02 - HELD_MARGIN_M)  # up to its rim
    assert np.allclose(box.half_T[:2], 0.033 + HELD_MARGIN_M, atol=1e-3)
