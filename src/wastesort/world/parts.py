"""Static and simple moving parts that stations are built from: floors, stands, bins, belts,
cameras and lights, each added to a `mujoco.MjSpec` by one function.

Poses are given in the parent body's frame; for parts on the world body that is W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from wastesort.world.taxonomy import BIN_RGBA, Bin

BOX = mujoco.mjtGeom.mjGEOM_BOX
WALL_M = 0.012
# Rolling resistance, as MuJoCo's rolling friction (m: the resisting torque over the normal force;
# only contacts of condim 6 have it). Without it a can rolled at 0.3 m/s took 3.8 s and 0.39 m
# to stop on its hull's facets alone, and half the grasp bench's heaps still had an item rolling
# after 4 s. The belt's rubber: a rolling-resistance coefficient of about 0.015 for a can of
# 33 mm radius; a hard floor about 0.006.
BELT_ROLLING_M = 0.0005
FLOOR_ROLLING_M = 0.0002


def add_box(
    parent: mujoco.MjsBody,
    name: str,
    size: tuple[float, float, float],
    pos: tuple[float, float, float],
    rgba=(0.6, 0.6, 0.6, 1.0),
    **geom,
) -> mujoco.MjsGeom:
    """A box geom given by its full extents (MuJoCo wants half-sizes)."""
    return parent.add_geom(
        name=name, type=BOX, size=[s / 2 for s in size], pos=list(pos), rgba=list(rgba), **geom
    )


def add_floor(spec: mujoco.MjSpec, size: float, material: str | None = None) -> None:
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[size / 2, size / 2, 0.05],
        material=material or "",
        rgba=[0.7, 0.7, 0.7, 1] if material is None else [1, 1, 1, 1],
        friction=[0.8, 0.005, FLOOR_ROLLING_M],
        condim=6,
    )


@dataclass(frozen=True)
class BinSite:
    """An open bin: its body frame B sits at the centre of the bin's floor, z up.

    `size` is the outer extents; something is in the bin when it lies inside the walls and below
    the rim in B.
    """

    name: str
    bin: Bin
    body: str
    size: tuple[float, float, float]

    def contains(self, model: mujoco.MjModel, data: mujoco.MjData, p_W: np.ndarray) -> bool:
        b = model.body(self.body).id
        p_B = data.xmat[b].reshape(3, 3).T @ (np.asarray(p_W) - data.xpos[b])
        hx, hy = self.size[0] / 2 - WALL_M, self.size[1] / 2 - WALL_M
        return bool(abs(p_B[0]) <= hx and abs(p_B[1]) <= hy and -0.01 <= p_B[2] <= self.size[2])


def add_bin(
    parent: mujoco.MjsBody,
    name: str,
    kind: Bin,
    pos: tuple[float, float, float],
    size: tuple[float, float, float],
    yaw: float = 0.0,
) -> BinSite:
    """Five thin boxes: a floor and four walls, coloured by the bin's material."""
    body = parent.add_body(name=name, pos=list(pos), quat=_yaw_quat(yaw))
    sx, sy, sz = size
    rgba = BIN_RGBA[kind]
    add_box(body, f"{name}/floor", (sx, sy, WALL_M), (0, 0, WALL_M / 2), rgba)
    for i, (dx, dy) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
        ext = (WALL_M, sy, sz) if dx else (sx, WALL_M, sz)
        p = (dx * (sx - WALL_M) / 2, dy * (sy - WALL_M) / 2, sz / 2)
        add_box(body, f"{name}/wall{i}", ext, p, rgba)
    return BinSite(name, kind, name, tuple(size))


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def look_at_xyaxes(p_eye: np.ndarray, p_target: np.ndarray, up=(0.0, 0.0, 1.0)) -> list[float]:
    """MuJoCo camera axes (x right, y up, looking along −z) for an eye at p_eye facing p_target."""
    z = np.asarray(p_eye, float) - np.asarray(p_target, float)
    z /= np.linalg.norm(z)
    up = np.asarray(up, float)
    if abs(z @ up) > 0.999:  # looking straight down: any horizontal x will do, pick +x world
        up = np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return [*x, *y]


def add_camera(
    parent: mujoco.MjsBody, name: str, p_eye, p_target, fovy_deg: float, up=(0.0, 0.0, 1.0)
) -> mujoco.MjsCamera:
    return parent.add_camera(
        name=name, pos=list(p_eye), xyaxes=look_at_xyaxes(p_eye, p_target, up), fovy=fovy_deg
    )


def add_lights(spec: mujoco.MjSpec, rng: np.random.Generator | None) -> None:
    """A key light and a fill light; with `rng`, their direction, strength and tint vary."""
    key_dir = np.array([0.3, 0.2, -1.0])
    key, fill, tint = 0.7, 0.3, np.ones(3)
    if rng is not None:
        key_dir = np.array([*rng.uniform(-0.6, 0.6, 2), -1.0])
        key, fill = rng.uniform(0.45, 0.9), rng.uniform(0.15, 0.4)
        tint = 1.0 - rng.uniform(0.0, 0.15, 3)
    key_dir /= np.linalg.norm(key_dir)
    spec.worldbody.add_light(
        name="key",
        pos=list(-3.0 * key_dir + [0, 0, 0.5]),
        dir=list(key_dir),
        diffuse=list(key * tint),
        specular=[0.2] * 3,
        castshadow=True,
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )
    spec.worldbody.add_light(
        name="fill",
        pos=[0, 0, 4.0],
        dir=[0, 0, -1],
        diffuse=list(fill * tint),
        specular=[0.0] * 3,
        castshadow=False,
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.2, 0.2, 0.2]


@dataclass(frozen=True)
class Belt:
    """A belt body on a slide joint along W's x axis, driven by a velocity actuator.

    The belt box is longer than the visible belt by one `period`: whenever it has slid one period
    downstream it is moved back by exactly that, which items on top cannot feel (the surface is the
    same plane) and cameras cannot see (its texture repeats with that period).
    """

    body: str
    joint: str
    actuator: str
    length: float
    width: float
    top_z: float
    y_center: float
    period: float


def add_belt(
    spec: mujoco.MjSpec,
    length: float,
    width: float,
    top_z: float,
    y_center: float,
    material: str,
    period: float = 0.5,
) -> Belt:
    """The belt's `material` must repeat every `period` metres along x (texrepeat 2 / period: MuJoCo
    tiles a uniform box texture over two metres per repeat; tests check the wrap is invisible)."""
    thick = 0.04
    frame_rgba = (0.35, 0.37, 0.4, 1)
    w = spec.worldbody
    # Support frame under the belt and low side guards: static, collide with items falling off.
    add_box(
        w,
        "belt_frame",
        (length, width + 0.06, top_z - thick),
        (0, y_center, (top_z - thick) / 2),
        frame_rgba,
    )
    # Guards stand clear of the belt by a few mm and are slippery, as real ones (UHMW strips)
    # are: an item pressed into a corner of guard and belt wedged there and stalled the belt.
    gap = 0.005
    for side in (-1, 1):
        add_box(
            w,
            f"belt_rail{side:+d}",
            (length, 0.03, 0.05 - gap),  # from `gap` above the belt to 5 cm
            (0, y_center + side * (width / 2 + 0.015), top_z + gap + (0.05 - gap) / 2),
            frame_rgba,
            friction=[0.1, 0.005, 0.0001],
        )
    body = w.add_body(name="belt", pos=[0, y_center, top_z - thick / 2])
    body.add_joint(name="belt/slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], damping=0.0)
    # Offset upstream by half a period so that the box covers the visible belt at every slide
    # position in [0, period): centred, its upstream end would leave the last quarter-period bare
    # before each wrap, items dropped there would fall in front of it, and the wrap would move the
    # box into them, wedging them against the frame with forces that stall the belt.
    add_box(
        body,
        "belt/surface",
        (length + period, width, thick),
        (-period / 2, 0, 0),
        (1, 1, 1, 1),
        material=material,
        mass=8.0,
        friction=[0.9, 0.005, BELT_ROLLING_M],
        condim=6,
    )
    # The belt slides on its frame without contact: touching it would cost 8 box contacts a
    # step and drag the belt by friction.
    spec.add_exclude(bodyname1="world", bodyname2="belt")
    add_velocity_actuator(spec, "belt/drive", "belt/slide", kv=2000.0, v_max=2.0)
    return Belt("belt", "belt/slide", "belt/drive", length, width, top_z, y_center, period)


def add_velocity_actuator(
    spec: mujoco.MjSpec, name: str, joint: str, kv: float, v_max: float
) -> None:
    """A joint velocity servo, force = kv (ctrl − q̇), with |ctrl| ≤ v_max."""
    spec.add_actuator(
        name=name,
        target=joint,
        trntype=mujoco.mjtTrn.mjTRN_JOINT,
        gaintype=mujoco.mjtGain.mjGAIN_FIXED,
        gainprm=[kv] + [0] * 9,
        biastype=mujoco.mjtBias.mjBIAS_AFFINE,
        biasprm=[0, 0, -kv] + [0] * 7,
        ctrlrange=[-v_max, v_max],
        ctrllimited=True,
    )
