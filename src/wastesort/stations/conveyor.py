"""The conveyor paper's station: a UR5e with a Robotiq 2F-85 on a stand beside a conveyor belt.

The belt carries items by friction; a feeder drops items at the upstream end at `feed_rate`,
from a pool parked out of view, and items that run off the downstream end fall into a catch bin
and go back to the pool. Bins stand on the far side of the arm, 0.8–1.3 m from its base.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from wastesort.motion.limits import UR5E as UR5E_LIMITS
from wastesort.world.layouts import ConveyorLayout
from wastesort.world.parts import Belt, BinSite, add_belt, add_bin, add_box
from wastesort.world.robots import ArmUnit, attach_ur5e_robotiq
from wastesort.world.scene import Scene, compile_scene, new_world_spec
from wastesort.world.spawn import add_items, resting_height, resting_quat
from wastesort.world.taxonomy import Bin
from wastesort.world.textures import add_texture_material, belt_image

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

STAND_M = 0.22  # square top of the arm's stand


@dataclass
class ConveyorStation:
    layout: ConveyorLayout
    scene: Scene
    belt: Belt
    arm: ArmUnit
    drive: ArmDrive
    rng: np.random.Generator
    catch_bin: BinSite  # under the downstream end: where items the arm lets pass land
    parked: list[int] = field(default_factory=list)  # item ids waiting in the pool, next first
    fed: list[tuple[float, int]] = field(default_factory=list)  # (time, item) of every drop
    passed: list[tuple[float, int]] = field(default_factory=list)  # (time, item) caught at the end
    watchers: list[Callable[[], None]] = field(default_factory=list)  # called after every step
    _feed_clock: float = 0.0

    def __post_init__(self):
        m = self.scene.model
        self._belt_act = m.actuator(self.belt.actuator).id
        self._belt_qadr = m.joint(self.belt.joint).qposadr[0]

    @classmethod
    def build(cls, layout: ConveyorLayout, seed: int) -> ConveyorStation:
        rng = np.random.default_rng(seed)
        spec = new_world_spec("conveyor")
        add_room(spec, layout.room_size, layout.randomize, rng)
        look = rng if layout.randomize else np.random.default_rng(0)

        y_belt = layout.belt_near_y + layout.belt_width / 2
        add_texture_material(spec, "belt", belt_image(look), (4.0, 1.0))
        belt = add_belt(
            spec, layout.belt_length, layout.belt_width, layout.belt_top_z, y_belt, "belt"
        )

        add_box(
            spec.worldbody,
            "stand",
            (STAND_M, STAND_M, layout.belt_top_z),
            (0, 0, layout.belt_top_z / 2),
            (0.3, 0.3, 0.32, 1),
        )
        mount = spec.worldbody.add_frame(pos=[0, 0, layout.belt_top_z])
        attach = functools.partial(attach_ur5e_robotiq, tau_max=UR5E_LIMITS.tau_max)
        arm = attach(spec, mount)

        bins = [add_floor_bin(spec, f"bin_{b.bin}", b) for b in layout.bins]
        # Catch bin under the downstream end: what the arm lets pass lands here.
        x_end = layout.belt_length / 2
        # Long enough that items leaving the belt at its top speed land inside, not beyond.
        catch = add_bin(
            spec.worldbody,
            "bin_passed",
            Bin.RESIDUAL,
            (x_end + 0.5, y_belt, 0.0),
            (0.9, layout.belt_width + 0.2, 0.4),
        )
        bins.append(catch)

        cams = layout.camera
        cameras = [
            add_station_camera(
                spec.worldbody,
                "overhead",
                (0.0, y_belt, layout.belt_top_z + 1.0),
                (0.0, y_belt, layout.belt_top_z),
                cams,
                rng,
            ),
            add_station_camera(
                spec.worldbody,
                "side",
                (0.4, y_belt + 1.6, layout.belt_top_z + 0.9),
                (0.0, -0.2, 0.6),
                cams,
                rng,
            ),
            add_station_camera(
                spec.worldbody, "overview", (2.2, -2.0, 2.3), (0.0, 0.0, 0.5), cams, None
            ),
        ]

        parking = [parking_pose(i, layout.room_size) for i in range(layout.items)]
        items, _ = add_items(spec, rng, layout.kinds, parking)
        for it in items:
            spec.body(it.body).gravcomp = 1.0  # parked items float: no contacts, no cost
        scene = compile_scene(spec, items, bins, cameras)
        drive = drive_arm(scene, arm, layout.arm_ready, attach, (0, 0, layout.belt_top_z))
        station = cls(layout, scene, belt, arm, drive, rng, catch, parked=list(range(layout.items)))
        # Start with items spread over the upstream half of the belt, then let them settle.
        xs = np.linspace(-x_end + 0.25, -0.2, layout.items_on_belt) if layout.items_on_belt else []
        for x in xs:
            station._drop_on_belt(station.parked.pop(0), float(x))
        station.run(0.5)
        return station

    @property
    def work_surface_z(self) -> float:
        """The height items are picked from: the belt's top."""
        return self.belt.top_z

    @property
    def upstream_x(self) -> float:
        return -self.layout.belt_length / 2 + 0.2

    def _drop_on_belt(self, item: int, x: float) -> None:
        ext = np.asarray(self.scene.items[item].extents)
        q = resting_quat(self.rng, ext)
        margin = 0.5 * max(ext[:2]) + 0.03
        half = max(self.layout.belt_width / 2 - margin, 0.0)
        y = self.belt.y_center + self.rng.uniform(-half, half)
        z = self.belt.top_z + resting_height(ext, q) + 0.01
        self.scene.set_item_pose(item, (x, y, z), q)
        self.scene.model.body_gravcomp[self.scene.item_body[item]] = 0.0
        self.fed.append((float(self.scene.data.time), item))

    def park(self, item: int) -> None:
        park(self.scene, self.parked, item, self.layout.room_size)

    def step(self) -> None:
        """One physics step with the belt driven, wrapped, fed and drained."""
        m, d = self.scene.model, self.scene.data
        d.ctrl[self._belt_act] = self.layout.belt_speed
        self.drive.step(d)
        mujoco.mj_step(m, d)
        if d.qpos[self._belt_qadr] >= self.belt.period:
            d.qpos[self._belt_qadr] -= self.belt.period
        self._feed_clock += m.opt.timestep
        if self.layout.feed_rate > 0 and self._feed_clock >= 1.0 / self.layout.feed_rate:
            self._feed_clock -= 1.0 / self.layout.feed_rate
            if self.parked:
                self._drop_on_belt(self.parked.pop(0), self.upstream_x)
        if d.time % 1.0 < m.opt.timestep:  # once a second is often enough to drain the catch bin
            for it in self.scene.items:
                p_W = self.scene.p_W(it.id)
                if it.id not in self.parked and self.catch_bin.contains(m, d, p_W):
                    self.park(it.id)
                    self.passed.append((float(d.time), it.id))
        for watch in self.watchers:
            watch()

    def run(self, seconds: float) -> None:
        run_for(self, seconds)
