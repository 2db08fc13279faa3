"""Parallel grippers: open, close on an item and hold a grip force, and say whether they hold
something from what a real gripper senses: each pad's force and the gap between the pads.

GarbageNet closes its fingers "until a force of 3 N is sensed". MuJoCo gives the force directly:
the sum of normal contact forces on each finger pad. Closing ramps the actuator command up at a
steady rate until both pads are on the item; from then on the grip force is held at its target.
Freezing the command at first touch would not do that: the 2F-85's actuator is a position servo
whose target then lies beyond the item, so it pushes at its force limit, about 49 N a pad,
whatever the target. An empty close runs to the end stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from wastesort.world.robots import ArmUnit

# MuJoCo's no-slip pass while the pads hold something: soft contacts let a gripped item creep
# (a drink can held at 20 N a pad slid 5 mm down the pads in 1.6 s and fell out), which real
# pads at that force do not. It costs solver time, so it runs only while the pads hold.
HOLD_NOSLIP_ITERATIONS = 10

# Actuator force per second per newton of pad-force error. The 2F-85 gives 10 N a pad per unit of
# actuator force near its limit and up to 50 at light grips, so this settles in 10 to 50 ms.
GRIP_GAIN = 2.0

# Fingers that stop at least this much short of their gap closed on nothing hold something: the
# thinnest item (a flattened bag, 20 mm) is ten times that.
EMPTY_MARGIN_M = 0.002


@dataclass(frozen=True)
class FingerPads:
    """Bodies of the two finger pads, and the actuator command for open and fully closed."""

    left: str
    right: str
    open_ctrl: float
    closed_ctrl: float
    closed_gap_m: float  # between the pads' origins when closed on nothing (measured in MuJoCo)


@dataclass(frozen=True)
class GripReading:
    """What the gripper itself reports: each pad's normal force and the gap between the pads.
    A decision about what the hand holds takes this, never the simulator's bodies."""

    left_n: float
    right_n: float
    gap_m: float


def finger_pads(unit: ArmUnit) -> FingerPads:
    if unit.robot == "panda":
        return FingerPads(
            unit.prefix + "left_finger", unit.prefix + "right_finger", 255.0, 0.0, 0.0
        )
    g = unit.prefix + "gripper/"
    return FingerPads(g + "left_pad", g + "right_pad", 0.0, 255.0, 0.0148)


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
        self._grip = None  # actuator force while both pads touch, None before
        self._gain = float(model.actuator_gainprm[self.act, 0])
        self._b_length = float(model.actuator_biasprm[self.act, 1])  # the servo's position term
        self._limit = float(np.abs(model.actuator_forcerange[self.act]).max())
        self._sign = float(np.sign(self.pads.closed_ctrl - self.pads.open_ctrl))  # closing force

    def open(self, data: mujoco.MjData) -> None:
        self.closing = False
        self.model.opt.noslip_iterations = 0
        data.ctrl[self.act] = self.pads.open_ctrl

    def preshape(self, data: mujoco.MjData, fraction: float) -> None:
        """Command `fraction` of the way from open to closed and stop there: the fingers wait
        just wider than the item, so closing on it takes a fraction of a full stroke's time (the
        2F-85's opening is near linear in its command: 83 mm open, 0 at 255, measured here)."""
        self.closing = False
        lo, hi = self.pads.open_ctrl, self.pads.closed_ctrl
        data.ctrl[self.act] = lo + float(np.clip(fraction, 0.0, 1.0)) * (hi - lo)

    def close(self, force_n: float = 3.0) -> None:
        self.closing, self.target_force, self._grip = True, force_n, None

    def pad_forces(self, data: mujoco.MjData) -> tuple[float, float, set[int], set[int]]:
        """Normal force on each pad (N) and the bodies each pad touches, but the other pad: a
        pad pressed on the other finger holds nothing (fingers shut past each other read 1100 N a
        pad at a 2 cm gap, and every grasp after as held, seed 9308)."""
        f = [0.0, 0.0]
        touched: tuple[set[int], set[int]] = (set(), set())
        pads = {self.left, self.right}
        for i in range(data.ncon):
            c = data.contact[i]
            b1 = self.model.geom_bodyid[c.geom[0]]
            b2 = self.model.geom_bodyid[c.geom[1]]
            if {b1, b2} == pads:
                continue
            for side, pad in enumerate((self.left, self.right)):
                if pad in (b1, b2):
                    mujoco.mj_contactForce(self.model, data, i, self._force)
                    f[side] += abs(self._force[0])
                    touched[side].add(b2 if b1 == pad else b1)
        return f[0], f[1], touched[0], touched[1]

    def gap(self, data: mujoco.MjData) -> float:
        return float(np.linalg.norm(data.xpos[self.left] - data.xpos[self.right]))

    def read(self, data: mujoco.MjData) -> GripReading:
        fl, fr, _, _ = self.pad_forces(data)
        return GripReading(fl, fr, self.gap(data))

    def holds(self, data: mujoco.MjData, min_force_n: float = 0.5) -> bool:
        """Both pads press with at least `min_force_n` and the fingers stopped short of meeting:
        something is between them (the 2F-85's own object detection works the same way)."""
        return reading_holds(self.read(data), min_force_n, self.pads.closed_gap_m)

    def update(self, data: mujoco.MjData) -> None:
        """Call every physics step while closing."""
        if not self.closing:
            return
        dt = self.model.opt.timestep
        reading = self.read(data)
        fl, fr = reading.left_n, reading.right_n
        lo, hi = sorted((self.pads.open_ctrl, self.pads.closed_ctrl))
        if self._grip is None:
            # Not yet both pads on something short of meeting (on each other: an empty close).
            if not reading_holds(reading, 1e-9, self.pads.closed_gap_m):
                data.ctrl[self.act] = np.clip(data.ctrl[self.act] + self.rate * dt, lo, hi)
                return
            self._grip = self._sign * float(data.actuator_force[self.act])
            self.model.opt.noslip_iterations = HOLD_NOSLIP_ITERATIONS
        # Both pads on the item: integrate the force error into the actuator force, then command the
        # position that makes the servo (gain·ctrl + b1·length + b2·velocity) push with it at
        # rest. Its damping term is left in: cancelling it from the measured velocity, as the
        # fingers bounced off an item they hit at speed, made the command swing between open and
        # closed on alternate steps and let go of the item.
        err = self.target_force - min(fl, fr)
        self._grip = float(np.clip(self._grip + GRIP_GAIN * err * dt, 0.0, self._limit))
        L = data.actuator_length[self.act]
        ctrl = (self._sign * self._grip - self._b_length * L) / self._gain
        data.ctrl[self.act] = np.clip(ctrl, lo, hi)

    def held_body(self, data: mujoco.MjData, min_force_n: float = 0.5) -> int | None:
        """The body both pads press on with at least `min_force_n`, if any: the simulator's
        truth, for the books and the benches, never for the robot's decisions."""
        fl, fr, tl, tr = self.pad_forces(data)
        both = tl & tr
        if both and min(fl, fr) >= min_force_n:
            return int(min(both))
        return None


def reading_holds(r: GripReading, min_force_n: float, closed_gap_m: float) -> bool:
    """Both pads press with at least `min_force_n` and the gap is short of closed on nothing."""
    return min(r.left_n, r.right_n) >= min_force_n and r.gap_m > closed_gap_m + EMPTY_MARGIN_M
