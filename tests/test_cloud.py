"""Point-cloud tools on clouds whose geometry is known exactly."""

import numpy as np
import pytest

from wastesort.sense.camera import intrinsics
from wastesort.sense.cloud import (
    Plane,
    above_plane,
    back_project,
    back_project_grid,
    mask_window,
    normals,
    plane_from_points,
    ransac_plane,
    remove_grid_outliers,
    remove_outliers,
    scene_points,
    voxel_down,
)


def _looking_down(height: float) -> np.ndarray:
    """A camera `height` above the origin looking straight down (OpenCV axes: z toward −Z_W)."""
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X_WC[2, 3] = height
    return X_WC


def test_back_projection_of_a_flat_floor_lands_on_it_and_drops_invalid_depth():
    K = intrinsics(60.0, 64, 48)
    depth = np.full((48, 64), 2.0, np.float32)
    depth[0, 0] = np.nan
    depth[0, 1] = 0.0
    mask = np.ones_like(depth, bool)
    p_W = back_project(depth, mask, K, _looking_down(2.0))
    assert p_W.shape == (48 * 64 - 2, 3)
    np.testing.assert_allclose(p_W[:, 2], 0.0, atol=1e-9)
    # The floor seen fills the field of view: half-height = z tan(fovy / 2).
    assert np.abs(p_W[:, 1]).max() == pytest.approx(2.0 * np.tan(np.radians(30)), rel=0.03)


def test_back_projection_puts_the_principal_point_on_the_optical_axis():
    K = intrinsics(45.0, 40, 40)
    depth = np.zeros((40, 40), np.float32)
    depth[19:21, 19:21] = 1.5  # the four pixels around the image centre
    p_W = back_project(depth, depth > 0, K, _looking_down(3.0))
    np.testing.assert_allclose(p_W.mean(0), [0, 0, 1.5], atol=1e-9)


def test_voxel_down_keeps_one_mean_point_per_voxel():
    p = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.51, 0.0, 0.0]])
    out = voxel_down(p, 0.1)
    assert len(out) == 2
    assert any(np.allclose(q, [0.02, 0.02, 0.02]) for q in out)


def test_outlier_removal_drops_far_points_only():
    rng = np.random.default_rng(0)
    blob = rng.normal(0, 0.01, (500, 3))
    far = np.array([[1.0, 1.0, 1.0], [-1.0, 0.5, 0.2]])
    kept = remove_outliers(np.vstack([blob, far]))
    assert len(kept) >= 480
    assert np.abs(kept).max() < 0.1


def test_the_organized_cloud_holds_the_same_points_in_pixel_order():
    rng = np.random.default_rng(1)
    K = intrinsics(60.0, 64, 48)
    depth = rng.uniform(1.0, 2.0, (48, 64)).astype(np.float32)
    depth[20, 30] = np.nan
    mask = np.zeros((48, 64), bool)
    mask[10:30, 25:40] = True
    mask[47, 63] = True  # a far pixel stretches the window to the image corner
    X_WC = _looking_down(2.5)
    grid = back_project_grid(depth, mask, K, X_WC)
    assert grid.shape == (38, 39, 3)  # rows 10..47, columns 25..63
    points = grid[np.isfinite(grid[..., 2])]
    np.testing.assert_allclose(points, back_project(depth, mask, K, X_WC))
    assert mask_window(np.zeros_like(mask)) is None
    assert back_project_grid(depth, np.zeros_like(mask), K, X_WC).size == 0


def test_grid_outlier_removal_drops_flying_pixels_and_lone_points():
    K = intrinsics(60.0, 64, 48)
    depth = np.full((48, 64), 2.0, np.float32)
    depth[24, 32] = 1.2  # a flying pixel: its neighbours lie 0.8 m behind it
    depth[5, 50] = 1.9  # a lone pixel: nothing of the mask around it
    mask = np.zeros((48, 64), bool)
    mask[15:35, 20:45] = True
    mask[5, 50] = True
    grid = back_project_grid(depth, mask, K, _looking_down(2.0))
    kept = remove_grid_outliers(grid)
    assert len(kept) == 20 * 25 - 1
    np.testing.assert_allclose(kept[:, 2], 0.0, atol=1e-6)  # only floor points are left
    assert remove_grid_outliers(np.full((3, 3, 3), np.nan)).shape == (0, 3)


def test_grid_outlier_removal_keeps_both_sides_of_a_step_in_the_object():
    K = intrinsics(60.0, 64, 48)
    depth = np.full((48, 64), 2.0, np.float32)
    depth[:, 32:] = 1.7  # a box's top beside the floor, one mask
    mask = np.zeros((48, 64), bool)
    mask[15:35, 20:45] = True
    grid = back_project_grid(depth, mask, K, _looking_down(2.0))
    kept = remove_grid_outliers(grid)
    on_top = np.isclose(kept[:, 2], 0.3, atol=1e-5)
    assert on_top.sum() >= 0.97 * 20 * 13 and (~on_top).sum() >= 0.97 * 20 * 12
    # The k-d tree rule on the same points drops more of the outline of a grid this regular.
    assert len(kept) >= len(remove_outliers(grid[np.isfinite(grid[..., 2])]))


def test_normals_of_a_plane_point_to_the_eye():
    rng = np.random.default_rng(1)
    p = np.c_[rng.uniform(-1, 1, (300, 2)), np.zeros(300)]
    n = normals(p, np.array([0.0, 0.0, 5.0]))
    np.testing.assert_allclose(n, np.tile([0, 0, 1.0], (300, 1)), atol=1e-6)
    n_below = normals(p, np.array([0.0, 0.0, -5.0]))
    np.testing.assert_allclose(n_below[:, 2], -1.0, atol=1e-6)


def test_plane_from_four_points_and_the_points_above_it():
    corners = np.array([[0, 0, 0.8], [1, 0, 0.8], [0, 1, 0.8], [1, 1, 0.8]], float)
    plane = plane_from_points(corners).facing(np.array([0, 0, 10.0]))
    np.testing.assert_allclose(plane.n, [0, 0, 1], atol=1e-12)
    assert plane.d == pytest.approx(0.8)
    p = np.array([[0.5, 0.5, 0.801], [0.5, 0.5, 0.85], [0.2, 0.3, 0.7]])
    np.testing.assert_allclose(above_plane(p, plane, 0.005), [[0.5, 0.5, 0.85]])
    with pytest.raises(ValueError, match="at least 3"):
        plane_from_points(corners[:2])


def test_ransac_finds_the_support_plane_under_clutter():
    rng = np.random.default_rng(2)
    tilt = np.array([0.05, 0.0, 1.0]) / np.linalg.norm([0.05, 0.0, 1.0])
    floor = np.c_[rng.uniform(-1, 1, (2000, 2)), np.zeros(2000)]
    floor[:, 2] = -(tilt[0] * floor[:, 0]) / tilt[2] + rng.normal(0, 0.001, 2000)
    clutter = rng.uniform([-0.2, -0.2, 0.05], [0.2, 0.2, 0.3], (800, 3))
    plane, inliers = ransac_plane(np.vstack([floor, clutter]), 0.005, rng)
    plane = plane.facing(np.array([0, 0, 5.0]))
    assert isinstance(plane, Plane)
    np.testing.assert_allclose(plane.n, tilt, atol=2e-3)
    assert inliers[:2000].mean() > 0.97 and inliers[2000:].mean() < 0.02


def test_scene_points_keep_what_stands_on_the_support_near_the_target_only():
    K = intrinsics(60.0, 64, 48)
    depth = np.full((48, 64), 2.0, np.float32)  # the floor, z = 0
    depth[20:28, 40:48] = 1.95  # a 5 cm guard to the side
    floor = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    X_WC = _looking_down(2.0)
    guard = back_project(depth, depth < 2.0, K, X_WC).mean(0)
    near = scene_points(depth, K, X_WC, floor, guard + [-0.05, 0, 0], radius_m=0.2)
    assert len(near) > 0
    np.testing.assert_allclose(near[:, 2], 0.05, atol=1e-6)  # the floor itself is left out
    far = scene_points(depth, K, X_WC, floor, guard + [-0.5, 0, 0], radius_m=0.2)
    assert len(far) == 0
