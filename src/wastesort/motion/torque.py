"""The joint torques a planned trajectory asks of the arm: inverse dynamics along it.

UR and KUKA publish joint torque limits but no acceleration limit: what a joint can accelerate
depends on the pose (the inertia the motor sees, the gravity it holds). So an acceleration
limit is only a planning bound, and the check of it is the torque a plan needs,
    τ(t) = M(q) q̈ + C(q, q̇) q̇ + g(q),
from MuJoCo's inverse dynamics (`mj_inverse`) on a copy of the station's model, with a payload
in the hand. The servo clips its commands at the same limits, so a plan beyond them lags.
Where one joint's need is mostly its own inertia (the UR5e's base), `PoseLimits` turns that
around: per move, the acceleration its torque allows at the poses the move passes.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import mujoco
import numpy as np

from wastesort.motion.control import ArmState
from wastesort.motion.limits import InertiaBudget, JointLimits


def _with_payload(model: mujoco.MjModel, arm: ArmState, payload_kg: float) -> mujoco.MjModel:
    """A copy of `model` with `payload_kg` more on the body that carries the tool point."""
    model = copy.copy(model)
    model.body_mass[model.site_bodyid[arm.site]] += payload_kg
    return model


class TorqueCheck:
    """Peak |τ_i| / τ_max,i along joint trajectories of one arm in `model`.

    Works on its own copy of the model, contacts and constraints off (a free item the hand
    passes through would push back in a check that moves the hand alone), with `payload_kg`
    added to the body that carries the tool point: the item in the hand.
    """

    def __init__(
        self, model: mujoco.MjModel, arm: ArmState, limits: JointLimits, payload_kg: float = 0.0
    ):
        self.model, self.arm = _with_payload(model, arm, payload_kg), arm
        self.model.opt.disableflags |= (
            mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        )
        self.tau_max = np.asarray(limits.tau_max, float)
        self._data = mujoco.MjData(self.model)

    def peak_ratio(self, data: mujoco.MjData, trajectory, dt: float = 0.01) -> np.ndarray:
        """Per joint, the largest |τ| / τ_max the trajectory needs, sampled every `dt`."""
        d = self._data
        d.qpos[:], d.qvel[:] = data.qpos, 0.0
        d.qacc[:] = 0.0
        peak = np.zeros(len(self.tau_max))
        _, Q, QD, QDD = trajectory.sample(dt)
        for q, qd, qdd in zip(Q, QD, QDD):
            d.qpos[self.arm.qadr], d.qvel[self.arm.dof], d.qacc[self.arm.dof] = q, qd, qdd
            mujoco.mj_inverse(self.model, d)
            peak = np.maximum(peak, np.abs(d.qfrc_inverse[self.arm.dof]) / self.tau_max)
        return peak


class PoseLimits:
    """Box limits for one move, with one joint's acceleration set by the inertia it turns.

    A joint that holds no weight (a vertical base) needs τ = I(q) q̈ plus coupling terms, and its
    inertia I = M_jj(q) grows with the reach. Its limit for a move from q_start to q_goal is
        a = min(a_max_cap, torque_fraction · τ_max / max(I(q_start), I(q_mid), I(q_goal))),
    its jerk limit scaled with it. Ends and midpoint stand for the path: over the moves between
    pick poses and out over the bins, the peak torque stayed within that bound (tests/test_torque).
    """

    def __init__(
        self, model: mujoco.MjModel, arm: ArmState, limits: JointLimits, budget: InertiaBudget
    ):
        self.model, self.arm = _with_payload(model, arm, budget.payload_kg), arm
        self.limits, self.budget = limits, budget
        self._data = mujoco.MjData(self.model)
        self._M = np.zeros((self.model.nv, self.model.nv))
        j = budget.joint
        self._torque = budget.torque_fraction * limits.tau_max[j]
        self._jerk_per_acc = limits.j_max[j] / limits.a_max[j]

    def inertia(self, q) -> float:
        """M_jj at arm joints q: the inertia the budget's joint turns, payload included."""
        d, k = self._data, self.arm.dof[self.budget.joint]
        d.qpos[self.arm.qadr] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_crb(self.model, d)
        mujoco.mj_fullM(self.model, d, self._M)
        return float(self._M[k, k])

    def for_move(self, q_start, q_goal) -> JointLimits:
        """The box limits, the budget's joint accelerating as its inertia over the move allows."""
        q0, q1 = np.asarray(q_start, float), np.asarray(q_goal, float)
        inertia = max(self.inertia(q) for q in (q0, 0.5 * (q0 + q1), q1))
        a = min(self.budget.a_max_cap, self._torque / inertia)
        j = self.budget.joint
        a_max, j_max = list(self.limits.a_max), list(self.limits.j_max)
        a_max[j], j_max[j] = a, a * self._jerk_per_acc
        return replace(self.limits, a_max=tuple(a_max), j_max=tuple(j_max))
