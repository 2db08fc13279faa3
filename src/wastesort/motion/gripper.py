"""Parallel grippers: open, close until a grip force is reached or the fingers stall, and say
what is held.

GarbageNet closes its fingers "until a force of 3 N is sensed". MuJoCo gives the force directly:
the sum of normal contact forces on each finger pad. Closing ramps the actuator command up at a
steady rate and freezes it once both pads press with the target force, or once the fingers stop
moving (an item too stiff or too big for more travel); an empty close runs to the end stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from wastesort.world.robots import ArmUnit


@dataclass(frozen=True)
class FingerPads:
    """Bodies of the two finger pads, and the actuator command for open and fully closed."""

    left: str
    right: str
    open_ctrl: float
    closed_ctrl: float


def finger_pads(unit: ArmUnit) -> FingerPads:
    if unit.robot == "panda":
        return FingerPads(unit.prefix + "left_finger", unit.prefix + "right_finger", 255.0, 0.0)
    g = unit.prefix + "gripper/"
    return FingerPads(g + "left_pad", g + "right_pad", 0.0, 255.0)


class Gripper:
    def __init__(self, model: mujoco.MjModel, unit: ArmUnit, close_time_s: float = 0.6):
        self.model = model
        self.pads = finger_pads(unit)
        self.act = model.actuator(unit.gripper_actuator).id
        self.left = model.body(self.pads.left).id
        self.right = model.body(self.pads.right).id
        self.rate = (self.pads.closed_ctrl - self.pads.open_ctrl) / close_time_s
        self.target_force = np.inf
        self.closing = False
        self._force = np.zeros(6)
        self._last_gap = None
        self._still_s = 0.0

    def open(self, data: mujoco.MjData) -> None:
        self.closing = False
        data.ctrl[self.act] = self.pads.open_ctrl

    def preshape(self, data: mujoco.MjData, fraction: float) -> None:
        """Command `fraction` of the way from open to closed and stop there: the fingers wait
        just wider than the item, so closing on it takes a fraction of a full stroke's time (the
        2F-85's opening is near linear in its command: 83 mm open, 0 at 255, measured here)."""
        self.closing = False
        lo, hi = self.pads.open_ctrl, self.pads.closed_ctrl
        data.ctrl[self.act] = lo + float(np.clip(fraction, 0.0, 1.0)) * (hi - lo)

    def close(self, force_n: float = 3.0) -> None:
        self.closing, self.target_force, self._still_s = True, force_n, 0.0

    def pad_forces(self, data: mujoco.MjData) -> tuple[float, float, set[int], set[int]]:
        """Normal force on each pad (N) and the bodies each pad touches."""
        f = [0.0, 0.0]
        touched: tuple[set[int], set[int]] = (set(), set())
        for i in range(data.ncon):
            c = data.contact[i]
            b1 = self.model.geom_bodyid[c.geom[0]]
            b2 = self.model.geom_bodyid[c.geom[1]]
            for side, pad in enumerate((self.left, self.right)):
                if pad in (b1, b2):
                    mujoco.mj_contactForce(self.model, data, i, self._force)
                    f[side] += abs(self._force[0])
                    touched[side].add(b2 if b1 == pad else b1)
        return f[0], f[1], touched[0], touched[1]

    def gap(self, data: mujoco.MjData) -> float:
        return float(np.linalg.norm(data.xpos[self.left] - data.xpos[self.right]))

    def update(self, data: mujoco.MjData) -> None:
        """Call every physics step while closing."""
        if not self.closing:
            return
        dt = self.model.opt.timestep
        fl, fr, _, _ = self.pad_forces(data)
        gap = self.gap(data)
        moving = self._last_gap is None or abs(gap - self._last_gap) > 2e-5
        self._still_s = 0.0 if moving else self._still_s + dt
        self._last_gap = gap
        if min(fl, fr) >= self.target_force or self._still_s > 0.1:
            return  # hold the command: force reached or fingers stalled
        lo, hi = sorted((self.pads.open_ctrl, self.pads.closed_ctrl))
        data.ctrl[self.act] = np.clip(data.ctrl[self.act] + self.rate * dt, lo, hi)

    def held_body(self, data: mujoco.MjData, min_force_n: float = 0.5) -> int | None:
        """The body both pads press on with at least `min_force_n`, if any."""
        fl, fr, tl, tr = self.pad_forces(data)
        both = tl & tr
        if both and min(fl, fr) >= min_force_n:
            return int(min(both))
        return None
