"""DrakeSort's station: an iiwa 14 before three pedestals with one item each, a
collection bin within reach, throw-target bins up to 2 m away, and three RGB-D cameras.

DrakeSort used a Schunk WSG 50; Menagerie has none, so the iiwa carries a Robotiq 2F-85.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from wastesort.motion.limits import IIWA14 as IIWA14_LIMITS
from wastesort.world.layouts import PedestalsLayout
from wastesort.world.parts import add_box
from wastesort.world.robots import ArmUnit, attach_iiwa_robotiq
from wastesort.world.scene import Scene, compile_scene, new_world_spec
from wastesort.world.spawn import add_items, resting_height, resting_quat

from .stage import (
    ArmDrive,
    add_floor_bin,
    add_room,
    add_station_camera,
    drive_arm,
    park,
    parking_pose,
    run_for,
)


@dataclass
class PedestalsStation:
    layout: PedestalsLayout
    scene: Scene
    arm: ArmUnit
    drive: ArmDrive
    rng: np.random.Generator
    pedestal_tops_W: np.ndarray  # (n, 3) centre of each pedestal's top face
    watchers: list[Callable[[], None]] = field(default_factory=list)  # called after every step
    parked: list[int] = field(default_factory=list)  # the pool: items out of view, in order
    fed: list[tuple[float, int]] = field(default_factory=list)  # (time, item) set on a pedestal
    pool_rng: np.random.Generator | None = None  # how refilled items lie on their pedestals

    @classmethod
    def build(cls, layout: PedestalsLayout, seed: int) -> PedestalsStation:
        rng = np.random.default_rng(seed)
        spec = new_world_spec("pedestals")
        add_room(spec, layout.room_size, layout.randomize, rng)

        mount = spec.worldbody.add_frame(pos=[layout.robot_x, 0, 0])
        attach = functools.partial(attach_iiwa_robotiq, tau_max=IIWA14_LIMITS.tau_max)
        arm = attach(spec, mount)

        sx, sy, sz = layout.pedestal_size
        tops = np.array([[layout.pedestal_x, y, sz] for y in layout.pedestal_y])
        for i, p in enumerate(tops):
            add_box(
                spec.worldbody,
                f"pedestal{i}",
                (sx, sy, sz),
                (p[0], p[1], sz / 2),
                (0.55, 0.45, 0.35, 1),
            )

        p_arm = (layout.robot_x, 0.0)
        bins = [add_floor_bin(spec, "bin_collect", layout.collection_bin, p_arm)]
        bins += [add_floor_bin(spec, f"bin_{b.bin}", b, p_arm) for b in layout.throw_bins]

        cams = layout.camera
        x0 = layout.pedestal_x
        cameras = [
            add_station_camera(
                spec.worldbody, "top", (x0, 0.0, sz + 1.1), (x0, 0.0, sz), cams, rng
            ),
            add_station_camera(
                spec.worldbody, "side", (x0 + 0.8, -0.8, sz + 0.6), (x0, 0.0, sz + 0.05), cams, rng
            ),
            add_station_camera(
                spec.worldbody, "left", (x0 + 0.8, 0.8, sz + 0.6), (x0, 0.0, sz + 0.05), cams, rng
            ),
            add_station_camera(
                spec.worldbody, "overview", (2.6, -2.2, 2.0), (0.7, 0.0, 0.3), cams, None
            ),
        ]

        # Items are created at height and placed on their pedestals once compiled. The pool
        # draws from its own stream, so the pedestals' first items are the same with or without.
        poses = [(p + [0, 0, 0.3], np.array([1.0, 0, 0, 0])) for p in tops]
        items, _ = add_items(spec, rng, layout.kinds, poses)
        n = len(items)
        parking = [parking_pose(n + i, layout.room_size) for i in range(layout.pool)]
        pool, _ = add_items(spec, np.random.default_rng([seed, 1]), layout.kinds, parking, n)
        for it in pool:
            spec.body(it.body).gravcomp = 1.0  # parked items float: no contacts, no cost
        items += pool
        scene = compile_scene(spec, items, bins, cameras)
        drive = drive_arm(scene, arm, layout.arm_ready, attach, (layout.robot_x, 0, 0))
        for it, p in zip(items, tops):
            ext = np.asarray(it.extents)
            q = resting_quat(rng, ext)
            scene.set_item_pose(it.id, p + [0, 0, resting_height(ext, q) + 0.005], q)
        station = cls(layout, scene, arm, drive, rng, tops, parked=[it.id for it in pool],
                      pool_rng=np.random.default_rng([seed, 2]))  # fmt: skip
        station.run(0.5)
        return station

    @property
    def work_surface_z(self) -> float:
        """The height items are picked from: the pedestals' tops."""
        return float(self.pedestal_tops_W[:, 2].max())

    def on_pedestal(self, p_W: np.ndarray) -> int | None:
        """The pedestal whose top `p_W` stands on (within its footprint, above its top), if any."""
        half = np.asarray(self.layout.pedestal_size[:2]) / 2
        for k, top in enumerate(self.pedestal_tops_W):
            if np.all(np.abs(p_W[:2] - top[:2]) <= half) and p_W[2] > top[2] - 0.02:
                return k
        return None

    def all_empty(self) -> bool:
        """Nothing stands on any pedestal: the stream's cue to set new items (the world's own
        view, as the operator's)."""
        sc = self.scene
        return all(self.on_pedestal(sc.p_W(it.id)) is None
                   for it in sc.items if it.id not in self.parked)  # fmt: skip

    def refill(self) -> int:
        """Set an item of the pool on each pedestal nothing stands on (the world's stream, as an
        operator would); returns how many were set."""
        sc = self.scene
        taken = {self.on_pedestal(sc.p_W(it.id)) for it in sc.items if it.id not in self.parked}
        n = 0
        for k, top in enumerate(self.pedestal_tops_W):
            if k in taken or not self.parked:
                continue
            item = self.parked.pop(0)
            ext = np.asarray(sc.items[item].extents)
            q = resting_quat(self.pool_rng, ext)
            sc.set_item_pose(item, top + [0, 0, resting_height(ext, q) + 0.005], q)
            sc.model.body_gravcomp[sc.item_body[item]] = 0.0
            self.fed.append((float(sc.data.time), item))
            n += 1
        return n

    def park(self, item: int) -> None:
        park(self.scene, self.parked, item, self.layout.room_size)

    def step(self) -> None:
        self.drive.step(self.scene.data)
        mujoco.mj_step(self.scene.model, self.scene.data)
        for watch in self.watchers:
            watch()

    def run(self, seconds: float) -> None:
        run_for(self, seconds)
