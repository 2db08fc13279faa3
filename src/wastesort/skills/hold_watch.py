"""The gripper's hold watched while the arm carries an item: where the hand was when it let go.

A mobile robot that loses an item on the way to the bins on its back must know where it fell:
the head camera looks ahead, and an item dropped beside or behind the base is out of its view
until the chassis runs into it. The robot knows where its hand was from its joint and base
sensors, and when the hold went from its gripper's reading.
"""

from __future__ import annotations

import numpy as np

CHECK_STEPS = 10  # the gripper read this often (every 20 ms at MuJoCo's 2 ms step)


class HoldWatch:
    """A station watcher: once `arm`ed, reads the gripper every CHECK_STEPS steps; `lost_at_W`
    is the TCP's position in W at the first reading with no hold, None while it holds."""

    def __init__(self, station):
        self.st = station
        self.site = station.scene.model.site(station.arm.tcp_site).id
        self.lost_at_W: np.ndarray | None = None
        self.t_lost: float | None = None
        self._on, self._steps = False, 0

    def arm(self) -> None:
        self.lost_at_W, self.t_lost, self._on, self._steps = None, None, True, 0

    def disarm(self) -> None:
        self._on = False

    def __call__(self) -> None:
        if not self._on:
            return
        self._steps += 1
        if self._steps % CHECK_STEPS:
            return
        d = self.st.scene.data
        if not self.st.drive.gripper.holds(d):
            self.lost_at_W, self.t_lost, self._on = self.tcp_W(), float(d.time), False

    def tcp_W(self) -> np.ndarray:
        """Where the TCP is in W: MuJoCo's forward kinematics of the base's and the arm's joint
        sensors at this step."""
        return self.st.scene.data.site_xpos[self.site].copy()


def over_footprint(p_W: np.ndarray, X_WB: np.ndarray, footprint, margin_m: float) -> bool:
    """Whether the point p_W lies over the base's footprint (extents (x, y) about B's origin),
    grown by `margin_m` a side: an item let go there falls onto the robot, not the floor."""
    p_B = np.linalg.inv(X_WB) @ np.append(np.asarray(p_W, float)[:3], 1.0)
    return bool(np.all(np.abs(p_B[:2]) <= np.asarray(footprint, float) / 2 + margin_m))
