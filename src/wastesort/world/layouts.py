"""Where things are in each station: scenario data, kept apart from the code that builds scenes.

World frame W: z up, origin on the floor below the arm's base. All lengths in metres, angles in
degrees (only here, at the user-facing boundary), speeds in m/s. Each layout has `validate()`,
which raises `ConfigError` naming the first bad field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wastesort.errors import ConfigError
from wastesort.world.taxonomy import KINDS, PROPS, Bin, bin_of, material_of, parse_bin


@dataclass
class CameraSettings:
    width: int = 640
    height: int = 480
    fovy_deg: float = 58.0  # RealSense D435 depth stream's vertical field of view
    jitter_m: float = 0.01  # domain randomisation of each camera's mounting position
    jitter_deg: float = 1.0  # ... and of its orientation

    def validate(self, prefix: str = "camera") -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not 16 <= v <= 4096:
                raise ConfigError(f"{prefix}.{name}", f"must be in [16, 4096] pixels, got {v}")
        if not 10.0 <= self.fovy_deg <= 150.0:
            raise ConfigError(f"{prefix}.fovy_deg", f"must be in [10, 150], got {self.fovy_deg}")
        _non_negative(f"{prefix}.jitter_m", self.jitter_m)
        _non_negative(f"{prefix}.jitter_deg", self.jitter_deg)


@dataclass
class BinPlacement:
    """An open bin standing on the floor; (x, y) is its centre, size its outer extents."""

    bin: str
    x: float
    y: float
    size: tuple[float, float, float] = (0.4, 0.5, 0.35)
    yaw_deg: float | None = None  # None: turned to face the arm's base

    def yaw(self, p_face_W=(0.0, 0.0)) -> float:
        """Its yaw in W (rad): `yaw_deg`, or if that is None turned to face p_face_W (the arm)."""
        if self.yaw_deg is not None:
            return math.radians(self.yaw_deg)
        return math.atan2(self.y - p_face_W[1], self.x - p_face_W[0])

    def validate(self, prefix: str) -> None:
        parse_bin(self.bin, f"{prefix}.bin")
        if len(self.size) != 3 or min(self.size) <= 0.05:
            raise ConfigError(f"{prefix}.size", f"must be three extents > 0.05 m, got {self.size}")


def _non_negative(name: str, v: float) -> None:
    if not (v >= 0 and math.isfinite(v)):
        raise ConfigError(name, f"must be a finite number >= 0, got {v}")


def _positive(name: str, v: float) -> None:
    if not (v > 0 and math.isfinite(v)):
        raise ConfigError(name, f"must be a finite number > 0, got {v}")


def _check_joints(name: str, q: tuple[float, ...], n: int) -> None:
    if len(q) != n or not all(math.isfinite(v) for v in q):
        raise ConfigError(name, f"must be {n} finite joint angles in radians, got {q}")


def _check_kinds(name: str, kinds: tuple[str, ...]) -> None:
    """Waste kinds, or props (which the grasp bench stands on a station alone)."""
    if not kinds:
        raise ConfigError(name, "must list at least one item kind")
    for k in kinds:
        if k not in KINDS and k not in PROPS:
            known = f"{', '.join(KINDS)}; props: {', '.join(PROPS)}"
            raise ConfigError(name, f"unknown item kind {k!r}; known: {known}")
        material_of(k)


def _check_bins_in_room(name: str, bins: list[BinPlacement], half_room: float) -> None:
    for i, b in enumerate(bins):
        b.validate(f"{name}[{i}]")
        reach = max(b.size[:2]) / 2
        if abs(b.x) + reach > half_room or abs(b.y) + reach > half_room:
            raise ConfigError(
                f"{name}[{i}]", f"bin at ({b.x}, {b.y}) lies outside the {2 * half_room} m room"
            )


def _conveyor_bins() -> list[BinPlacement]:
    # On the far side of the arm from the belt, 0.85 m out, in the near part of the paper's
    # 0.8–1.3 m landing band: farther bins need release speeds that no move_L inside the 0.7 m
    # boundary reaches within the UR5e's joint speed limits (docs/design/toss.md).
    # 40° apart so neighbouring bins leave a gap.
    r = 0.85
    return [
        BinPlacement(name, r * math.cos(math.radians(a)), r * math.sin(math.radians(a)))
        for name, a in (("paper", -130.0), ("metal", -90.0), ("plastic", -50.0))
    ]


@dataclass
class ConveyorLayout:
    """The conveyor paper's station: a UR5e + Robotiq 2F-85 beside a belt carrying items past it."""

    belt_speed: float = 0.2  # m/s, the paper's knob setting
    belt_width: float = 0.5
    belt_length: float = 3.0
    belt_top_z: float = 0.75
    belt_near_y: float = 0.2  # near edge: the paper's start points keep 0.2 m from the base
    feed_rate: float = 0.5  # items per second dropped at the upstream end
    items: int = 24  # size of the item pool (items are recycled once they leave play)
    items_on_belt: int = 6  # already on the belt when the episode starts
    kinds: tuple[str, ...] = KINDS
    bins: list[BinPlacement] = field(default_factory=_conveyor_bins)
    room_size: float = 6.0
    # Gripper above the middle of the belt, pointing down: where the arm waits for items.
    arm_ready: tuple[float, ...] = (-1.5708, -1.9, 1.9, -1.5708, -1.5708, 0.0)
    camera: CameraSettings = field(default_factory=CameraSettings)
    randomize: bool = True

    def validate(self) -> None:
        _check_joints("arm_ready", self.arm_ready, 6)
        _non_negative("belt_speed", self.belt_speed)
        if self.belt_speed > 2.0:
            raise ConfigError("belt_speed", f"must be <= 2 m/s, got {self.belt_speed}")
        _positive("belt_width", self.belt_width)
        _positive("belt_length", self.belt_length)
        _positive("belt_top_z", self.belt_top_z)
        _non_negative("belt_near_y", self.belt_near_y)
        _non_negative("feed_rate", self.feed_rate)
        if self.items < 1:
            raise ConfigError("items", f"must be >= 1, got {self.items}")
        if not 0 <= self.items_on_belt <= self.items:
            raise ConfigError("items_on_belt", f"must be in [0, items={self.items}]")
        _check_kinds("kinds", self.kinds)
        if not self.bins:
            raise ConfigError("bins", "must list at least one bin")
        _positive("room_size", self.room_size)
        if self.belt_length > self.room_size - 0.5:
            raise ConfigError("belt_length", f"must fit the {self.room_size} m room")
        _check_bins_in_room("bins", self.bins, self.room_size / 2)
        self.camera.validate()


def _pedestal_throw_bins() -> list[BinPlacement]:
    # 1.3 m from the arm's base, forward and to either side, beyond the pedestals and the
    # collection bin: within what the iiwa 14 throws at its datasheet joint speeds. DrakeSort's
    # Table I goes to 2 m; `bench throw-grid` measures how far our throws get there.
    return [
        BinPlacement("paper", 0.72, 0.92, size=(0.5, 0.5, 0.3)),
        BinPlacement("metal", 1.1, 0.0, size=(0.5, 0.5, 0.3)),
        BinPlacement("plastic", 0.72, -0.92, size=(0.5, 0.5, 0.3)),
    ]


@dataclass
class PedestalsLayout:
    """DrakeSort's station: an iiwa 14 before three pedestals, a near bin and far throw bins."""

    robot_x: float = -0.2  # keeps the pedestal row clear of the arm's base link
    pedestal_size: tuple[float, float, float] = (0.25, 0.25, 0.30)
    pedestal_x: float = 0.25
    pedestal_y: tuple[float, ...] = (-0.35, 0.0, 0.35)
    kinds: tuple[str, ...] = KINDS
    collection_bin: BinPlacement = field(
        default_factory=lambda: BinPlacement("residual", 0.6, 0.3, size=(0.3, 0.3, 0.2))
    )
    throw_bins: list[BinPlacement] = field(default_factory=_pedestal_throw_bins)
    max_throw_m: float = 2.0
    room_size: float = 6.0
    pool: int = 0  # items kept out of view to set on emptied pedestals (the run's stream)
    arm_ready: tuple[float, ...] = (
        0.0,
        -0.5,
        0.0,
        -2.0,
        0.0,
        0.9,
        0.0,
    )  # leaning back, clear of the items in the three sensing views
    camera: CameraSettings = field(default_factory=CameraSettings)
    randomize: bool = True

    def validate(self) -> None:
        _check_joints("arm_ready", self.arm_ready, 7)
        if len(self.pedestal_size) != 3 or min(self.pedestal_size) <= 0:
            raise ConfigError(
                "pedestal_size", f"must be three extents > 0, got {self.pedestal_size}"
            )
        if not self.pedestal_y:
            raise ConfigError("pedestal_y", "must list at least one pedestal")
        _check_kinds("kinds", self.kinds)
        _positive("room_size", self.room_size)
        _positive("max_throw_m", self.max_throw_m)
        if self.pool < 0:
            raise ConfigError("pool", f"must be >= 0, got {self.pool}")
        _check_bins_in_room("collection_bin", [self.collection_bin], self.room_size / 2)
        _check_bins_in_room("throw_bins", self.throw_bins, self.room_size / 2)
        for i, b in enumerate(self.throw_bins):
            d = math.hypot(b.x - self.robot_x, b.y)
            if d > self.max_throw_m:
                raise ConfigError(
                    f"throw_bins[{i}]",
                    f"is {d:.2f} m from the arm, beyond max_throw_m={self.max_throw_m}",
                )
        self.camera.validate()


# GarbageNet sorts three materials into the three bins on its back: its room holds those.
GARBAGENET_KINDS = tuple(k for k in KINDS if bin_of(k) in (Bin.PAPER, Bin.METAL, Bin.PLASTIC))


@dataclass
class FloorLayout:
    """GarbageNet's station: a Panda on a planar base, bins on its back, garbage on the floor."""

    room_size: float = 8.0
    floor_texture: str = "random"  # tiles | pavement | grass | random
    items: int = 10
    kinds: tuple[str, ...] = GARBAGENET_KINDS
    base_footprint: tuple[float, float] = (0.72, 0.61)  # Summit-XL-sized
    base_height: float = 0.40
    clear_radius: float = 1.0  # no garbage spawns this close to the robot's start
    # Arm folded up and back, out of the head camera's view while the base explores.
    arm_ready: tuple[float, ...] = (-1.5708, -1.0, 0.0, -2.9, 0.0, 2.4, 0.785)
    camera: CameraSettings = field(default_factory=CameraSettings)
    randomize: bool = True
    # Static boxes on the floor, each (x, y, size x, size y, height), and this many more at
    # seeded places; no item spawns on or under one.
    obstacles: tuple[tuple[float, float, float, float, float], ...] = ()
    random_obstacles: int = 0
    base_speed: float = 1.0  # m/s, a SUMMIT-XL's indoor range
    base_turn_rate: float = 1.0  # rad/s

    def validate(self) -> None:
        _check_joints("arm_ready", self.arm_ready, 7)
        if self.room_size < 6.0:
            raise ConfigError(
                "room_size", f"must be >= 6 m (GarbageNet's room), got {self.room_size}"
            )
        if self.floor_texture not in ("tiles", "pavement", "grass", "random"):
            raise ConfigError(
                "floor_texture",
                f"must be tiles, pavement, grass or random, got {self.floor_texture!r}",
            )
        if self.items < 1:
            raise ConfigError("items", f"must be >= 1, got {self.items}")
        _check_kinds("kinds", self.kinds)
        if len(self.base_footprint) != 2 or min(self.base_footprint) <= 0.2:
            raise ConfigError(
                "base_footprint", f"must be two extents > 0.2 m, got {self.base_footprint}"
            )
        _positive("base_height", self.base_height)
        _non_negative("clear_radius", self.clear_radius)
        if self.clear_radius > self.room_size / 2 - 0.5:
            raise ConfigError("clear_radius", "leaves no floor for garbage in this room")
        self.camera.validate()
        _positive("base_speed", self.base_speed)
        _positive("base_turn_rate", self.base_turn_rate)
        if not 0 <= self.random_obstacles <= 8:
            raise ConfigError("random_obstacles", f"must be in [0, 8], got {self.random_obstacles}")
        r_base = math.hypot(*self.base_footprint) / 2
        for i, box in enumerate(self.obstacles):
            name = f"obstacles[{i}]"
            if len(box) != 5 or min(box[2:]) <= 0:
                raise ConfigError(name, f"must be (x, y, size x, size y, height > 0), got {box}")
            x, y, sx, sy, _ = box
            if abs(x) + sx / 2 > self.room_size / 2 or abs(y) + sy / 2 > self.room_size / 2:
                raise ConfigError(name, f"lies outside the {self.room_size} m room")
            # The nearest point of the box to the robot's start, the base's centre.
            gap = math.hypot(max(abs(x) - sx / 2, 0.0), max(abs(y) - sy / 2, 0.0))
            if gap < r_base + 0.05:
                raise ConfigError(name, f"overlaps the robot's start ({gap:.2f} m from its centre)")


LAYOUTS: dict[str, type] = {
    "conveyor": ConveyorLayout,
    "pedestals": PedestalsLayout,
    "floor": FloorLayout,
}
