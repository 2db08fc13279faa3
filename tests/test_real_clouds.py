"""Grasps on unsegmented depth clouds as a real camera gives them: PCL's compressed PCDs, local
grasps on objects wider than the stroke, the support found per object, and `eval-clouds`."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wastesort.grasp.candidate import GraspConstraints
from wastesort.grasp.hand import robotiq_2f85
from wastesort.sense.cloud import Plane

FLOOR = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
BOARD_TOP = 0.06  # a box lid the objects stand on, above the table


def write_compressed_pcd(path, fields: dict[str, np.ndarray]) -> None:
    """A PCD as PCL saves it by default: binary_compressed, each field's column after another,
    LZF-compressed, after two uint32 sizes."""
    import lzf

    n = len(next(iter(fields.values())))
    types = {"f4": ("F", 4), "u4": ("U", 4)}
    names = " ".join(fields)
    size = " ".join(str(types[a.dtype.str[1:]][1]) for a in fields.values())
    kind = " ".join(types[a.dtype.str[1:]][0] for a in fields.values())
    head = (
        f"VERSION 0.7\nFIELDS {names}\nSIZE {size}\nTYPE {kind}\n"
        f"COUNT {' '.join('1' * len(fields))}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\nDATA binary_compressed\n"
    )
    raw = b"".join(np.ascontiguousarray(a).tobytes() for a in fields.values())
    packed = lzf.compress(raw)
    path.write_bytes(head.encode() + np.array([len(packed), len(raw)], "<u4").tobytes() + packed)


def test_compressed_pcds_read_back_every_field_and_cut_ones_are_one_line_errors(tmp_path):
    from wastesort.errors import WastesortError
    from wastesort.sense.cloud_files import load_cloud, load_pcd_fields

    rng = np.random.default_rng(0)
    p = rng.normal(size=(5000, 3)).astype(np.float32)
    label = rng.integers(0, 50, 5000).astype(np.uint32)
    path = tmp_path / "frame.pcd"
    write_compressed_pcd(path, {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "label": label})
    got = load_pcd_fields(path)
    np.testing.assert_array_equal(got["label"], label)
    np.testing.assert_array_equal(load_cloud(path), p.astype(float))
    cut = tmp_path / "cut.pcd"
    cut.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(WastesortError, match="cut.pcd: PCD binary_compressed"):
        load_cloud(cut)


def _open_ring(radius, height, n=6000, seed=0, wall=0.003):
    """A bucket or a wide cup standing open on z = 0, as a camera above and to one side sees it:
    the near side's outer wall, the far side's inner wall, the rim, and the inner bottom."""
    rng = np.random.default_rng(seed)
    a, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.003, height, n)
    near = np.sin(a) < 0
    r = np.where(near, radius, radius - wall)
    walls = np.c_[r * np.cos(a), r * np.sin(a), z]
    rim_a = rng.uniform(0, 2 * np.pi, n // 6)
    rim_r = rng.uniform(radius - wall, radius, n // 6)
    rim = np.c_[rim_r * np.cos(rim_a), rim_r * np.sin(rim_a), np.full(n // 6, height)]
    rb, ab = (radius - wall) * np.sqrt(rng.uniform(0, 1, n // 3)), rng.uniform(0, 2 * np.pi, n // 3)
    bottom = np.c_[rb * np.cos(ab), rb * np.sin(ab), np.full(n // 3, 0.003)]
    cloud = np.r_[walls, rim, bottom]
    return cloud + rng.normal(0, 0.0005, cloud.shape)


def test_gpd_takes_a_bucket_wider_than_the_stroke_by_its_wall_and_refuses_a_closed_box():
    from wastesort.bench.clouds import between_pads
    from wastesort.grasp.gpd import plan_gpd

    hand = robotiq_2f85()
    bucket = _open_ring(0.08, 0.14)  # 16 cm across: the open gap is 8.5 cm
    plan = plan_gpd(bucket, hand, GraspConstraints(support=FLOOR))
    assert plan.best is not None, plan.reason
    for g in plan.grasps:
        assert np.degrees(np.arccos(-g.approach[2])) <= 30.0 and g.width < hand.max_stroke
        gap = bucket[between_pads(g, bucket, hand)]
        # Across the wall: what the pads close on is the wall, up to its rim, not the inside.
        assert len(gap) and np.linalg.norm(gap[:, :2], axis=1).min() > 0.08 - 0.02
        assert abs(g.closing[2]) < 0.6  # closing across the wall, not down it
    rng = np.random.default_rng(1)
    box = rng.uniform(-0.5, 0.5, (20000, 3)) * [0.16, 0.2, 0.08]  # closed: a lid and four sides
    face = rng.integers(0, 5, len(box))
    box[face == 0, 2] = 0.04
    for f, (axis, half) in enumerate([(0, 0.08), (0, -0.08), (1, 0.1), (1, -0.1)], start=1):
        box[face == f, axis] = half
    box[:, 2] += 0.04
    closed = plan_gpd(box, hand, GraspConstraints(support=FLOOR))
    assert closed.best is None and "no rim, wall or handle" in closed.reason


def test_scores_of_any_planner_are_the_scorers_and_repeated_hands_are_dropped():
    from wastesort.grasp.center import plan_center
    from wastesort.grasp.gpd import plan_gpd, rescored

    hand = robotiq_2f85()
    rng = np.random.default_rng(3)
    can = np.c_[rng.uniform(-0.06, 0.06, 4000), 0.033 * np.cos(a := rng.uniform(0, np.pi, 4000)),
                0.033 + 0.033 * np.sin(a)]  # fmt: skip
    c = GraspConstraints(support=FLOOR)
    plan = plan_gpd(can, hand, c)
    poses = [np.r_[np.round(g.X_WG[:3, 3], 3), np.round(g.X_WG[:3, :3].ravel(), 2)]
             for g in plan.grasps]  # fmt: skip
    assert len(np.unique(poses, axis=0)) == len(poses) > 1
    # GPD's own scores are what `rescored` gives its hands: one model for every planner.
    again = rescored(plan.grasps, can, hand, c)
    np.testing.assert_allclose(sorted(g.score for g in again), sorted(g.score for g in plan.grasps),
                               atol=1e-9)  # fmt: skip
    centre = rescored(plan_center(can, hand, c).grasps, can, hand, c)
    assert 0.0 < centre[0].score < 1.0 and centre[0].method == "center"


def _board_scene():
    """A table with a box lid on it and two items on the lid, a can on the table beside it, and
    clutter cut by the edges of the view; one camera above and in front, looking down at it."""
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1], rgba=[0.6] * 4)
    parts = [  # (type, size, pos, item): item 0 is the table's, 1.. the objects
        (mujoco.mjtGeom.mjGEOM_BOX, [0.1, 0.075, BOARD_TOP / 2], [0, 0, BOARD_TOP / 2], 1),
        (mujoco.mjtGeom.mjGEOM_CYLINDER, [0.033, 0.06], [-0.05, 0.02, BOARD_TOP + 0.06], 2),
        (mujoco.mjtGeom.mjGEOM_BOX, [0.025, 0.04, 0.03], [0.055, -0.02, BOARD_TOP + 0.03], 3),
        (mujoco.mjtGeom.mjGEOM_CYLINDER, [0.03, 0.05], [0.0, -0.16, 0.05], 4),
        (mujoco.mjtGeom.mjGEOM_BOX, [0.1, 0.05, 0.04], [0.62, 0.3, 0.04], 5),  # clutter at the edge
        (mujoco.mjtGeom.mjGEOM_BOX, [0.06, 0.06, 0.09], [-0.62, 0.25, 0.09], 6),
    ]
    for t, size, pos, _ in parts:
        spec.worldbody.add_geom(type=t, size=size, pos=pos, rgba=[0.8, 0.5, 0.3, 1])
    spec.worldbody.add_camera(name="eye", pos=[0, -0.75, 0.75], xyaxes=[1, 0, 0, 0, 0.7, 0.7])
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    geom_item = np.array([-1] + [k for *_, k in parts])
    return m, d, geom_item


@pytest.fixture(scope="module")
def board_frame():
    from wastesort.sense.camera import RGBDCamera
    from wastesort.sense.cloud import back_project

    m, d, geom_item = _board_scene()
    cam = RGBDCamera(m, "eye", 640, 480)
    f = cam.capture(d, geom_item)
    cam.close()
    rng = np.random.default_rng(0)
    z = f.depth.astype(float)
    z = np.round(z + rng.normal(0, 0.001 + 0.002 * z**2), 3)  # a D435's noise and mm steps
    valid = z > 0
    p_C = back_project(z, valid, f.K, np.eye(4))
    labels = np.where(f.seg[valid] >= 1, 10 * (f.seg[valid] + 1), 1).astype(np.uint32)
    X_CW = np.linalg.inv(f.X_WC)
    return p_C, labels, X_CW


def test_objects_on_a_raised_board_stand_on_the_board_and_each_gets_a_grasp(board_frame):
    from wastesort.grasp.raw_cloud import plan_on_cloud

    p_C, labels, X_CW = board_frame
    result = plan_on_cloud(p_C, robotiq_2f85(), "gpd", 0)
    lid_C = X_CW[:3, :3] @ [0, 0, BOARD_TOP] + X_CW[:3, 3]
    table_C = X_CW[:3, 3]
    owners = {_owner(p_C, labels // 10, obj): k for k, obj in enumerate(result.objects)}
    # Item k is labelled 10 (k + 1): the lid is 2, the can and the box on it 3 and 4, the can on
    # the table 5.
    for item, stands_on in ((3, lid_C), (4, lid_C), (5, table_C)):
        assert item in owners, f"object {item} not found: {sorted(owners)}"
        k = owners[item]
        assert abs(float(result.supports[k].height(stands_on[None])[0])) < 0.006
        assert any(j == k for j, _ in result.grasps), f"object {item} has no grasp"
    assert 2 not in owners or abs(result.supports[owners[2]].height(table_C[None])[0]) < 0.006


def _owner(p, owner, obj):
    from scipy.spatial import cKDTree

    _, i = cKDTree(p).query(obj)
    values, counts = np.unique(owner[i], return_counts=True)
    return int(values[np.argmax(counts)])


def test_eval_clouds_scores_labelled_frames_and_leaves_out_a_broken_file(board_frame, tmp_path):
    p_C, labels, _ = board_frame
    frames = tmp_path / "frames"
    frames.mkdir()
    p32 = p_C.astype(np.float32)
    columns = {"x": p32[:, 0], "y": p32[:, 1], "z": p32[:, 2], "label": labels}
    write_compressed_pcd(frames / "board.pcd", columns)
    (frames / "broken.pcd").write_bytes(b"VERSION 0.7\nFIELDS x y\nDATA ascii\n")
    np.save(frames / "unlabelled.npy", p_C)
    out = tmp_path / "eval"
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "eval-clouds", "--clouds", str(frames),
         "--out", str(out), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    said = [line for line in r.stderr.splitlines() if line.strip()]  # the bar leaves a blank
    assert len(said) == 1 and "broken.pcd" in said[0]
    s = json.loads(r.stdout)
    assert s["clouds"] == 3 and s["unreadable"] == 1 and s["labelled"] == 1
    # The board frame's labelled objects: the lid, the two items on it, the can beside it, and
    # the clutter at the edges; the unlabelled frame's, those the planner found.
    assert s["objects"] >= 6 + 4
    assert s["objects_fitting_grasped"] >= 0.75 and s["best_on_object"] == 1.0
    rows = [json.loads(line) for line in (out / "clouds.jsonl").read_text().splitlines()]
    assert [Path(row["path"]).name for row in rows] == ["board.pcd", "broken.pcd", "unlabelled.npy"]
    assert json.loads((out / "summary.json").read_text()) == s


def test_eval_clouds_needs_a_folder_with_clouds(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "eval-clouds", "--clouds", str(tmp_path)],
        capture_output=True, text=True,
    )  # fmt: skip
    said = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(said) == 1 and "clouds" in said[0]


def test_a_cup_stays_one_object_though_its_walls_stand_above_its_inner_bottom():
    from wastesort.grasp.raw_cloud import stacked
    from wastesort.sense.cloud import normals, voxel_down

    cup = voxel_down(_open_ring(0.045, 0.1), 0.003)
    eye = np.array([0.0, -0.5, 0.6])
    parts = stacked(cup, normals(cup, eye), FLOOR, 0.006, 0.015)
    assert len(parts) == 1 and len(parts[0].points) == len(cup)
    # A can standing on the cup's rim's level is another object: a box on a box.
    rng = np.random.default_rng(5)
    lid = np.c_[rng.uniform(-0.1, 0.1, (3000, 2)), np.full(3000, 0.06)]
    sides = np.c_[rng.uniform(-0.1, 0.1, 2000), np.full(2000, -0.1), rng.uniform(0, 0.06, 2000)]
    a = rng.uniform(0, np.pi, 2000)
    can = np.c_[0.03 * np.cos(a), -0.03 * np.sin(a), 0.06 + rng.uniform(0, 0.1, 2000)]
    top = np.c_[0.03 * np.sqrt(rng.uniform(0, 1, 800)) * np.cos(b := rng.uniform(0, 6.3, 800)),
                0.03 * np.sqrt(rng.uniform(0, 1, 800)) * np.sin(b), np.full(800, 0.16)]  # fmt: skip
    lid = lid[np.linalg.norm(lid[:, :2], axis=1) > 0.03]  # under the can: out of sight
    scene = voxel_down(np.r_[lid, sides, can, top] + rng.normal(0, 0.0005, (len(lid) + 4800, 3)),
                       0.003)  # fmt: skip
    parts = stacked(scene, normals(scene, eye), FLOOR, 0.006, 0.015)
    assert len(parts) == 2
    on_lid = min(parts, key=lambda o: len(o.points))
    assert abs(on_lid.support.d - 0.06) < 0.004 and on_lid.points[:, 2].min() > 0.055
