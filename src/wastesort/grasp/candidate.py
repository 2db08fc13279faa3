"""What every grasp planner takes and returns, and the checks they all make of a hand pose.

`plan(cloud, sample_points, hand, constraints) → GraspPlan`: ranked grasps, best first, or none
with the reason. A grasp is a pose X_WG of the grasp frame G (origin at the TCP between the pads,
z the approach, x the closing direction; see `hand.py`) and the width the pads close across.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from wastesort.sense.cloud import Plane

from .hand import HandGeometry


@dataclass(frozen=True)
class Grasp:
    X_WG: np.ndarray
    width: float
    score: float
    method: str
    features: np.ndarray | None = field(default=None, repr=False)  # what a learned scorer saw

    @property
    def position(self) -> np.ndarray:
        return self.X_WG[:3, 3]

    @property
    def approach(self) -> np.ndarray:
        return self.X_WG[:3, 2]

    @property
    def closing(self) -> np.ndarray:
        return self.X_WG[:3, 0]


@dataclass(frozen=True)
class GraspConstraints:
    """GPD's approach constraint Θ (here top-down ± 30°, as GarbageNet grasps from the top) and
    the support the hand must not hit."""

    approach_W: tuple[float, float, float] = (0.0, 0.0, -1.0)
    max_deviation_deg: float = 30.0
    support: Plane | None = None
    clearance_m: float = 0.004  # pads stay this far above the support
    max_grasps: int = 10
    obstacles_W: np.ndarray | None = field(default=None, repr=False)  # the other objects' points
    # Where the one camera that saw the cloud stands, if one did: then the space behind the cloud
    # is known to be unseen (`hidden.py`). None for clouds fused from several views.
    viewpoint_W: np.ndarray | None = field(default=None, repr=False)
    # The item rests on the support, seen from above by the one camera: its sides drop from its
    # top's outline to the support (`hidden.with_sides`), which bound what the camera cannot see.
    sides_drop: bool = False

    def with_obstacles(self, p_W: np.ndarray) -> np.ndarray:
        """The points a hand must not run into: the object's own and its neighbours'."""
        if self.obstacles_W is None or len(self.obstacles_W) == 0:
            return p_W
        return np.vstack([p_W, self.obstacles_W])


@dataclass(frozen=True)
class GraspPlan:
    grasps: list[Grasp] = field(default_factory=list)
    reason: str | None = None  # why there is none
    candidates: int = 0  # hands considered before ranking

    @property
    def best(self) -> Grasp | None:
        return self.grasps[0] if self.grasps else None


def grasp_frame(p_W: np.ndarray, approach: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """X_WG from the TCP position, approach (G's z) and closing direction (G's x, made ⊥ z);
    stacked (…, 3) inputs give stacked (…, 4, 4) poses."""
    approach, closing = np.asarray(approach, float), np.asarray(closing, float)
    z = approach / np.linalg.norm(approach, axis=-1, keepdims=True)
    x = closing - np.sum(closing * z, axis=-1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    X = np.zeros(z.shape[:-1] + (4, 4))
    X[..., :3, :3] = np.stack([x, np.cross(z, x), z], -1)
    X[..., :3, 3] = p_W
    X[..., 3, 3] = 1.0
    return X


def clean_cloud(p_W: np.ndarray | None) -> tuple[np.ndarray, str | None]:
    """Finite points only, or the reason the cloud cannot be planned on."""
    if p_W is None or len(p_W) == 0:
        return np.zeros((0, 3)), "empty cloud"
    p_W = np.asarray(p_W, float).reshape(-1, 3)
    p_W = p_W[np.isfinite(p_W).all(1)]
    if len(p_W) < 10:
        return p_W, f"too few valid points ({len(p_W)})"
    return p_W, None


def footprint(p_W: np.ndarray, support: Plane) -> tuple[np.ndarray, list[tuple[float, np.ndarray]]]:
    """The object's minimum-area rectangle on the support (what the conveyor paper takes from
    the mask): its centre in the support's basis, and its sides as (length, direction in the
    support's basis), the narrowest first."""
    q = p_W @ support.basis()
    (cx, cy), (w, h), angle = cv2.minAreaRect(q[:, :2].astype(np.float32))
    a = np.radians(angle)
    axis_w = np.array([np.cos(a), np.sin(a)])
    sides = [(float(w), axis_w), (float(h), np.array([-axis_w[1], axis_w[0]]))]
    return np.array([cx, cy]), sorted(sides, key=lambda t: t[0])


def deviation_deg(approach: np.ndarray, c: GraspConstraints) -> np.ndarray:
    """Angle between approach direction(s) and the constraint's direction, degrees."""
    a = np.asarray(c.approach_W, float)
    a /= np.linalg.norm(a)
    cos = np.clip(np.asarray(approach) @ a, -1, 1)
    return np.degrees(np.arccos(cos))


def hand_collides(
    X_WG: np.ndarray, width: float, p_W: np.ndarray, hand: HandGeometry, c: GraspConstraints
) -> bool:
    """Do the open pads sweep into cloud points, the object reach the hand behind the pads, or
    the pads go below the support?

    The pads are boxes on either side of the closing region, opened to `width` plus a margin;
    any cloud point inside one means the hand would push the object (or its neighbour) away.
    """
    open_w = min(width + 0.01, hand.max_stroke)
    p_G = (c.with_obstacles(p_W) - X_WG[:3, 3]) @ X_WG[:3, :3]
    in_y = np.abs(p_G[:, 1]) <= hand.finger_width / 2
    reach = hand.pad_reach(width)
    in_z = (p_G[:, 2] >= reach - hand.finger_depth) & (p_G[:, 2] <= reach)
    in_x = (np.abs(p_G[:, 0]) >= open_w / 2) & (
        np.abs(p_G[:, 0]) <= open_w / 2 + hand.finger_thickness
    )
    if np.any(in_x & in_y & in_z):
        return True
    behind = (
        in_y
        & (np.abs(p_G[:, 0]) < open_w / 2)
        & (p_G[:, 2] < reach - hand.finger_depth - hand.palm_room)
    )
    if np.any(behind & (p_G[:, 2] > reach - hand.finger_depth - 0.05)):
        return True  # the object would stand up into the hand behind the pads
    if c.support is not None:
        tip = X_WG[:3, 3] + X_WG[:3, 2] * reach
        corners = (
            tip
            + np.array([s * (open_w / 2 + hand.finger_thickness) for s in (-1, 1)])[:, None]
            * X_WG[:3, 0]
        )
        if np.any(c.support.height(corners) < c.clearance_m):
            return True
    return False


def back_off_palm(
    X_WG: np.ndarray, width: float, p_W: np.ndarray, hand: HandGeometry
) -> np.ndarray | None:
    """X_WG moved back along its approach until no point between the pads reaches the hand
    behind them; None if that moves the pads off the contacts (which sit at the TCP's depth)."""
    p_G = (p_W - X_WG[:3, 3]) @ X_WG[:3, :3]
    inner = (np.abs(p_G[:, 0]) < min(width + 0.01, hand.max_stroke) / 2) & (
        np.abs(p_G[:, 1]) <= hand.finger_width / 2
    )
    if not inner.any():
        return X_WG
    back = hand.pad_reach(width) - hand.finger_depth - hand.palm_room  # the pads' back edge
    need = back - p_G[inner, 2].min()
    if need <= 0:
        return X_WG
    if need > hand.pad_reach(width) - 0.003:  # the contacts would pass the pads' leading edge
        return None
    X = X_WG.copy()
    X[:3, 3] -= X_WG[:3, 2] * need
    return X


def no_grasp(reason: str, candidates: int = 0) -> GraspPlan:
    return GraspPlan([], reason, candidates)
