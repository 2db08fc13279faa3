"""The geometry of a parallel gripper's hand, measured from its Menagerie model.

A grasp planner needs four numbers (GPD's hand parameters): the finger pads' width across, their
depth along the approach, the largest opening (stroke), and the outer width of the open hand.
They are read off the model's finger-pad collision boxes with the fingers open and closed, so a
changed model changes the planner with it.

Grasp frame G: origin at the TCP (centred between the closed pads), z the approach direction
(from the hand into the object), x the closing direction. The arm's TCP site T shares G's origin
and z but not necessarily its x (the 2F-85's `pinch` site closes along its y): `X_WT` converts.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from wastesort.world.robots import PANDA, ROBOTIQ_2F85, load_spec
from wastesort.world.scene import MESH, mesh_vertices_W


@dataclass(frozen=True)
class HandGeometry:
    finger_width: float  # pad extent along G's y
    finger_depth: float  # pad extent along G's z (approach)
    finger_thickness: float  # pad extent along G's x
    max_stroke: float  # inner gap between the pads, fully open
    min_gap: float  # inner gap fully closed
    outer_width: float  # outer faces of the open pads
    reach_open: float  # from the TCP along +z to the pads' leading edge, fingers open
    reach_closed: float  # the same, closed: a linkage gripper's pads move forward as they close
    closing_in_tcp: tuple[float, float, float]  # the closing direction in the TCP site's frame
    palm_room: float  # free depth behind the open pads before another part of the hand

    def pad_reach(self, width: float) -> float:
        """Where the pads' leading edge is when they touch an object `width` across, taken as
        linear in the opening between the two measured ends."""
        f = min(max(width / self.max_stroke, 0.0), 1.0)
        return self.reach_closed + f * (self.reach_open - self.reach_closed)

    def in_pad_band(self, p_G: np.ndarray) -> np.ndarray:
        """Which points (in G) lie within the pads' width and from the open pads' top down: what
        the pads close across, or, past their open gap, what they come down on or above."""
        return (np.abs(p_G[:, 1]) < self.finger_width / 2) & (
            p_G[:, 2] > self.reach_open - self.finger_depth
        )

    def between_open_pads(self, p_G: np.ndarray) -> np.ndarray:
        """Which points (in G) lie between the fully open pads, over their depth: what the pads
        close on from the whole stroke."""
        return (
            self.in_pad_band(p_G)
            & (np.abs(p_G[:, 0]) < self.max_stroke / 2)
            & (p_G[:, 2] < self.pad_reach(self.max_stroke))
        )

    def X_WT(self, X_WG: np.ndarray) -> np.ndarray:
        """The TCP site's pose that realises grasp pose X_WG."""
        x = np.asarray(self.closing_in_tcp, float)
        x = x - x[2] * np.array([0.0, 0.0, 1.0])  # measured from the model: make it exactly ⊥ z
        x /= np.linalg.norm(x)
        R_TG = np.stack([x, np.cross([0.0, 0.0, 1.0], x), [0.0, 0.0, 1.0]], 1)
        X = X_WG.copy()
        X[:3, :3] = X_WG[:3, :3] @ R_TG.T
        return X


def _pad_boxes(m: mujoco.MjModel, d: mujoco.MjData, bodies: tuple[str, ...]):
    """(centre in the hand's frame, half-extents in that frame) of each pad collision box."""
    out = []
    for i in range(m.ngeom):
        if m.geom_type[i] != mujoco.mjtGeom.mjGEOM_BOX or not m.geom_contype[i]:
            continue
        if m.body(m.geom_bodyid[i]).name not in bodies:
            continue
        R = d.geom_xmat[i].reshape(3, 3)
        out.append((d.geom_xpos[i].copy(), np.abs(R) @ m.geom_size[i]))
    return out


def _geom_aabb(m: mujoco.MjModel, d: mujoco.MjData, i: int, X_FW: np.ndarray):
    """Axis-aligned bounds of geom i in frame F (vertices for meshes, corners for primitives)."""
    if m.geom_type[i] == MESH:
        v = mesh_vertices_W(m, d, i)
    else:
        c, h = d.geom_xpos[i], np.abs(d.geom_xmat[i].reshape(3, 3)) @ m.geom_size[i]
        v = np.array([c - h, c + h])
    v = v @ X_FW[:3, :3].T + X_FW[:3, 3]
    return v.min(0), v.max(0)


def _palm_room(m, d, pad_bodies, X_FW, gap: float, finger_width: float, pad_back: float) -> float:
    """How far behind the pads' back edge the space between the open pads stays free."""
    room = np.inf
    for i in range(m.ngeom):
        if not (m.geom_contype[i] or m.geom_conaffinity[i]):
            continue
        if m.body(m.geom_bodyid[i]).name in pad_bodies:
            continue
        lo, hi = _geom_aabb(m, d, i, X_FW)
        inside = lo[0] < gap / 2 and hi[0] > -gap / 2
        inside &= lo[1] < finger_width / 2 and hi[1] > -finger_width / 2
        if inside and hi[2] <= pad_back + 1e-6:
            room = min(room, pad_back - hi[2])
    return float(max(room, 0.0))


def _extent(boxes, axis: int) -> tuple[float, float]:
    lo = min(c[axis] - h[axis] for c, h in boxes)
    hi = max(c[axis] + h[axis] for c, h in boxes)
    return lo, hi


def _inner_gap(boxes) -> float:
    left = [(c, h) for c, h in boxes if c[0] < 0]
    right = [(c, h) for c, h in boxes if c[0] > 0]
    return min(c[0] - h[0] for c, h in right) - max(c[0] + h[0] for c, h in left)


@functools.lru_cache
def robotiq_2f85() -> HandGeometry:
    """Settled open and closed in a model of the gripper alone (its linkage moves the pads)."""
    m = load_spec(ROBOTIQ_2F85).compile()
    d = mujoco.MjData(m)
    m.opt.gravity[:] = 0
    pads = ("left_pad", "right_pad")
    states, room = [], 0.0
    for ctrl in (0.0, 255.0):
        d.ctrl[0] = ctrl
        for _ in range(1500):
            mujoco.mj_step(m, d)
        states.append(_pad_boxes(m, d, pads))
        if ctrl == 0.0:
            o = states[0]
            room = _palm_room(
                m, d, pads, np.eye(4), _inner_gap(o), np.ptp(_extent(o, 1)), _extent(o, 2)[0]
            )
    opened, closed = states
    tcp_z = float(d.site("pinch").xpos[2])
    R_WT = d.site("pinch").xmat.reshape(3, 3)
    left, right = d.body("left_pad").xpos, d.body("right_pad").xpos
    closing_T = R_WT.T @ (right - left)
    closing_T /= np.linalg.norm(closing_T)
    z_lo, z_hi = _extent(closed, 2)
    y_lo, y_hi = _extent(closed, 1)
    x_lo, x_hi = _extent(opened, 0)
    z_hi_open = _extent(opened, 2)[1]
    return HandGeometry(
        finger_width=float(y_hi - y_lo),
        finger_depth=float(z_hi - z_lo),
        finger_thickness=float(2 * closed[0][1][0]),
        max_stroke=float(_inner_gap(opened)),
        min_gap=float(max(_inner_gap(closed), 0.0)),
        outer_width=float(x_hi - x_lo),
        reach_open=float(z_hi_open - tcp_z),
        reach_closed=float(z_hi - tcp_z),
        closing_in_tcp=tuple(float(v) for v in np.round(closing_T, 6)),
        palm_room=room,
    )


@functools.lru_cache
def panda_hand() -> HandGeometry:
    """The Panda's fingers slide: open is each finger joint at its upper limit."""
    spec = load_spec(PANDA)
    m = spec.compile()
    d = mujoco.MjData(m)
    for j in ("finger_joint1", "finger_joint2"):
        d.joint(j).qpos[0] = m.joint(j).range[1]
    mujoco.mj_kinematics(m, d)
    pads = ("left_finger", "right_finger")
    X_WH = np.eye(4)
    X_WH[:3, :3] = d.body("hand").xmat.reshape(3, 3)
    X_WH[:3, 3] = d.body("hand").xpos
    boxes = []
    for c, h in _pad_boxes(m, d, pads):
        R = X_WH[:3, :3].T
        boxes.append((R @ (c - X_WH[:3, 3]), np.abs(R) @ h))
    # The Panda closes along the hand's y axis; turn it onto G's x.
    boxes = [(c[[1, 0, 2]], h[[1, 0, 2]]) for c, h in boxes]
    X_HW_swapped = np.linalg.inv(X_WH)[[1, 0, 2, 3]]
    stroke = float(sum(m.joint(j).range[1] for j in ("finger_joint1", "finger_joint2")))
    z_lo, z_hi = _extent(boxes, 2)
    y_lo, y_hi = _extent(boxes, 1)
    x_lo, x_hi = _extent(boxes, 0)
    return HandGeometry(
        finger_width=float(y_hi - y_lo),
        finger_depth=float(z_hi - z_lo),
        finger_thickness=float(min(2 * h[0] for _, h in boxes)),
        max_stroke=stroke,
        min_gap=0.0,
        outer_width=float(x_hi - x_lo),
        reach_open=float(z_hi - 0.1034),  # the TCP site's offset on the hand (world.robots)
        reach_closed=float(z_hi - 0.1034),
        closing_in_tcp=(0.0, 1.0, 0.0),  # the TCP site is the hand's frame, moved along z
        palm_room=_palm_room(m, d, pads, X_HW_swapped, stroke, y_hi - y_lo, z_lo),
    )


HANDS = {"robotiq_2f85": robotiq_2f85, "panda": panda_hand}
