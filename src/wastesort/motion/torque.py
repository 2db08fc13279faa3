"""The joint torques a planned trajectory asks of the arm: inverse dynamics along it.

UR and KUKA publish joint torque limits but no acceleration limit: what a joint can accelerate
depends on the pose (the inertia the motor sees, the gravity it holds). So an acceleration
limit is only a planning bound, and the check of it is the torque a plan needs,
    τ(t) = M(q) q̈ + C(q, q̇) q̇ + g(q),
from MuJoCo's inverse dynamics (`mj_inverse`) on a copy of the station's model, with a payload
in the hand. The servo clips its commands at the same limits, so a plan beyond them lags.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from wastesort.motion.control import ArmState
from wastesort.motion.limits import JointLimits


class TorqueCheck:
    """Peak |τ_i| / τ_max,i along joint trajectories of one arm in `model`.

    Works on its own copy of the model, contacts and constraints off (a free item the hand
    passes through would push back in a check that moves the hand alone), with `payload_kg`
    added to the body that carries the tool point: the item in the hand.
    """

    def __init__(
        self, model: mujoco.MjModel, arm: ArmState, limits: JointLimits, payload_kg: float = 0.0
    ):
        self.model, self.arm = copy.copy(model), arm
        self.model.opt.disableflags |= (
            mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        )
        self.model.body_mass[self.model.site_bodyid[arm.site]] += payload_kg
        self.tau_max = np.asarray(limits.tau_max, float)
        self._data = mujoco.MjData(self.model)

    def peak_ratio(self, data: mujoco.MjData, trajectory, dt: float = 0.01) -> np.ndarray:
        """Per joint, the largest |τ| / τ_max the trajectory needs, sampled every `dt`."""
        d = self._data
        d.qpos[:], d.qvel[:] = data.qpos, 0.0
        d.qacc[:] = 0.0
        peak = np.zeros(len(self.tau_max))
        for t in np.arange(0.0, trajectory.duration + dt, dt):
            q, qd, qdd = trajectory.at(min(t, trajectory.duration))
            d.qpos[self.arm.qadr], d.qvel[self.arm.dof], d.qacc[self.arm.dof] = q, qd, qdd
            mujoco.mj_inverse(self.model, d)
            peak = np.maximum(peak, np.abs(d.qfrc_inverse[self.arm.dof]) / self.tau_max)
        return peak
