"""Inverse kinematics with mink on an arm-only model of the station's arm.

Differential IK: each iteration solves the QP  min ‖J Δq + α e‖² + posture + damping  subject to
joint-position limits (mink's ConfigurationLimit) and per-step velocity limits, and integrates
Δq. The model holds only the arm and its gripper, mounted where the station mounts it, so the QP
has the arm's few dofs rather than every free item's six.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from wastesort.motion.limits import LIMITS, JointLimits
from wastesort.world.robots import ArmUnit
from wastesort.world.scene import new_world_spec


@dataclass(frozen=True)
class IKResult:
    ok: bool
    q: np.ndarray  # arm joint angles; the seed when not ok
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    reason: str  # "" when ok


def arm_model(
    attach: Callable[..., ArmUnit],
    pos=(0.0, 0.0, 0.0),
    quat=(1.0, 0.0, 0.0, 0.0),
    carried: Callable[[mujoco.MjsBody], object] | None = None,
) -> tuple[mujoco.MjModel, ArmUnit]:
    """The arm alone (same Menagerie model, same mount pose in W) for kinematics, with the fixed
    parts `carried` adds to the world body (the robot's own bins), which the arm must not touch."""
    spec = new_world_spec("arm_kinematics")
    unit = attach(spec, spec.worldbody.add_frame(pos=list(pos), quat=list(quat)))
    # The gripper's parts among themselves are no touch of the arm's: the kinematic model
    # leaves the gripper where qpos0 has it, the Panda's fingers shut on each other, where their
    # contact comes and goes with rounding (present at one mount, absent 0.16 m along).
    wrist = spec.joint(unit.joints[-1]).parent
    gripper = [b.name for b in wrist.find_all(mujoco.mjtObj.mjOBJ_BODY)]
    for k, b1 in enumerate(gripper):
        for b2 in gripper[k + 1 :]:
            spec.add_exclude(bodyname1=b1, bodyname2=b2)
    if carried is not None:
        carried(spec.worldbody)
    # What the gripper holds, as a box in the TCP's frame that `ArmIK.hold` sizes and switches
    # on. MuJoCo bounds each body's collidable geoms once, at compile time, for its first
    # collision pass: the box is compiled at its largest and collidable, in a bit of its own that
    # no other geom's affinity takes (off) until `hold` gives it the others' bit.
    tcp = spec.site(unit.tcp_site)
    pos = in_site_body(tcp.pos, tcp.quat, [0.0, 0.0, HELD_MOST_M[2]])
    tcp.parent.add_geom(name=HELD_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=HELD_MOST_M,
                        pos=pos, quat=tcp.quat, contype=HELD_OFF_BIT, conaffinity=0,
                        mass=0.0)  # fmt: skip
    return spec.compile(), unit


def in_site_body(site_pos, site_quat, p_S) -> np.ndarray:
    """Point p_S, given in a site's frame, in the frame of the body the site is on."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(site_quat, float))
    return np.asarray(site_pos, float) + R.reshape(3, 3) @ np.asarray(p_S, float)


HELD_GEOM = "held_item"
HELD_OFF_BIT = 2  # every other geom has MuJoCo's default contype and conaffinity, 1
# The largest held box checked: half-extents in T, the box reaching from the TCP to twice the
# last along the approach (a 0.3 m bottle held by its cap hangs 0.29 m below the TCP).
HELD_MOST_M = (0.15, 0.15, 0.2)


@dataclass(frozen=True)
class HeldBox:
    """What the gripper holds, as a box in the TCP's frame T: its centre and half-extents."""

    centre_T: np.ndarray
    half_T: np.ndarray

    @classmethod
    def around(cls, p_T: np.ndarray, margin_m: float = 0.0) -> HeldBox:
        """The box round points in T, symmetric about T's z axis (a grasp and its flip about
        the approach hold the same box), widened by `margin_m`."""
        p_T = np.asarray(p_T, float).reshape(-1, 3)
        lo, hi = p_T.min(0), p_T.max(0)
        half_xy = np.maximum(np.abs(lo[:2]), np.abs(hi[:2]))
        centre = np.array([0.0, 0.0, (lo[2] + hi[2]) / 2])
        half = np.r_[half_xy, (hi[2] - lo[2]) / 2] + margin_m
        return cls(centre, half)


def se3_error(X_target: np.ndarray, X: np.ndarray) -> tuple[float, float]:
    """Position error (m) and rotation angle error (rad) between two 4×4 poses."""
    dp = float(np.linalg.norm(X_target[:3, 3] - X[:3, 3]))
    R = X_target[:3, :3] @ X[:3, :3].T
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return dp, angle


class ArmIK:
    """IK for one arm: `solve(X_WG)` gives joint angles putting the TCP site at pose X_WG."""

    def __init__(self, model: mujoco.MjModel, unit: ArmUnit, limits: JointLimits | None = None):
        self.model = model
        self.unit = unit
        self.limits = limits or LIMITS[unit.robot]
        self.qadr = np.array([model.joint(j).qposadr[0] for j in unit.joints])
        self.joint_ids = np.array([model.joint(j).id for j in unit.joints])
        self.configuration = mink.Configuration(model)
        self.task = mink.FrameTask(
            unit.tcp_site, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-4
        )
        self.posture = mink.PostureTask(model, cost=1e-3)
        self.ik_limits = [mink.ConfigurationLimit(model)]

    def _pose(self, q: np.ndarray) -> None:
        """The arm-only model's kinematics at arm joint angles q."""
        qfull = self.model.qpos0.copy()
        qfull[self.qadr] = q
        self.configuration.update(qfull)

    def hold(self, box: HeldBox | None) -> None:
        """Check the arm's moves with `box` held in the gripper (None: nothing held): a held can
        hanging below the fingers struck a bin on the robot's back that the hand cleared, and was
        knocked out (seed 9307)."""
        m, g = self.model, self.model.geom(HELD_GEOM).id
        if box is None:
            m.geom_contype[g], m.geom_conaffinity[g] = HELD_OFF_BIT, 0
            return
        # Within the compiled box, which bounds what the collision pass looks at.
        most = np.asarray(HELD_MOST_M)
        lo = np.maximum(box.centre_T - box.half_T, [-most[0], -most[1], 0.0])
        hi = np.minimum(box.centre_T + box.half_T, [most[0], most[1], 2 * most[2]])
        centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-4)
        site = m.site(self.unit.tcp_site)
        m.geom_pos[g] = in_site_body(site.pos, site.quat, centre)
        m.geom_size[g] = half
        m.geom_rbound[g] = float(np.linalg.norm(half))
        m.geom_aabb[g] = np.r_[0.0, 0.0, 0.0, half]
        m.geom_contype[g] = m.geom_conaffinity[g] = 1

    def touches_itself(self, q: np.ndarray) -> bool:
        """Whether the arm at joint angles q touches its own links, its gripper or the fixed
        parts it carries: MuJoCo's collision pass on the arm-only model, where every contact is
        one of the arm's own."""
        self._pose(q)
        mujoco.mj_collision(self.model, self.configuration.data)
        return self.configuration.data.ncon > 0

    def first_self_touch(self, trajectory, dt: float = 0.02) -> float | None:
        """The first time on a `dt` grid at which `trajectory` has the arm touching itself."""
        t, Q, _, _ = trajectory.sample(dt)
        return next((float(ti) for ti, q in zip(t, Q) if self.touches_itself(q)), None)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """X_WG of the TCP for arm joint angles q."""
        self._pose(q)
        return self.configuration.get_transform_frame_to_world(
            self.unit.tcp_site, "site"
        ).as_matrix()

    def joint_anchors_W(self, q: np.ndarray) -> np.ndarray:
        """(n, 3) where each arm joint's axis is anchored in W for joint angles q."""
        self._pose(q)
        return self.configuration.data.xanchor[self.joint_ids].copy()

    def solve(
        self,
        X_WG: np.ndarray,
        q_seed: np.ndarray,
        tol_m: float = 1e-3,
        tol_rad: float = 1e-2,
        max_iters: int = 60,
    ) -> IKResult:
        q_seed = np.asarray(q_seed, float)
        X_WG = np.asarray(X_WG, float)
        if X_WG.shape != (4, 4) or not np.isfinite(X_WG).all():
            return IKResult(False, q_seed, np.inf, np.inf, 0, "target pose is not a finite 4×4")
        if q_seed.shape != (len(self.qadr),) or not np.isfinite(q_seed).all():
            return IKResult(False, q_seed, np.inf, np.inf, 0, "seed has the wrong size or NaN")
        qfull = self.model.qpos0.copy()
        qfull[self.qadr] = np.clip(q_seed, self.limits.q_min, self.limits.q_max)
        self.configuration.update(qfull)
        self.posture.set_target(qfull)
        self.task.set_target(mink.SE3.from_matrix(X_WG))
        dp = da = np.inf
        for i in range(1, max_iters + 1):
            # dt = 1 makes each iteration a damped Gauss–Newton step on the task error.
            v = mink.solve_ik(
                self.configuration,
                [self.task, self.posture],
                1.0,
                "daqp",
                1e-3,
                limits=self.ik_limits,
            )
            self.configuration.integrate_inplace(v, 1.0)
            X = self.configuration.get_transform_frame_to_world(self.unit.tcp_site, "site")
            dp, da = se3_error(X_WG, X.as_matrix())
            if dp < tol_m and da < tol_rad:
                q = self.configuration.q[self.qadr].copy()
                reason = self.limits.check(q)
                if reason:
                    break
                return IKResult(True, q, dp, da, i, "")
        return IKResult(
            False,
            q_seed,
            dp,
            da,
            max_iters,
            f"no solution within {tol_m * 1e3:.0f} mm / {np.degrees(tol_rad):.1f}° "
            f"(best {dp * 1e3:.1f} mm, {np.degrees(da):.1f}°): pose unreachable",
        )

    def reachable(self, X_WG: np.ndarray, seeds: list[np.ndarray]) -> IKResult:
        """The first IK success from `seeds`, or the last failure."""
        result = None
        for seed in seeds:
            result = self.solve(X_WG, seed)
            if result.ok:
                return result
        return result
