"""Point clouds from RGB-D masks, and the few tools a grasp planner needs them cleaned with.

Back-projection is DrakeSort's eq. 1: a pixel (u, v) with depth z is the point
p_C = z · K⁻¹ [u, v, 1]ᵀ in the camera frame, and p_W = X_WC · p_C in the world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def mask_window(mask: np.ndarray, pad: int = 0) -> tuple[slice, slice] | None:
    """Rows and columns of the mask's bounding box grown by `pad` pixels, clipped to the image;
    None for an empty mask. An item covers a few thousand of a frame's 300 000 pixels, so
    per-pixel work is done inside this window."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if len(rows) == 0:
        return None
    h, w = mask.shape
    return (
        slice(max(rows[0] - pad, 0), min(rows[-1] + 1 + pad, h)),
        slice(max(cols[0] - pad, 0), min(cols[-1] + 1 + pad, w)),
    )


def _world_points(u, v, z, K: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    p_C = np.stack([(u + 0.5 - K[0, 2]) * z / K[0, 0], (v + 0.5 - K[1, 2]) * z / K[1, 1], z], -1)
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3]


def back_project(depth: np.ndarray, mask: np.ndarray, K: np.ndarray, X_WC: np.ndarray):
    """World points (N, 3) of the mask's pixels whose depth is finite and positive."""
    window = mask_window(mask)
    if window is None:
        return np.zeros((0, 3))
    rs, cs = window
    d = depth[rs, cs]
    v, u = np.nonzero(mask[rs, cs] & np.isfinite(d) & (d > 0))
    return _world_points(u + cs.start, v + rs.start, d[v, u].astype(float), K, X_WC)


def back_project_grid(depth: np.ndarray, mask: np.ndarray, K: np.ndarray, X_WC: np.ndarray):
    """The mask's pixels as world points kept in their image layout (an organized cloud):
    (h, w, 3) over the mask's window, NaN off the mask and where depth is not finite and
    positive. Pixel neighbours are then cloud neighbours, with no search."""
    window = mask_window(mask)
    if window is None:
        return np.full((0, 0, 3), np.nan)
    rs, cs = window
    d = depth[rs, cs].astype(float)
    z = np.where(mask[rs, cs] & np.isfinite(d) & (d > 0), d, np.nan)
    v, u = np.mgrid[rs, cs]
    return _world_points(u, v, z, K, X_WC)


def scene_points(
    depth: np.ndarray,
    K: np.ndarray,
    X_WC: np.ndarray,
    support: Plane,
    p_W_centre: np.ndarray,
    radius_m: float = 0.2,
    margin_m: float = 0.004,
    voxel_m: float = 0.004,
    leave_out: np.ndarray | None = None,
) -> np.ndarray:
    """Everything a depth image shows standing on the support within `radius_m` (across the
    support) of `p_W_centre`, down-sampled: the cloud a hand must not run into, which holds the
    station's own parts (a conveyor's guards) as well as the items. `leave_out`: pixels not to
    count (the target's own, whose outline runs a pixel or two past its cleaned cloud's)."""
    keep_px = np.ones(depth.shape, bool) if leave_out is None else ~leave_out
    p = back_project(depth, keep_px, K, X_WC)
    n = support.n
    off = (p - p_W_centre) - np.outer((p - p_W_centre) @ n, n)
    keep = (np.einsum("ij,ij->i", off, off) < radius_m**2) & (support.height(p) > margin_m)
    return voxel_down(p[keep], voxel_m)


def voxel_down(p: np.ndarray, voxel: float) -> np.ndarray:
    """One point per occupied voxel of edge `voxel`: the mean of the points that fall in it, in
    the order of the voxels' (x, y, z) indices."""
    if len(p) == 0:
        return p
    keys = np.floor(p / voxel).astype(np.int64)
    keys -= keys.min(0)
    span = keys.max(0) + 1
    # One integer per voxel that sorts as its (x, y, z) row would: np.unique over rows is ~10×
    # slower, and this runs on every view's cloud in every perception step.
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    sums = [np.bincount(inverse, weights=p[:, i], minlength=len(counts)) for i in range(3)]
    return np.stack(sums, 1) / counts[:, None]


def remove_outliers(p: np.ndarray, k: int = 16, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal: drop points whose mean distance to their k nearest
    neighbours exceeds the cloud's mean of that distance by `std_ratio` standard deviations."""
    if len(p) <= k:
        return p
    d, _ = cKDTree(p).query(p, k + 1)
    mean_d = d[:, 1:].mean(1)
    return p[mean_d <= mean_d.mean() + std_ratio * mean_d.std()]


def remove_grid_outliers(grid: np.ndarray, k: int = 4, std_ratio: float = 2.0) -> np.ndarray:
    """`remove_outliers` for an organized cloud (`back_project_grid`, NaN where no point): a
    point's k nearest neighbours are taken among its 8 pixel neighbours, so there is no k-d tree
    to build or search. The nearest k, not all 8: a point beside a depth step in the object (a
    cup's rim over its inside) has half its pixel neighbours across the step, yet it is no
    outlier. Returns the kept points (N, 3) in row-major pixel order; a point with no
    neighbour is dropped."""
    valid = np.isfinite(grid[..., 2])
    if not valid.any():
        return np.zeros((0, 3))
    h, w = valid.shape
    padded = np.pad(grid, ((1, 1), (1, 1), (0, 0)), constant_values=np.nan)
    shifts = [(dv, du) for dv in (-1, 0, 1) for du in (-1, 0, 1) if dv or du]
    dist = np.stack(
        [
            np.linalg.norm(padded[1 + dv : 1 + dv + h, 1 + du : 1 + du + w] - grid, axis=-1)
            for dv, du in shifts
        ]
    )[:, valid]
    nearest = np.sort(np.where(np.isfinite(dist), dist, np.inf), axis=0)[:k]
    seen = np.isfinite(nearest)
    alone = ~seen[0]
    mean_d = np.where(seen, nearest, 0.0).sum(0) / np.maximum(seen.sum(0), 1)
    if alone.all():
        return np.zeros((0, 3))
    limit = mean_d[~alone].mean() + std_ratio * mean_d[~alone].std()
    return grid[valid][~alone & (mean_d <= limit)]


def normals(p: np.ndarray, p_W_eye: np.ndarray, k: int = 16) -> np.ndarray:
    """Unit surface normals (N, 3) by PCA of each point's k neighbours, turned toward the eye:
    the least-variance direction of the neighbourhood is the normal up to sign."""
    if len(p) < 3:
        return np.zeros_like(p)
    _, idx = cKDTree(p).query(p, min(k, len(p)))
    nb = p[idx] - p[idx].mean(1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
    n = vecs[:, :, 0]
    flip = np.einsum("ni,ni->n", n, p_W_eye - p) < 0
    n[flip] *= -1
    return n


@dataclass(frozen=True)
class Plane:
    """Points x with n·x = d; n is a unit normal."""

    n: np.ndarray
    d: float

    def height(self, p: np.ndarray) -> np.ndarray:
        return p @ self.n - self.d

    def basis(self) -> np.ndarray:
        """Columns e1, e2, n: a right-handed frame whose third axis is the plane's normal."""
        n = self.n / np.linalg.norm(self.n)
        e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        return np.stack([e1, np.cross(n, e1), n], 1)

    def facing(self, p_W_up: np.ndarray) -> Plane:
        """The same plane with n turned so that p_W_up lies on its positive side."""
        return self if self.height(p_W_up[None])[0] >= 0 else Plane(-self.n, -self.d)


def plane_from_points(p: np.ndarray) -> Plane:
    """Least-squares plane through ≥ 3 points (the conveyor paper's belt calibration uses 4)."""
    if len(p) < 3:
        raise ValueError(f"a plane needs at least 3 points, got {len(p)}")
    c = p.mean(0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[2]
    return Plane(n, float(n @ c))


def ransac_plane(
    p: np.ndarray, tol: float, rng: np.random.Generator, iters: int = 200
) -> tuple[Plane, np.ndarray]:
    """The plane with the most points within `tol`, refitted to its inliers; returns it and the
    inlier mask. Hypotheses are drawn all at once, so the loop is over nothing but numpy."""
    if len(p) < 3:
        raise ValueError(f"RANSAC needs at least 3 points, got {len(p)}")
    tri = p[rng.integers(0, len(p), (iters, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n, tri = n[ok] / norm[ok, None], tri[ok]
    d = np.einsum("hi,hi->h", n, tri[:, 0])
    sample = p if len(p) <= 4000 else p[rng.choice(len(p), 4000, replace=False)]
    votes = (np.abs(sample @ n.T - d) < tol).sum(0)
    best = int(np.argmax(votes))
    inliers = np.abs(p @ n[best] - d[best]) < tol
    return plane_from_points(p[inliers]), inliers


def above_plane(p: np.ndarray, plane: Plane, margin: float) -> np.ndarray:
    """The points more than `margin` above the plane (on the side its normal points to)."""
    return p[plane.height(p) > margin]
