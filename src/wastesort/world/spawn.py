"""Put a seeded mix of generated garbage items (or props) into a spec; record what each one is."""

from __future__ import annotations

import mujoco
import numpy as np

from wastesort.world.items import ItemGeometry, add_item_body, generate_item
from wastesort.world.props import generate_prop
from wastesort.world.scene import Item
from wastesort.world.taxonomy import PROPS, bin_of, material_of


def add_items(
    spec: mujoco.MjSpec,
    rng: np.random.Generator,
    kinds: tuple[str, ...],
    poses: list[tuple[np.ndarray, np.ndarray]],
    first: int = 0,
) -> tuple[list[Item], list[ItemGeometry]]:
    """One item of a random kind (a waste kind or a prop) at each (p_W, quat_W) in `poses`;
    item i is body `item{i}`, numbered from `first`."""
    items, shapes = [], []
    for i, (p_W, quat_W) in enumerate(poses, start=first):
        kind = kinds[rng.integers(len(kinds))]
        shape = generate_prop(kind, rng) if kind in PROPS else generate_item(kind, rng)
        body = f"item{i}"
        add_item_body(spec, shape, body, p_W, quat_W)
        items.append(
            Item(i, kind, material_of(kind), bin_of(kind), body, shape.mass, tuple(shape.extents))
        )
        shapes.append(shape)
    return items, shapes


def resting_quat(rng: np.random.Generator, extents: np.ndarray) -> np.ndarray:
    """A random yaw, lying on one of the item's faces: tall items mostly fall over."""
    yaw = rng.uniform(-np.pi, np.pi)
    q_yaw = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    if extents[2] > 1.3 * max(extents[0], extents[1]) and rng.random() < 0.7:
        # lay it on its side: 90° about body x, then the yaw
        q_side = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0])
        out = np.empty(4)
        mujoco.mju_mulQuat(out, q_yaw, q_side)
        return out
    return q_yaw


def resting_height(extents: np.ndarray, quat: np.ndarray) -> float:
    """Half of the item's vertical extent in orientation `quat` (its bounding box, rotated)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, quat)
    return 0.5 * float(np.abs(R.reshape(3, 3))[2] @ np.asarray(extents))


def random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def drop_items(scene, rng: np.random.Generator, ids: list[int], p_xy: np.ndarray, z0: float):
    """Drop items at p_xy, mostly lying on a face, staggered in height so that they land on each
    other rather than inside each other: heaps, with occlusion, once the scene settles."""
    z = z0
    for it, xy in zip(ids, p_xy):
        ext = np.asarray(scene.items[it].extents)
        q = resting_quat(rng, ext) if rng.random() < 0.8 else random_quat(rng)
        h = resting_height(ext, q)
        scene.set_item_pose(it, (xy[0], xy[1], z + h + 0.01), q)
        scene.model.body_gravcomp[scene.item_body[it]] = 0.0
        z += 0.5 * h
