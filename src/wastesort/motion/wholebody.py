"""GarbageNet's whole-body impedance controller (sec. II-C) for a Panda on a planar base.

Paper. With q = [q_vᵀ q_rᵀ]ᵀ (3 base dofs x, y, yaw, then the n = 7 arm joints):

    (1)  [M_adm 0; 0 M_r] q̈ + [D_adm 0; 0 C_r] q̇ + [0; g_r] = [Γ_v; Γ_r] + Γ^ext
    (2)  F^ext = Λ(q) ẍ + (μ(q) + D) ẋ + K x̃,           x̃ = x − x_d
    (3)  J̄_W = W⁻¹ M⁻¹ Jᵀ Λ_W Λ⁻¹,                     Λ_W = J⁻ᵀ M W M J⁻¹
    (4)  Γ_imp = g + J̄_W (Λ_W ẍ_d + μ_W ẋ_d − K x̃ − D dx̃/dt)

The base is velocity-controlled through its admittance M_adm q̈_v + D_adm q̇_v = Γ_v, so in the
model M = blockdiag(M_adm, M_r) the base is decoupled from the arm: the off-diagonal blocks are
zero because the base servo rejects whatever the arm pushes on it. M_r is the arm block of
MuJoCo's mj_fullM; W = diag(w_base·I₃, w_arm·I₇).

Derivation. (3) is loosely written: J is 6 × 10, so J⁻¹ (and with it Λ_W as printed) does not
exist. Ask instead for the joint motion of least weighted kinetic energy realising a task motion ẋ:
    min ½ q̇ᵀ (WM) q̇   s.t.   J q̇ = ẋ.
Stationarity gives WM q̇ = Jᵀλ, so q̇ = W⁻¹M⁻¹Jᵀλ; the constraint fixes λ = Λ_W ẋ with
    Λ_W = (J W⁻¹M⁻¹ Jᵀ)⁻¹          (the weighted Cartesian inertia; J⁻ᵀMWJ⁻¹ if J were square)
    J̄_W = W⁻¹M⁻¹ Jᵀ Λ_W.
It is a right inverse, J J̄_W = (J W⁻¹M⁻¹Jᵀ) Λ_W = I, and N = I − J̄_W J is a null-space
projector: J N = J − (J J̄_W) J = 0, N² = N − J̄_W (J N) = N. With W = I it is the dynamically
consistent inverse M⁻¹Jᵀ(JM⁻¹Jᵀ)⁻¹. WM is symmetric positive definite (so the problem is a true
minimum) whenever W commutes with M, as block-constant weights do with the block-diagonal M; for
other W the formula stays a right inverse wherever J W⁻¹M⁻¹ Jᵀ is invertible.

Larger weight, less motion. If w_arm grows by δ the metric WM grows by δB, B = blockdiag(0, M_r).
Let q̇, q̇' be the minimisers before and after; each is optimal for its own metric, so
q̇ᵀWMq̇ ≤ q̇'ᵀWMq̇' and q̇'ᵀ(WM + δB)q̇' ≤ q̇ᵀ(WM + δB)q̇; adding the two: q̇'ᵀBq̇' ≤ q̇ᵀBq̇ — the
arm's kinetic energy cannot grow (and the base's cannot shrink). With diagonal M the same
argument, B = e_i e_iᵀ, holds joint by joint: a larger w_i never makes |q̇_i| larger.

Force → torque (our reading of (4)). The impedance wrench F = K e + D (V_d − J q̇) would produce
the task acceleration ẍ_d = Λ⁻¹F, Λ⁻¹ = J M⁻¹ Jᵀ, under the plain Γ = JᵀF. We realise that same
ẍ_d with the W-weighted least-energy joint acceleration and add a posture term q̈₀ projected with N:
    q̈* = J̄_W Λ⁻¹ F + N q̈₀,      Γ = M q̈* = W⁻¹ Jᵀ Λ_W Λ⁻¹ F + M N q̈₀
(the second form of the first term uses MW⁻¹M⁻¹ = W⁻¹ for our commuting W; it is eq. (3)'s
W⁻¹M⁻¹JᵀΛ_WΛ⁻¹ premultiplied by M). Hence J q̈* = Λ⁻¹F: the end effector feels the same Λ, K and D
whatever the weights, which only redistribute the motion between base and arm; W = I gives back
Γ = JᵀF, and scaling W changes nothing. The arm gets τ_r = Γ_r + qfrc_bias_r (C_r q̇ + g_r); the
base's Γ_v drives the admittance (1), integrated semi-implicitly to the commanded base velocity.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from wastesort.motion.control import rotation_error
from wastesort.motion.limits import LIMITS
from wastesort.world.robots import ArmUnit


def _check_shape(name: str, a, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def _weight_vector(W, n: int) -> np.ndarray:
    W = np.asarray(W, dtype=float)
    if W.shape == (n, n):
        if np.any(W - np.diag(np.diag(W))):
            raise ValueError("W: weight matrix must be diagonal")
        W = np.diag(W)
    if W.shape != (n,):
        raise ValueError(f"W: expected shape ({n},) or ({n}, {n}), got {W.shape}")
    if not np.all(W > 0):
        raise ValueError(f"W: weights must be positive, got {W}")
    return W


def weighted_pinv(J, M, W) -> np.ndarray:
    """J̄_W = W⁻¹M⁻¹Jᵀ (J W⁻¹M⁻¹Jᵀ)⁻¹, shape (n, m), for J (m, n), M (n, n) SPD, W > 0 diagonal."""
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or J.shape[0] > J.shape[1]:
        raise ValueError(f"J: expected a wide (m, n) matrix with m ≤ n, got shape {J.shape}")
    n = J.shape[1]
    M = _check_shape("M", M, (n, n))
    w = _weight_vector(W, n)
    A = np.linalg.solve(M * w[None, :], J.T)  # (M W)⁻¹ Jᵀ = W⁻¹ M⁻¹ Jᵀ
    return np.linalg.solve((J @ A).T, A.T).T  # A Λ_W


def nullspace_projector(J, M, W) -> np.ndarray:
    """N = I − J̄_W J: J N = 0 and N² = N."""
    J = np.asarray(J, dtype=float)
    return np.eye(J.shape[1]) - weighted_pinv(J, M, W) @ J


@dataclass(frozen=True)
class Phase:
    """A priority phase: joint weights (larger moves less) and Cartesian stiffness."""

    name: str
    w_base: float
    w_arm: float
    K_trans: float  # N/m
    K_rot: float  # N·m/rad
    D_ratio: float = 1.0  # critical-damping ratio of each task axis

    def __post_init__(self):
        bad = [f for f in ("w_base", "w_arm") if not getattr(self, f) > 0]
        bad += [f for f in ("K_trans", "K_rot", "D_ratio") if not getattr(self, f) >= 0]
        if bad:
            raise ValueError(
                f"{bad[0]}: weights must be > 0, gains >= 0; got {getattr(self, bad[0])}"
            )


BASE_PRIORITY = Phase("base_priority", 1.0, 3.0, 500.0, 50.0)  # paper: w 1 base, 3 arm, 500 N/m
ARM_PRIORITY = Phase("arm_priority", 5.0, 1.0, 1000.0, 100.0)  # paper: w 5 base, 1 arm, 1000 N/m


@dataclass(frozen=True)
class Admittance:
    """The base's virtual inertia (kg, kg, kg·m²) and damping of eq. (1), both diagonal."""

    M_adm: tuple[float, float, float] = (60.0, 60.0, 15.0)
    D_adm: tuple[float, float, float] = (250.0, 250.0, 60.0)

    def __post_init__(self):
        for f in ("M_adm", "D_adm"):
            if np.shape(getattr(self, f)) != (3,) or not np.all(np.asarray(getattr(self, f)) > 0):
                raise ValueError(f"{f}: need 3 positive diagonal entries, got {getattr(self, f)}")


@dataclass(frozen=True)
class WholeBodyCommand:
    base_velocity: np.ndarray  # (3,) ẋ, ẏ in W and yaw rate, for the base's velocity servos
    arm_torque: np.ndarray  # (7,) N·m
    ee_error: float  # m, TCP position error
    tcp_twist: np.ndarray  # (6,) (v, ω) in W, J q̇
    reason: str = ""  # why the command holds still; "" when fine


def _torque_motor_problem(model: mujoco.MjModel, act: int) -> str:
    plain = (
        model.actuator_gaintype[act] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_NONE
        and model.actuator_dyntype[act] == mujoco.mjtDyn.mjDYN_NONE
        and model.actuator_trntype[act] == mujoco.mjtTrn.mjTRN_JOINT
        and model.actuator_gainprm[act, 0] == 1.0
        and model.actuator_gear[act, 0] == 1.0
    )
    return "" if plain else f"actuator {model.actuator(act).name!r} is not a direct torque motor"


def _ctrl_max(model: mujoco.MjModel, acts: np.ndarray) -> np.ndarray:
    limited = model.actuator_ctrllimited[acts].astype(bool)
    return np.where(limited, model.actuator_ctrlrange[acts, 1], np.inf)


class WholeBodyController:
    """Eq. (1)–(4) over MjModel/MjData: 6-D TCP impedance with W-weighted base/arm redundancy."""

    def __init__(
        self,
        model: mujoco.MjModel,
        arm: ArmUnit,
        base_joints: tuple[str, str, str] = ("base/x", "base/y", "base/yaw"),
        admittance: Admittance = Admittance(),
        phase: Phase = BASE_PRIORITY,
        # 1/s², null-space pull of the arm towards its posture: what leaves the base to carry the
        # motion under base priority (25 gives base shares 0.50 / 0.40, 60 gives 0.54 / 0.45).
        posture_gain: float = 60.0,
        q_posture: np.ndarray | None = None,  # the null space's pull; the arm's home if None
        # Share of each joint's datasheet speed the posture pull may ask: unsaturated, a pull
        # across 2.26 rad (the floor's ready pose to its posture) drove Panda joint 2 to 2.2×
        # its limit within 0.12 s.
        posture_speed_share: float = 0.5,
    ):
        names = tuple(base_joints) + tuple(arm.joints)
        if len(base_joints) != 3 or len(arm.joints) != 7:
            raise ValueError(f"base_joints, arm: need 3 base + 7 arm joints, got {names}")
        self.model, self.arm, self.admittance, self.phase = model, arm, admittance, phase
        self.dofs = np.array([model.joint(j).dofadr[0] for j in names])
        self.qadr = np.array([model.joint(j).qposadr[0] for j in arm.joints])
        self.base_act = np.array([model.actuator(j).id for j in base_joints])
        self.arm_act = np.array([model.actuator(a).id for a in arm.actuators])
        self.site = model.site(arm.tcp_site).id
        self.link1 = model.jnt_bodyid[model.joint(arm.joints[0]).id]
        self.q_posture = np.array(arm.home if q_posture is None else q_posture, dtype=float)
        self.posture_gain = posture_gain
        v_max = np.asarray(LIMITS[arm.robot].v_max, float) if arm.robot in LIMITS else np.inf
        self.posture_v_max = posture_speed_share * v_max
        self.M_adm = np.array(admittance.M_adm, dtype=float)
        self.D_adm = np.array(admittance.D_adm, dtype=float)
        self.v_base = np.zeros(3)  # the admittance's state, q̇_v
        self.tau_max, self.v_max = _ctrl_max(model, self.arm_act), _ctrl_max(model, self.base_act)
        problems = [_torque_motor_problem(model, a) for a in self.arm_act]
        self.not_torque = next((p for p in problems if p), "")  # apply() refuses such arms
        self._jacp, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self._M = np.zeros((model.nv, model.nv))

    @property
    def phase(self) -> Phase:
        return self._phase

    @phase.setter
    def phase(self, phase: Phase) -> None:
        if not isinstance(phase, Phase):
            raise ValueError(f"phase: expected a Phase, got {type(phase).__name__}")
        self._phase = phase  # read by every update: weights and gains change online

    @property
    def weights(self) -> np.ndarray:
        """diag(W): w_base on x, y, yaw, w_arm on the 7 arm joints."""
        return np.r_[np.full(3, self._phase.w_base), np.full(7, self._phase.w_arm)]

    def reset(self, data: mujoco.MjData) -> None:
        """Start the admittance from the base's measured velocity."""
        self.v_base = data.qvel[self.dofs[:3]].copy()

    def jacobian(self, data: mujoco.MjData) -> np.ndarray:
        """6 × 10 TCP Jacobian (linear rows first): base x, y, yaw columns, then the 7 joints."""
        mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, self.site)
        return np.vstack([self._jacp[:, self.dofs], self._jacr[:, self.dofs]])

    def mass_matrix(self, data: mujoco.MjData) -> np.ndarray:
        """M = blockdiag(M_adm, M_r): the controller's model of eq. (1)."""
        mujoco.mj_fullM(self.model, data, self._M)
        M = np.zeros((10, 10))
        M[:3, :3] = np.diag(self.M_adm)
        M[3:, 3:] = self._M[np.ix_(self.dofs[3:], self.dofs[3:])]
        return M

    def X_WG(self, data: mujoco.MjData) -> np.ndarray:
        X = np.eye(4)
        X[:3, :3] = data.site_xmat[self.site].reshape(3, 3)
        X[:3, 3] = data.site_xpos[self.site]
        return X

    def gravity(self, data: mujoco.MjData) -> np.ndarray:
        """g_r: the arm torques that hold the arm and hand against gravity alone."""
        mujoco.mj_jacSubtreeCom(self.model, data, self._jacp, self.link1)
        mass = self.model.body_subtreemass[self.link1]
        return -mass * self._jacp[:, self.dofs[3:]].T @ self.model.opt.gravity

    def hold(self, data: mujoco.MjData, reason: str) -> WholeBodyCommand:
        """Base stopped, arm gravity-compensated: what to send when the input is unusable."""
        self.v_base = np.zeros(3)
        tau = np.clip(self.gravity(data), -self.tau_max, self.tau_max)
        return WholeBodyCommand(np.zeros(3), tau, float("nan"), np.zeros(6), reason)

    def update(self, data, X_WG_target, V_target=None, dt: float | None = None) -> WholeBodyCommand:
        """One control step toward the TCP pose X_WG_target (4×4) moving with twist V_target (6,).

        F = K e + D (V_target − J q̇), D_i = 2ζ√(K_i / (Λ⁻¹)_ii); q̈* = J̄_W Λ⁻¹F + N q̈₀; Γ = M q̈*.
        Returns a holding command (base stopped, arm on gravity) with `reason` if the target is
        not finite; ee_error is then NaN.
        """
        X_t = _check_shape("X_WG_target", X_WG_target, (4, 4))
        V_t = np.zeros(6) if V_target is None else _check_shape("V_target", V_target, (6,))
        dt = self.model.opt.timestep if dt is None else float(dt)
        if not dt > 0:
            raise ValueError(f"dt: must be > 0 s, got {dt}")
        if not (np.all(np.isfinite(X_t)) and np.all(np.isfinite(V_t))):
            return self.hold(data, "X_WG_target or V_target is not finite")
        p = self._phase
        J, M = self.jacobian(data), self.mass_matrix(data)
        qd = data.qvel[self.dofs]
        twist = J @ qd
        X = self.X_WG(data)
        e = np.r_[X_t[:3, 3] - X[:3, 3], rotation_error(X_t[:3, :3], X[:3, :3])]
        MinvJt = np.linalg.solve(M, J.T)
        Lam_inv = J @ MinvJt
        K = np.r_[np.full(3, p.K_trans), np.full(3, p.K_rot)]
        lam = 1.0 / np.maximum(np.diag(Lam_inv), 1e-9)  # per-axis apparent inertia
        F = K * e + 2.0 * p.D_ratio * np.sqrt(K * lam) * (V_t - twist)
        J_bar = weighted_pinv(J, M, self.weights)
        qdd0 = np.zeros(10)  # posture: critically damped pull of the arm to q_posture,
        k = self.posture_gain  # its speed saturated as Khatib's velocity saturation does
        kd = 2.0 * np.sqrt(k)
        v_ref = np.clip(k / kd * (self.q_posture - data.qpos[self.qadr]),
                        -self.posture_v_max, self.posture_v_max)  # fmt: skip
        qdd0[3:] = kd * (v_ref - qd[3:])
        qdd = J_bar @ (Lam_inv @ F) + qdd0 - J_bar @ (J @ qdd0)  # J̄_W Λ⁻¹F + N q̈₀
        Gamma = M @ qdd
        # Admittance (1), semi-implicit: M (v⁺ − v)/dt + D v⁺ = Γ_v.
        v = (self.M_adm * self.v_base + dt * Gamma[:3]) / (self.M_adm + dt * self.D_adm)
        self.v_base = np.clip(v, -self.v_max, self.v_max)
        tau = np.clip(Gamma[3:] + data.qfrc_bias[self.dofs[3:]], -self.tau_max, self.tau_max)
        return WholeBodyCommand(self.v_base.copy(), tau, float(np.linalg.norm(e[:3])), twist)

    def apply(self, data: mujoco.MjData, cmd: WholeBodyCommand) -> None:
        if self.not_torque:
            raise ValueError(f"arm: {self.not_torque}; the whole-body controller sends torques")
        data.ctrl[self.base_act] = cmd.base_velocity
        data.ctrl[self.arm_act] = cmd.arm_torque


def _quintic(X0: np.ndarray, X1: np.ndarray, t: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Fifth-order blend from X0 to X1 over T (the paper's trajectory law): pose and twist at t."""
    tau = min(max(t / T, 0.0), 1.0)
    s, ds = tau**3 * (10 - 15 * tau + 6 * tau**2), 30 * tau**2 * (1 - tau) ** 2 / T
    dp, theta = X1[:3, 3] - X0[:3, 3], rotation_error(X1[:3, :3], X0[:3, :3])
    quat, R = np.array([1.0, 0.0, 0.0, 0.0]), np.empty(9)
    mujoco.mju_quatIntegrate(quat, theta, s)  # exp(s θ), θ in W
    mujoco.mju_quat2Mat(R, quat)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R.reshape(3, 3) @ X0[:3, :3], X0[:3, 3] + s * dp
    return X, np.r_[ds * dp, ds * theta]


@dataclass(frozen=True)
class Reach:
    """How a whole-body reach went: the base's and the arm's shares of the TCP's travel, and the
    TCP's position error from the target at the end."""

    base_share: float
    arm_share: float
    ee_error_m: float
    seconds: float


def reach(station, ctl: WholeBodyController, X_WG_target, seconds: float,
          tol_m: float | None = None, done=None, base_guard=None) -> Reach:  # fmt: skip
    """Move the TCP to X_WG_target under `ctl`'s phase: the set-point on a quintic over the first
    3/4 of `seconds` (the paper's trajectories), then held. With `tol_m` it ends once the
    set-point has arrived and the TCP is within tol_m of it; `done()` ends it at once.
    `base_guard(v)` may cut the base's commanded velocity (ẋ, ẏ, yaw rate), near a wall say. Each
    share integrates the speed the base columns (‖J_v q̇_v‖) or arm columns (‖J_r q̇_r‖) give
    the TCP. The station's joint servo stands aside meanwhile."""
    m, d = station.scene.model, station.scene.data
    X0, dt = ctl.X_WG(d), m.opt.timestep
    X1 = _check_shape("X_WG_target", X_WG_target, (4, 4))
    T = 0.75 * seconds
    drive = getattr(station, "drive", None)
    was_on = getattr(drive, "enabled", False)
    if drive is not None:
        drive.enabled = False
    base = arm = 0.0
    k = 0
    try:
        for k in range(round(seconds / dt)):
            J = ctl.jacobian(d)[:3]
            qd = d.qvel[ctl.dofs]
            base += float(np.linalg.norm(J[:, :3] @ qd[:3])) * dt
            arm += float(np.linalg.norm(J[:, 3:] @ qd[3:])) * dt
            cmd = ctl.update(d, *_quintic(X0, X1, k * dt, T))
            if base_guard is not None:
                ctl.v_base = np.asarray(base_guard(cmd.base_velocity), float)
                cmd = replace(cmd, base_velocity=ctl.v_base.copy())
            ctl.apply(d, cmd)
            station.step()
            if done is not None and done():
                break
            if tol_m is not None and k * dt >= T and cmd.ee_error <= tol_m:
                break
    finally:
        if drive is not None:
            drive.enabled = was_on
    total = max(base + arm, 1e-12)
    err = float(np.linalg.norm(ctl.X_WG(d)[:3, 3] - X1[:3, 3]))
    return Reach(base / total, arm / total, err, (k + 1) * dt)


def reach_shares(station, X_WG_target, phase: Phase, seconds: float) -> tuple[float, float]:
    """Reach X_WG_target in `station` and return (base share, arm share) of the TCP's travel."""
    ctl = WholeBodyController(station.scene.model, station.arm, phase=phase)
    ctl.reset(station.scene.data)
    r = reach(station, ctl, X_WG_target, seconds)
    return r.base_share, r.arm_share


def median_update_ms(station, n: int = 500) -> float:
    """Median wall time (ms) of one `update` in `station` (a floor station)."""
    ctl = WholeBodyController(station.scene.model, station.arm)
    X = ctl.X_WG(station.scene.data)
    X[:3, 3] += (0.05, 0.0, -0.05)  # a few cm off, so every term of the law is exercised
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        ctl.update(station.scene.data, X)
        times[i] = time.perf_counter() - t0
    return 1e3 * float(np.median(times))
