"""GarbageNet's station: a Panda on a 3-DoF planar base, bins on its back and an RGB-D
camera on a mast, in a walled room with garbage scattered over a randomised floor.

The base's x, y and yaw joints are velocity-controlled, as the real SUMMIT-XL base is through its
admittance interface; the arm keeps Menagerie's joint actuators until motion control replaces
them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from wastesort.errors import ConfigError
from wastesort.motion.limits import PANDA as PANDA_LIMITS
from wastesort.world.layouts import FloorLayout
from wastesort.world.parts import BinSite, add_bin, add_box, add_velocity_actuator
from wastesort.world.robots import ArmUnit, attach_panda
from wastesort.world.scene import Scene, compile_scene, new_world_spec
from wastesort.world.spawn import add_items, resting_height, resting_quat
from wastesort.world.taxonomy import Bin

from .stage import ArmDrive, add_room, add_station_camera, drive_arm, run_for

BASE_JOINTS = ("base/x", "base/y", "base/yaw")
BASE_CLEARANCE_M = 0.06  # chassis floats this high: its slides fix the height, wheels are looks
ITEM_OBSTACLE_GAP_M = 0.3  # items spawn at least this far outside an obstacle
PASSAGE_M = 1.1  # random obstacles leave at least this much between each other and the walls


@dataclass
class FloorStation:
    layout: FloorLayout
    scene: Scene
    arm: ArmUnit
    drive: ArmDrive
    rng: np.random.Generator
    floor_style: str
    obstacles: list[tuple[float, float, float, float, float]]  # (x, y, sx, sy, h) in W
    watchers: list[Callable[[], None]] = field(default_factory=list)  # called after every step

    @classmethod
    def build(cls, layout: FloorLayout, seed: int) -> FloorStation:
        rng = np.random.default_rng(seed)
        spec = new_world_spec("floor")
        style = add_room(spec, layout.room_size, layout.randomize, rng, layout.floor_texture)
        _add_walls(spec, layout.room_size)
        obstacles = list(layout.obstacles) + _random_obstacles(rng, layout)
        for i, (x, y, sx, sy, h) in enumerate(obstacles):
            add_box(spec.worldbody, f"obstacle{i}", (sx, sy, h), (x, y, h / 2),
                    (0.55, 0.42, 0.3, 1))  # fmt: skip

        base, bins = _add_mobile_base(spec, layout)
        mount = (0.16, 0.0, layout.base_height)  # in the base frame; IK works in that frame
        attach = functools.partial(attach_panda, tau_max=PANDA_LIMITS.tau_max)
        arm = attach(spec, base.add_frame(pos=list(mount)))
        cams = layout.camera
        mast = (layout.base_footprint[0] / 2 - 0.05, layout.base_footprint[1] / 2 - 0.05)
        eye = (*mast, layout.base_height + 0.75)
        cameras = [
            add_station_camera(base, "head", eye, (mast[0] + 1.0, 0.0, 0.0), cams, rng),
            add_station_camera(
                spec.worldbody, "overview", (1.8, -1.6, 1.6), (0.0, 0.1, 0.3), cams, None
            ),
        ]

        poses = _scatter(rng, layout, obstacles)
        items, _ = add_items(spec, rng, layout.kinds, poses)
        scene = compile_scene(spec, items, bins, cameras)
        # The arm's plans are checked against the bins it carries: on the way back from a drop
        # the open hand swept through a bin's wall, which shut the fingers past each other
        # (seed 9308), and every later grasp read as held.
        carried = functools.partial(add_carried_parts, layout=layout)
        drive = drive_arm(scene, arm, layout.arm_ready, attach, mount, carried=carried)
        for it in items:  # lie each item down at its real size, now that sizes are known
            ext = np.asarray(it.extents)
            q = resting_quat(rng, ext)
            p = scene.p_W(it.id)
            scene.set_item_pose(it.id, (p[0], p[1], resting_height(ext, q) + 0.005), q)
        station = cls(layout, scene, arm, drive, rng, style, obstacles)
        station.run(0.5)
        return station

    def set_base_velocity(self, v_xy_yaw) -> None:
        """Commanded base velocity (ẋ, ẏ in W, yaw rate), what the admittance layer outputs."""
        for j, v in zip(BASE_JOINTS, v_xy_yaw):
            self.scene.data.actuator(j).ctrl[0] = v

    def base_pose(self) -> np.ndarray:
        """(x, y, yaw) of the base in W, from its joint sensors (the wheels' odometry)."""
        d = self.scene.data
        return np.array([d.joint(j).qpos[0] for j in BASE_JOINTS])

    def X_WB(self) -> np.ndarray:
        """The base frame B in W: the arm's IK and the bins on its back are given in B."""
        x, y, yaw = self.base_pose()
        X = np.eye(4)
        c, s = np.cos(yaw), np.sin(yaw)
        X[:2, :2] = [[c, -s], [s, c]]
        X[:2, 3] = x, y
        return X

    def step(self) -> None:
        self.drive.step(self.scene.data)
        mujoco.mj_step(self.scene.model, self.scene.data)
        for watch in self.watchers:
            watch()

    def run(self, seconds: float) -> None:
        run_for(self, seconds)


def _add_walls(spec: mujoco.MjSpec, room: float) -> None:
    h, t = 0.3, 0.05
    for i, (x, y, sx, sy) in enumerate(
        (
            (room / 2, 0, t, room),
            (-room / 2, 0, t, room),
            (0, room / 2, room, t),
            (0, -room / 2, room, t),
        )
    ):
        add_box(spec.worldbody, f"wall{i}", (sx, sy, h), (x, y, h / 2), (0.8, 0.78, 0.72, 1))


def _add_mobile_base(
    spec: mujoco.MjSpec, layout: FloorLayout
) -> tuple[mujoco.MjsBody, list[BinSite]]:
    lx, ly = layout.base_footprint
    hz = layout.base_height
    base = spec.worldbody.add_body(name="base", pos=[0, 0, 0])
    base.add_joint(name="base/x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    base.add_joint(name="base/y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0])
    base.add_joint(name="base/yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    add_chassis(base, layout, rgba=(0.85, 0.85, 0.85, 1), mass=100.0)
    r = 0.12
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        base.add_geom(
            name=f"base/wheel{i}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[r, 0.05, 0],
            pos=[sx * (lx / 2 - r), sy * (ly / 2 + 0.05), r],
            quat=[np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0],
            rgba=[0.1, 0.1, 0.1, 1],
            contype=0,
            conaffinity=0,
            mass=0.0,
        )
    add_box(
        base,
        "base/mast",
        (0.04, 0.04, 0.75),
        (lx / 2 - 0.05, 0.0, hz + 0.375),
        (0.2, 0.2, 0.2, 1),
        contype=0,
        conaffinity=0,
        mass=0.0,
    )
    v_max = (layout.base_speed, layout.base_speed, layout.base_turn_rate)
    for j, kv, v in zip(BASE_JOINTS, (1.0e4, 1.0e4, 2.0e3), v_max):
        add_velocity_actuator(spec, j, j, kv=kv, v_max=v)
    return base, add_bins(base, layout)


def add_bins(parent: mujoco.MjsBody, layout: FloorLayout) -> list[BinSite]:
    """Three bins side by side on the rear half of the top plate, as on GarbageNet's robot, in
    the base frame: on the base, and in the arm-only model the arm's plans are checked in."""
    lx, ly = layout.base_footprint
    bx, by = lx / 2 - 0.06, ly / 3
    return [
        add_bin(parent, f"bin_{k.value}", k, (-lx / 4 - 0.02, (1 - i) * by, layout.base_height),
                (bx, by - 0.01, 0.22))  # fmt: skip
        for i, k in enumerate((Bin.PAPER, Bin.METAL, Bin.PLASTIC))
    ]


# The chassis as the arm's plans are checked against it: its top this far under the plate the
# arm stands on, which the arm's first link sits on and would otherwise touch in every pose.
CHASSIS_CHECK_SUNK_M = 0.01


def add_chassis(parent: mujoco.MjsBody, layout: FloorLayout, sunk_m: float = 0.0, **geom):
    """The chassis box from BASE_CLEARANCE_M up to the plate the arm stands on (its top `sunk_m`
    under it), in the base frame."""
    lx, ly = layout.base_footprint
    h = layout.base_height - BASE_CLEARANCE_M - sunk_m
    return add_box(parent, "base/chassis", (lx, ly, h), (0, 0, BASE_CLEARANCE_M + h / 2), **geom)


def add_carried_parts(parent: mujoco.MjsBody, layout: FloorLayout) -> list[BinSite]:
    """What the arm must not touch on its own base, in the base frame: the bins and the chassis.
    A bottle carried from the floor to the bins swung through the chassis's front, was knocked
    out of the hand, and the arm whipped past its joint speeds (seeds 9309, 9311)."""
    add_chassis(parent, layout, CHASSIS_CHECK_SUNK_M)
    return add_bins(parent, layout)


def _gap_to_box(p: np.ndarray, box) -> float:
    """How far the point p (x, y) lies outside the obstacle box's footprint (0 inside)."""
    x, y, sx, sy, _ = box
    return float(np.hypot(max(abs(p[0] - x) - sx / 2, 0.0), max(abs(p[1] - y) - sy / 2, 0.0)))


def _random_obstacles(rng: np.random.Generator, layout: FloorLayout) -> list:
    """`layout.random_obstacles` boxes (crates, a table-like block) outside the robot's clear
    zone, each PASSAGE_M from the walls and from the others, so the base can pass round."""
    out = list(layout.obstacles)
    half = layout.room_size / 2
    for _ in range(200 * layout.random_obstacles):
        if len(out) == len(layout.obstacles) + layout.random_obstacles:
            break
        sx, sy = rng.uniform(0.3, 0.9, 2)
        h = rng.uniform(0.35, 0.75)
        lim = half - PASSAGE_M - np.array([sx, sy]) / 2
        p = rng.uniform(-lim, lim)
        box = (float(p[0]), float(p[1]), float(sx), float(sy), float(h))
        if _gap_to_box(np.zeros(2), box) < layout.clear_radius or any(
            _box_gap(box, o) < PASSAGE_M for o in out
        ):
            continue
        out.append(box)
    return [tuple(round(v, 3) for v in b) for b in out[len(layout.obstacles):]]


def _box_gap(a, b) -> float:
    dx = max(abs(a[0] - b[0]) - (a[2] + b[2]) / 2, 0.0)
    dy = max(abs(a[1] - b[1]) - (a[3] + b[3]) / 2, 0.0)
    return float(np.hypot(dx, dy))


def _scatter(rng: np.random.Generator, layout: FloorLayout, obstacles=()) -> list:
    """Random spots on the floor, outside the robot's clear zone, apart from each other and
    clear of the obstacles."""
    half = layout.room_size / 2 - 0.4
    spots: list[np.ndarray] = []
    for _ in range(200 * layout.items):
        if len(spots) == layout.items:
            break
        p = rng.uniform(-half, half, 2)
        if (
            np.linalg.norm(p) < layout.clear_radius
            or any(np.linalg.norm(p - s) < 0.3 for s in spots)
            or any(_gap_to_box(p, b) < ITEM_OBSTACLE_GAP_M for b in obstacles)
        ):
            continue
        spots.append(p)
    else:
        raise ConfigError("items", f"{layout.items} items do not fit 0.3 m apart in this room")
    return [(np.array([p[0], p[1], 0.3]), np.array([1.0, 0, 0, 0])) for p in spots]
