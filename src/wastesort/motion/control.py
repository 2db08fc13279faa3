"""Torque controllers for MuJoCo arms, in the style of mjctrl: read state, compute, write ctrl.

Joint space, computed torque (inverse dynamics on the arm's block of the inertia matrix):
    τ = M_r(q) (q̈_d + K_p (q_d − q) + K_d (q̇_d − q̇)) + b_r(q, q̇)
where b_r = C q̇ + g are MuJoCo's bias forces on the arm dofs (qfrc_bias). With exact M and b the
error obeys ë + K_d ė + K_p e = 0; K_d = 2√K_p makes it critically damped.

Cartesian impedance at the TCP (6-D, rotation error e as axis-angle), operational-space form:
    τ = Jᵀ Λ (K e − D J q̇) + b_r + N_r (K_null (q_rest − q) − D_null q̇),  Λ = (J M⁻¹ Jᵀ)⁻¹
with N_r = I − Jᵀ J̄ᵀ the dynamically consistent null-space projector of the arm.
Both clip τ at the datasheet limits, so no command exceeds what the real motors give.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from wastesort.motion.limits import JointLimits
from wastesort.world.robots import ArmUnit

if TYPE_CHECKING:
    from wastesort.motion.trajectory import JointTrajectory


class ArmState:
    """Index bookkeeping for one arm inside a bigger model (items, belts, other robots)."""

    def __init__(self, model: mujoco.MjModel, unit: ArmUnit):
        self.model = model
        self.unit = unit
        self.qadr = np.array([model.joint(j).qposadr[0] for j in unit.joints])
        self.dof = np.array([model.joint(j).dofadr[0] for j in unit.joints])
        self.act = np.array([model.actuator(a).id for a in unit.actuators])
        self.site = model.site(unit.tcp_site).id
        self._M = np.zeros((model.nv, model.nv))

    def q(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.qadr].copy()

    def qd(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self.dof].copy()

    def mass_matrix(self, data: mujoco.MjData) -> np.ndarray:
        mujoco.mj_fullM(self.model, data, self._M)
        return self._M[np.ix_(self.dof, self.dof)]

    def bias(self, data: mujoco.MjData) -> np.ndarray:
        return data.qfrc_bias[self.dof].copy()

    def jacobian(self, data: mujoco.MjData) -> np.ndarray:
        """6 × n TCP Jacobian (linear rows first) over the arm's dofs."""
        jacp = np.zeros((3, self.model.nv))
        jacr = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, data, jacp, jacr, self.site)
        return np.vstack([jacp[:, self.dof], jacr[:, self.dof]])

    def X_WG(self, data: mujoco.MjData) -> np.ndarray:
        X = np.eye(4)
        X[:3, :3] = data.site_xmat[self.site].reshape(3, 3)
        X[:3, 3] = data.site_xpos[self.site]
        return X

    def write(self, data: mujoco.MjData, tau: np.ndarray, limits: JointLimits) -> np.ndarray:
        tau = np.clip(tau, -np.asarray(limits.tau_max), limits.tau_max)
        data.ctrl[self.act] = tau
        return tau


def computed_torque(
    arm: ArmState, data: mujoco.MjData, q_d, qd_d, qdd_d, kp: np.ndarray, kd: np.ndarray
) -> np.ndarray:
    e = np.asarray(q_d) - arm.q(data)
    ed = np.asarray(qd_d) - arm.qd(data)
    return arm.mass_matrix(data) @ (np.asarray(qdd_d) + kp * e + kd * ed) + arm.bias(data)


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (in W) of the rotation taking R to R_target."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (R_target @ R.T).flatten())
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


@dataclass(frozen=True)
class CartesianGains:
    """Stiffness per unit task inertia (1/s²): every task direction then behaves as a critically
    damped mass–spring with natural frequency √K, whatever the arm's configuration (mjctrl's
    operational-space form). Errors are clipped so a far target pulls, not yanks."""

    K_trans: float = 200.0
    K_rot: float = 200.0
    damping_ratio: float = 1.0
    K_null: float = 10.0
    max_error_m: float = 0.05
    max_error_rad: float = 0.5


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = np.linalg.norm(v)
    return v if n <= limit else v * (limit / n)


def cartesian_impedance(
    arm: ArmState,
    data: mujoco.MjData,
    X_WG_target: np.ndarray,
    q_rest: np.ndarray,
    gains: CartesianGains = CartesianGains(),
) -> np.ndarray:
    X = arm.X_WG(data)
    e = np.concatenate(
        [
            _clip_norm(X_WG_target[:3, 3] - X[:3, 3], gains.max_error_m),
            _clip_norm(rotation_error(X_WG_target[:3, :3], X[:3, :3]), gains.max_error_rad),
        ]
    )
    J = arm.jacobian(data)
    M_inv = np.linalg.inv(arm.mass_matrix(data))
    Lambda = np.linalg.pinv(J @ M_inv @ J.T, rcond=1e-4)  # task-space inertia
    K = np.array([gains.K_trans] * 3 + [gains.K_rot] * 3)
    D = 2 * gains.damping_ratio * np.sqrt(K)
    qd = arm.qd(data)
    F = Lambda @ (K * e - D * (J @ qd))
    J_bar = M_inv @ J.T @ Lambda  # dynamically consistent inverse
    N = np.eye(len(qd)) - J.T @ J_bar.T
    tau_null = gains.K_null * (q_rest - arm.q(data)) - 2 * np.sqrt(gains.K_null) * qd
    return J.T @ F + N @ tau_null + arm.bias(data)


@dataclass
class TorqueDemand:
    """What a servo asked of the motors: per joint the peak |τ| / τ_max before the clip, and the
    simulated seconds during which some joint was asked for more than it has (the arm then lags
    its plan: the plan was beyond the arm's real limits)."""

    peak_ratio: np.ndarray
    clipped_s: float = 0.0


class JointServo:
    """Tracks a joint trajectory with computed torque, or holds the last target when it ends.

    A station calls `apply(data)` every physics step; `follow` swaps the trajectory at run time.
    """

    def __init__(
        self,
        arm: ArmState,
        limits: JointLimits,
        q_hold: np.ndarray,
        kp: float = 400.0,
        kd: float | None = None,
    ):
        self.arm = arm
        self.limits = limits
        self.kp = np.full(len(q_hold), kp)
        self.kd = np.full(len(q_hold), 2 * np.sqrt(kp) if kd is None else kd)
        self.q_hold = np.asarray(q_hold, float)
        self.trajectory: JointTrajectory | None = None
        self.t0 = 0.0
        self.demand = TorqueDemand(np.zeros(len(q_hold)))
        self._tau_max = np.asarray(limits.tau_max, float)

    def follow(self, trajectory: JointTrajectory, t_now: float) -> None:
        self.trajectory, self.t0 = trajectory, t_now

    def hold(self, q: np.ndarray) -> None:
        self.trajectory, self.q_hold = None, np.asarray(q, float)

    @property
    def busy(self) -> bool:
        return self.trajectory is not None

    def planned(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(q, q̇, q̈) the trajectory asks for at t, or None when it holds still: where a new
        trajectory should start from, so that taking over a moving arm asks for no jump."""
        if self.trajectory is None or t - self.t0 >= self.trajectory.duration:
            return None
        return self.trajectory.at(t - self.t0)

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.trajectory is None:
            z = np.zeros_like(self.q_hold)
            return self.q_hold, z, z
        q, qd, qdd = self.trajectory.at(t - self.t0)
        if t - self.t0 >= self.trajectory.duration:
            self.hold(q)
        return q, qd, qdd

    def apply(self, data: mujoco.MjData) -> np.ndarray:
        q_d, qd_d, qdd_d = self.target(data.time)
        tau = computed_torque(self.arm, data, q_d, qd_d, qdd_d, self.kp, self.kd)
        ratio = np.abs(tau) / self._tau_max
        np.maximum(self.demand.peak_ratio, ratio, out=self.demand.peak_ratio)
        if ratio.max() > 1.0:
            self.demand.clipped_s += self.arm.model.opt.timestep
        return self.arm.write(data, tau, self.limits)
