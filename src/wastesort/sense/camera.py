"""RGB-D cameras over MuJoCo's offscreen renderer: colour, metric depth, instance segmentation.

Camera frame C follows the OpenCV/Drake convention (x right, y down, z along the optical axis),
so a pixel (u, v) with depth z back-projects as p_C = z · K⁻¹ [u, v, 1]ᵀ and p_W = X_WC p_C.
MuJoCo's own camera looks along −z with y up; `X_WC` converts.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

# MuJoCo camera axes → OpenCV camera axes.
_R_MJ_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class RGBDFrame:
    camera: str
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metres along the optical axis; 0 where nothing was hit
    seg: np.ndarray  # (H, W) int32 item id, −1 for anything that is not an item
    K: np.ndarray  # (3, 3) intrinsics
    X_WC: np.ndarray  # (4, 4) pose of the camera frame C in W


def one_render_thread() -> None:
    """For a pool's worker processes, before they render: Mesa's CPU rasteriser starts a thread
    per core in each process, and with the pool already filling the cores they only contend.
    Measured: GPD's plan median over 60 heaps in `bench grasp` with two workers 114 → 98 ms;
    `wastesort dataset --images 30 --workers 2`, 4 runs paired with the default: 0.97× the wall
    time (0.95–0.99), 0.93× the CPU time, the same labels."""
    os.environ.setdefault("LP_NUM_THREADS", "1")


def intrinsics(fovy_deg: float, width: int, height: int) -> np.ndarray:
    """Pinhole K for MuJoCo's square pixels and centred principal point."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])


def camera_pose(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> np.ndarray:
    c = model.camera(camera).id
    X_WC = np.eye(4)
    X_WC[:3, :3] = data.cam_xmat[c].reshape(3, 3) @ _R_MJ_CV
    X_WC[:3, 3] = data.cam_xpos[c]
    return X_WC


class RGBDCamera:
    """Renders one named camera of a model. Keep one per camera: a renderer owns a GL context."""

    def __init__(self, model: mujoco.MjModel, camera: str, width: int, height: int):
        self.model = model
        self.camera = camera
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.K = intrinsics(model.cam_fovy[model.camera(camera).id], width, height)
        # Segmentation comes back as (object id, object type); items are identified by their geoms.
        self.scene_option = mujoco.MjvOption()
        self.scene_option.geomgroup[3] = 0  # collision hulls stay hidden; visuals are group 2

    def capture(self, data: mujoco.MjData, geom_item: np.ndarray) -> RGBDFrame:
        r = self.renderer
        r.update_scene(data, self.camera, scene_option=self.scene_option)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(data, self.camera, scene_option=self.scene_option)
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        r.update_scene(data, self.camera, scene_option=self.scene_option)
        ids = r.render()
        r.disable_segmentation_rendering()
        seg = np.full(ids.shape[:2], -1, dtype=np.int32)
        is_geom = ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM
        seg[is_geom] = geom_item[ids[..., 0][is_geom]]
        depth[depth >= self.model.stat.extent * self.model.vis.map.zfar * 0.99] = 0.0
        return RGBDFrame(
            self.camera, rgb, depth, seg, self.K.copy(), camera_pose(self.model, data, self.camera)
        )

    def close(self) -> None:
        self.renderer.close()
