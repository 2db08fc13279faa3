"""Scripted moves that show each station's controllers at work, recorded from its overview camera.

conveyor: joint move (move_p, ruckig at 64 % of the UR5e's limits), a straight tool line along the
belt (move_L), a grasp closing to 3 N, and back. pedestals: Cartesian impedance over each pedestal.
floor: GarbageNet's whole-body reach to the floor, base priority then arm priority.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wastesort.motion.cartesian import line_in_joint_space, plan_line
from wastesort.motion.control import cartesian_impedance
from wastesort.motion.trajectory import plan_joint_move
from wastesort.motion.wholebody import ARM_PRIORITY, BASE_PRIORITY, WholeBodyController
from wastesort.skills.pick import SPEED_FRACTION

from .video import Video


class Recorder:
    """Steps a station and keeps a frame of `camera` every 1/fps seconds of simulated time."""

    def __init__(self, station, camera: str = "overview", fps: int = 25, size=(640, 480)):
        self.station = station
        self.video = Video((camera,), fps, size)

    @property
    def frames(self) -> list[np.ndarray]:
        return self.video.frames

    def run(self, seconds: float, before_step: Callable[[], None] | None = None) -> None:
        for _ in range(round(seconds / self.station.scene.model.opt.timestep)):
            if before_step is not None:
                before_step()
            self.station.step()
            self.video.step(self.station)


def _follow(rec: Recorder, plan, settle: float = 0.3) -> None:
    if not plan.ok:
        raise RuntimeError(plan.reason)
    drive = rec.station.drive
    drive.servo.follow(plan.trajectory, rec.station.scene.data.time)
    rec.run(plan.trajectory.duration + settle)


def conveyor(rec: Recorder) -> None:
    drive, d = rec.station.drive, rec.station.scene.data
    q0 = drive.state.q(d)
    X0 = drive.state.X_WG(d)
    X_low = X0.copy()
    X_low[2, 3] = rec.station.layout.belt_top_z + 0.12
    ik = drive.ik.solve(X_low, q0)
    _follow(rec, plan_joint_move(q0, ik.q, drive.servo.limits, SPEED_FRACTION))
    X = drive.state.X_WG(d)
    p1 = X[:3, 3] + [0.4, 0.0, 0.0]
    line = plan_line(X[:3, 3], p1, X[:3, :3], X[:3, :3], v_max=0.5, a_max=3.0, j_max=30.0)
    _follow(rec, line_in_joint_space(drive.ik, line, drive.state.q(d)))
    drive.gripper.close(3.0)
    rec.run(0.8)
    drive.gripper.open(d)
    _follow(rec, plan_joint_move(drive.state.q(d), q0, drive.servo.limits, SPEED_FRACTION))


def pedestals(rec: Recorder) -> None:
    st = rec.station
    drive, d = st.drive, st.scene.data
    drive.enabled = False  # Cartesian impedance writes the torques here
    q_rest = drive.state.q(d)
    X = drive.state.X_WG(d)
    for top in st.pedestal_tops_W:
        X_t = X.copy()
        X_t[:3, :3] = np.diag([1.0, -1.0, -1.0])  # gripper pointing down
        X_t[:3, 3] = top + [0.0, 0.0, 0.25]

        def impedance(X_t=X_t):
            tau = cartesian_impedance(drive.state, d, X_t, q_rest)
            drive.state.write(d, tau, drive.servo.limits)

        rec.run(1.5, impedance)
    drive.servo.hold(drive.state.q(d))
    drive.enabled = True


def floor(rec: Recorder) -> None:
    st = rec.station
    m, d = st.scene.model, st.scene.data
    ctl = WholeBodyController(m, st.arm, phase=BASE_PRIORITY)
    ctl.reset(d)
    st.drive.enabled = False
    X0 = ctl.X_WG(d)
    X_floor = np.eye(4)
    X_floor[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X_floor[:3, 3] = X0[:3, 3] + [1.2, 0.0, 0.0]
    X_floor[2, 3] = 0.08

    def whole_body(X_t=X_floor):
        ctl.apply(d, ctl.update(d, X_t))

    near = X_floor.copy()
    near[2, 3] = 0.35
    rec.run(3.0, lambda: whole_body(near))  # base priority: drive up to the item
    ctl.phase = ARM_PRIORITY
    rec.run(2.5, whole_body)  # arm priority: reach down precisely
    st.drive.servo.hold(st.drive.state.q(d))
    st.drive.enabled = True
    st.set_base_velocity((0.0, 0.0, 0.0))


DEMOS = {"conveyor": conveyor, "pedestals": pedestals, "floor": floor}
DEMO_CAMERA = {"conveyor": "side", "pedestals": "side", "floor": "overview"}  # closest full view
