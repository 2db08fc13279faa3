"""Grasp planners on clouds of known shape, the hand measured from its model, and a real pick."""

import numpy as np
import pytest

from wastesort.bench.grasp import (
    GraspBench,
    reaches_under_a_pad,
    run,
    scene,
    targets,
    wilson95,
)
from wastesort.grasp.antipodal import plan_antipodal
from wastesort.grasp.candidate import GraspConstraints, grasp_frame, hand_collides
from wastesort.grasp.center import plan_center
from wastesort.grasp.hand import robotiq_2f85
from wastesort.grasp.scorer import FEATURES
from wastesort.sense.cloud import Plane

FLOOR = Plane(np.array([0.0, 0.0, 1.0]), 0.0)


def _box_surface(size, yaw=0.0, n=4000, seed=0):
    """Points on the top and sides of a box standing on z = 0 (what cameras above would see)."""
    rng = np.random.default_rng(seed)
    sx, sy, sz = size
    p = rng.uniform(-0.5, 0.5, (n, 3)) * size
    face = rng.integers(0, 5, n)
    p[face == 0, 2] = sz / 2
    p[face == 1, 0] = sx / 2
    p[face == 2, 0] = -sx / 2
    p[face == 3, 1] = sy / 2
    p[face == 4, 1] = -sy / 2
    p[:, 2] += sz / 2
    c, s = np.cos(yaw), np.sin(yaw)
    return p @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def _lying_cylinder(radius, length, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi, n)
    x = rng.uniform(-length / 2, length / 2, n)
    return np.c_[x, radius * np.cos(a), radius + radius * np.sin(a)]


def test_the_robotiq_hand_is_measured_from_its_model():
    hand = robotiq_2f85()
    assert hand.max_stroke == pytest.approx(0.085, abs=0.002)  # the 2F-85's datasheet stroke
    assert hand.min_gap < 0.002
    assert 0.01 < hand.finger_width < 0.03 and 0.02 < hand.finger_depth < 0.05
    assert hand.reach_closed > hand.reach_open  # the linkage moves the pads forward as it closes
    assert abs(hand.closing_in_tcp[1]) == pytest.approx(1.0, abs=1e-3)  # pinch closes along y


def test_center_grasp_closes_across_the_narrow_side():
    hand = robotiq_2f85()
    cloud = _box_surface((0.05, 0.16, 0.06), yaw=np.radians(30))
    plan = plan_center(cloud, hand, GraspConstraints(support=FLOOR))
    g = plan.best
    assert g is not None and g.width == pytest.approx(0.05, abs=0.004)
    np.testing.assert_allclose(g.approach, [0, 0, -1], atol=1e-9)
    closing = np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0])
    assert abs(g.closing @ closing) > 0.99
    np.testing.assert_allclose(g.position[:2], [0, 0], atol=0.004)
    assert hand.pad_reach(g.width) < g.position[2] < 0.06  # pads above the floor, TCP below top


def test_center_and_gpd_refuse_what_the_hand_cannot_span():
    from wastesort.grasp.gpd import plan_gpd

    wide = _box_surface((0.09, 0.2, 0.05), yaw=0.4)  # 5 mm wider than the open 2F-85
    for planner in (plan_center, plan_gpd):
        plan = planner(wide, robotiq_2f85(), GraspConstraints(support=FLOOR))
        assert plan.best is None and "wider than the stroke" in plan.reason
    # 8 cm across: GPD closes across it
    assert plan_gpd(
        _box_surface((0.08, 0.2, 0.05)), robotiq_2f85(), GraspConstraints(support=FLOOR)
    ).best


@pytest.mark.parametrize(
    "cloud, reason",
    [
        (np.zeros((0, 3)), "empty"),
        (np.full((500, 3), np.nan), "too few"),
        (np.random.default_rng(0).normal(size=(5, 3)), "too few"),
        (None, "empty"),
    ],
)
def test_bad_clouds_give_no_grasp_with_a_reason(cloud, reason):
    for planner in (plan_center, plan_antipodal):
        plan = planner(cloud, robotiq_2f85())
        assert plan.best is None and reason in plan.reason


def test_antipodal_pairs_span_a_lying_can_from_above():
    hand = robotiq_2f85()
    cloud = _lying_cylinder(0.033, 0.12)
    plan = plan_antipodal(
        cloud, hand, GraspConstraints(support=FLOOR), rng=np.random.default_rng(1)
    )
    g = plan.best
    assert g is not None
    assert g.width == pytest.approx(0.066, abs=0.006)
    assert np.degrees(np.arccos(-g.approach[2])) <= 30.0
    assert abs(g.closing[0]) < 0.2  # across the can, not along it
    tips = [x.position + x.approach * hand.pad_reach(x.width) for x in plan.grasps]
    assert min(t[2] for t in tips) >= 0.004  # no pad reaches into the floor


def test_points_inside_a_pad_mean_a_collision():
    hand = robotiq_2f85()
    X = grasp_frame(np.array([0, 0, 0.1]), np.array([0, 0, -1.0]), np.array([1.0, 0, 0]))
    width = 0.04
    inside_pad = np.array([[width / 2 + 0.008, 0.0, 0.1 - hand.pad_reach(width) + 0.01]])
    between = np.array([[0.0, 0.0, 0.1 - 0.005]])
    c = GraspConstraints()
    assert hand_collides(X, width, inside_pad, hand, c)
    assert not hand_collides(X, width, between, hand, c)
    low = GraspConstraints(support=Plane(np.array([0, 0, 1.0]), 0.099))
    assert hand_collides(X, width, between, hand, low)


def test_wilson_interval_brackets_the_rate():
    lo, hi = wilson95(95, 100)
    assert lo < 0.95 < hi and hi < 1.0
    assert wilson95(0, 0) == (0.0, 1.0)


def test_the_bench_tells_an_item_that_reaches_under_an_open_pad():
    """Judged on the item's true shape: a 60 mm box between the open pads of a hand centred
    over it fits; a 100 mm one reaches under them, unless the hand closes across its 60 mm."""
    hand = robotiq_2f85()
    # The pads' tips 2 cm down the sides of a box 5 cm tall.
    X_WG = grasp_frame(np.array([0, 0, 0.03 + hand.reach_open]), [0, 0, -1], [1, 0, 0])
    narrow, wide = _box_surface((0.06, 0.06, 0.05)), _box_surface((0.10, 0.06, 0.05))
    assert not reaches_under_a_pad(narrow, X_WG, hand)
    assert reaches_under_a_pad(wide, X_WG, hand)
    X_across = grasp_frame(X_WG[:3, 3], [0, 0, -1], [0, 1, 0])
    assert not reaches_under_a_pad(wide, X_across, hand)


def test_a_heap_offers_its_objects_nearest_first_each_seen_for_itself():
    """Where the planner finds no hand on the nearest object, the bench takes the next: each
    aimed at with its own item, its own surroundings and the one camera that saw it."""
    s = scene(GraspBench("gpd", "conveyor", trials=1, seed=2000), 0, None)
    aimed = list(targets(s))
    assert aimed[0] is s and len(aimed) >= 3
    d = [a.target.distance_m for a in aimed]
    assert d == sorted(d)
    assert len({a.item for a in aimed}) == len(aimed)
    assert all(a.viewpoint_W is not None for a in aimed)  # the overhead camera alone
    assert not np.array_equal(aimed[0].surroundings, aimed[1].surroundings)


def test_center_picks_lift_and_hold_items_on_the_pedestals():
    result = run(GraspBench("center", "pedestals", trials=3, seed=2000))
    assert result["trials"] == 3 and result["no_grasp_rate"] == 0.0
    assert result["success_rate"] >= 2 / 3
    assert result["plan_ms_median"] < 100


def _camera_cloud_with_sensor_noise(seed=3):
    """A pedestals top view as a depth camera's cloud in its own frame, with a RealSense-like
    error: depth noise growing with z², 1-mm quantisation, dropped pixels, flying points."""
    from dataclasses import replace

    from wastesort import stations
    from wastesort.sense.camera import RGBDCamera
    from wastesort.sense.cloud import back_project
    from wastesort.world.config_file import station_layout
    from wastesort.world.layouts import BinPlacement

    # The throw bins out of the top camera's view, so that the cloud holds items and pedestals
    # only: bin rims are graspable edges too.
    far = [BinPlacement(b, 1.6, y, size=(0.5, 0.5, 0.3)) for b, y in
           (("paper", 0.9), ("metal", 0.0), ("plastic", -0.9))]  # fmt: skip
    layout = replace(station_layout("pedestals"), throw_bins=far)
    st = stations.build("pedestals", layout, seed=seed)
    sc = st.scene
    cam = RGBDCamera(sc.model, "top", 640, 480)
    f = cam.capture(sc.data, sc.geom_item)
    cam.close()
    rng = np.random.default_rng(seed)
    z = f.depth.astype(float)
    z = z + rng.normal(0, 0.001 + 0.002 * z**2)
    z = np.round(z, 3)
    z[rng.random(z.shape) < 0.05] = 0.0  # holes
    p_C = back_project(z, np.ones_like(z, bool), f.K, np.eye(4))
    flying = rng.choice(len(p_C), 300, replace=False)
    p_C[flying] *= rng.uniform(0.7, 1.3, (300, 1))
    p_C[rng.choice(len(p_C), 200, replace=False)] = np.nan
    X_CW = np.linalg.inv(f.X_WC)
    items_C = [X_CW[:3, :3] @ sc.p_W(i) + X_CW[:3, 3] for i in range(len(sc.items))]
    return p_C, np.array(items_C)


def test_grasp_command_plans_on_a_noisy_camera_cloud_in_pcd(tmp_path):
    import json
    import subprocess
    import sys

    from wastesort.sense.cloud_files import load_cloud, save_pcd

    p_C, items_C = _camera_cloud_with_sensor_noise()
    for binary in (True, False):
        path = tmp_path / f"cloud_{binary}.pcd"
        save_pcd(path, p_C, binary=binary)
        np.testing.assert_allclose(load_cloud(path), p_C.astype(np.float32), atol=1e-5)
    png = tmp_path / "grasps.png"
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "grasp", "--cloud", str(path), "--out", str(png),
         "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["points"] > 200_000 and len(out["grasps"]) >= 3
    for g in out["grasps"][:3]:
        # Each top grasp is over an item (the camera looks straight down: x, y are across the
        # view), and approaches away from the camera, into the scene.
        lateral = np.linalg.norm(items_C[:, :2] - np.array(g["position"])[:2], axis=1)
        assert lateral.min() < 0.02
        assert g["approach"][2] > 0.8 and 0 < g["width"] < 0.085
    assert png.stat().st_size > 10_000


def test_unreadable_clouds_are_one_line_errors(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.pcd"
    bad.write_text("VERSION 0.7\nFIELDS x y\nDATA ascii\n1 2\n")
    for path in (bad, tmp_path / "missing.ply", tmp_path / "cloud.xyz"):
        if path.suffix == ".xyz":
            path.write_text("0 0 0\n")
        r = subprocess.run(
            [sys.executable, "-m", "wastesort.cli", "grasp", "--cloud", str(path)],
            capture_output=True, text=True,
        )  # fmt: skip
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and path.name in r.stderr


def test_gpd_finds_top_down_hands_on_a_lying_can_fast():
    import time

    from wastesort.grasp.gpd import plan_gpd

    hand = robotiq_2f85()
    cloud = _lying_cylinder(0.033, 0.12)
    t0 = time.perf_counter()
    plan = plan_gpd(cloud, hand, GraspConstraints(support=FLOOR))
    assert time.perf_counter() - t0 < 1.0
    g = plan.best
    assert g is not None and plan.candidates >= 10
    assert np.degrees(np.arccos(-g.approach[2])) <= 30.0
    assert abs(g.closing[0]) < 0.3 and 0.05 < g.width < 0.08
    tips = [x.position + x.approach * hand.pad_reach(x.width) for x in plan.grasps]
    assert min(t[2] for t in tips) >= 0.004
    assert g.features is not None and 0 < g.score < 1


def test_gpd_frames_on_a_flat_face_close_across_the_object():
    from wastesort.grasp.antipodal import outward_normals
    from wastesort.grasp.gpd import across_object_frames, local_frames
    from wastesort.sense.cloud import voxel_down

    yaw = np.radians(30.0)
    long = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    narrow = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    noise = np.random.default_rng(1).normal(0, 0.001, (4000, 3))
    box = voxel_down(_box_surface((0.16, 0.06, 0.04), yaw=yaw) + noise, 0.004)
    # Samples along the top face's middle, 1.5 cm or more from its edges.
    top = box[(box[:, 2] > 0.037) & (np.abs(box @ narrow) < 0.012) & (np.abs(box @ long) < 0.06)]
    frames, flat = local_frames(box, outward_normals(box), top, 0.015)
    assert len(top) >= 10 and flat.mean() > 0.8
    for F in across_object_frames(frames[flat], box):
        assert abs(F[:, 1] @ narrow) > 0.98  # closing across the 6 cm side
        assert np.allclose(np.cross(F[:, 2], F[:, 0]), F[:, 1])  # still b = a × n
    can = voxel_down(_lying_cylinder(0.033, 0.12), 0.004)
    on_top = can[(can[:, 2] > 0.05) & (np.abs(can[:, 0]) < 0.04)]
    assert not local_frames(can, outward_normals(can), on_top, 0.015)[1].any()  # curved


def test_logistic_fit_ranks_better_than_chance_and_auc_is_right():
    from wastesort.grasp.scorer import fit_logistic, roc_auc

    assert roc_auc(np.array([0.9, 0.8, 0.1]), np.array([1, 1, 0])) == 1.0
    assert roc_auc(np.array([0.1, 0.9]), np.array([1, 0])) == 0.0
    rng = np.random.default_rng(0)
    X = np.c_[rng.normal(size=(400, 2)), np.ones(400)]
    y = (X[:, 0] - 0.5 * X[:, 1] + rng.normal(0, 0.5, 400) > 0).astype(float)
    w = fit_logistic(X, y)
    assert w[0] > 0 > w[1]
    assert roc_auc(X @ w, y) > 0.9


def test_grasp_data_resumes_and_the_scorer_fits_from_it(tmp_path):
    import json
    import subprocess
    import sys

    from wastesort.grasp.scorer import load_outcomes, roc_auc, save_scorer

    out = tmp_path / "outcomes.jsonl"
    cmd = [sys.executable, "-m", "wastesort.cli", "grasp-data", "--out", str(out), "--trials", "2"]
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0
    first = out.read_text()
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert "0 new trials" in r.stdout and out.read_text() == first
    # The two scenes above may both succeed; add rows of both outcomes to fit on.
    rows = [json.loads(line) for line in first.splitlines()]
    assert [row["trial"] for row in rows] == [0, 1]
    feats = {k: 0.5 for k in FEATURES}
    with out.open("a") as f:
        for i, ok in enumerate([True, False, True, False]):
            row_feats = feats | {"bias": 1.0, "centred": 0.9 if ok else 0.1}
            f.write(json.dumps({"trial": 10 + i, "success": ok, "features": row_feats}) + "\n")
    model = tmp_path / "scorer.json"
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "fit-grasp-scorer", "--data", str(out),
         "--out", str(model), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rows"] >= 4
    assert len(json.loads(model.read_text())["weights"]) == len(FEATURES)
    # Refitting over a scorer that ranks these rows backwards: the AUC it reports is that old
    # file's, so the file was read before the new fit was written over it.
    X, y = load_outcomes(out)
    w_old = -np.array(json.loads(model.read_text())["weights"])
    save_scorer(model, w_old, {}, "reversed by the test")
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "fit-grasp-scorer", "--data", str(out),
         "--out", str(model), "--compare", str(model), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    fit = json.loads(r.stdout)
    assert fit["compared"] == str(model)
    assert fit["auc_compared"] == round(roc_auc(X @ w_old, y), 4) < 0.5
    w_new = np.array(json.loads(model.read_text())["weights"])
    assert roc_auc(X @ w_new, y) > 0.5
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"trial": 0, "success": true, "features": {"points": 1}}\n')
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "fit-grasp-scorer", "--data", str(bad)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2 and "bad.jsonl:1" in r.stderr


def test_center_picks_from_heaps_on_the_stopped_belt():
    result = run(GraspBench("center", "conveyor", trials=2, seed=2000))
    assert result["station"] == "conveyor" and result["trials"] == 2
    assert result["success_rate"] >= 0.5
    assert result["under_a_pad"]["held"] <= result["under_a_pad"]["hands"] <= 2


def test_normals_seen_on_a_lid_or_into_a_cup_face_up_and_gpd_grasps_the_lid():
    from wastesort.grasp.antipodal import outward_normals
    from wastesort.grasp.gpd import plan_gpd

    rng = np.random.default_rng(2)
    r, a = 0.033 * np.sqrt(rng.uniform(0, 1, 1500)), rng.uniform(0, 2 * np.pi, 1500)
    # A standing can seen from above: its lid alone, the centre level with every point.
    lid = np.c_[r * np.cos(a), r * np.sin(a), 0.08 + rng.normal(0, 0.0005, 1500)]
    # Into a cup: the inner bottom below the centre of what is seen, and the far inner wall.
    wall_a, wall_z = rng.uniform(0, np.pi, 1500), rng.uniform(0.01, 0.09, 1500)
    cup = np.r_[
        np.c_[r * np.cos(a), r * np.sin(a), np.full(1500, 0.01)],
        np.c_[0.033 * np.cos(wall_a), 0.033 * np.sin(wall_a), wall_z],
    ]
    up = FLOOR.n
    assert (outward_normals(lid, up) @ up > 0.0).all()
    bottom = outward_normals(cup, up)[:1500]
    assert (bottom @ up > 0.9).mean() > 0.95
    plan = plan_gpd(lid, robotiq_2f85(), GraspConstraints(support=FLOOR))
    assert plan.best is not None, plan.reason  # the lid's normals face up, as asserted above
    assert np.degrees(np.arccos(-plan.best.approach[2])) <= 30.0


def test_gpd_straddles_a_standing_cup_from_above():
    from wastesort.grasp.gpd import plan_gpd

    rng = np.random.default_rng(4)
    r, h, k = 0.033, 0.09, 1500
    a, z = rng.uniform(0, 2 * np.pi, k), rng.uniform(0.002, h, k)
    near, far = a < np.pi, a >= np.pi  # seen from above at an angle: the near side's outside
    ring = np.c_[r * np.cos(a), r * np.sin(a), z]
    inner = 0.97 * ring[far]  # the far side's inner wall
    rb, ab = 0.03 * np.sqrt(rng.uniform(0, 1, 500)), rng.uniform(0, 2 * np.pi, 500)
    bottom = np.c_[rb * np.cos(ab), rb * np.sin(ab), np.full(500, 0.004)]
    cup = np.r_[ring[near], inner, bottom] + rng.normal(0, 0.0005, (k + 500, 3))
    plan = plan_gpd(cup, robotiq_2f85(), GraspConstraints(support=FLOOR))
    # Every wall frame's hands are level; the top above the centroid gives hands within Θ, one
    # of them across the whole cup.
    assert plan.best is not None, plan.reason
    assert all(np.degrees(np.arccos(-g.approach[2])) <= 30.0 for g in plan.grasps)
    assert any(np.linalg.norm(g.position[:2]) < 0.015 and g.width > 0.06 for g in plan.grasps)
