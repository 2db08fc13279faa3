"""Joint limits of the arms we drive, from their datasheets, and the check every planner runs.

Units are SI throughout: q in rad, qd in rad/s, qdd in rad/s², jerk in rad/s³, torque in N·m.
Where a vendor publishes no number (UR and KUKA give no acceleration or jerk limit) the value is
our choice and says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from wastesort.errors import ConfigError


@dataclass(frozen=True)
class JointLimits:
    """Box limits per joint: q_min ≤ q ≤ q_max, |q̇| ≤ v_max, |q̈| ≤ a_max, |q⃛| ≤ j_max and
    |τ| ≤ tau_max, in rad, rad/s, rad/s², rad/s³, N·m.
    """

    robot: str
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    v_max: tuple[float, ...]
    a_max: tuple[float, ...]
    j_max: tuple[float, ...]
    tau_max: tuple[float, ...]

    def __post_init__(self):
        fields = ("q_min", "q_max", "v_max", "a_max", "j_max", "tau_max")
        for name in fields:
            if len(getattr(self, name)) != len(self.q_min):
                raise ConfigError(f"{self.robot}.{name}", f"expected {len(self.q_min)} values")
        for name in fields[2:]:
            if not all(x > 0 for x in getattr(self, name)):
                raise ConfigError(f"{self.robot}.{name}", "every value must be > 0")
        if not all(lo < hi for lo, hi in zip(self.q_min, self.q_max)):
            raise ConfigError(f"{self.robot}.q_min", "must be below q_max for every joint")

    @cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Checks run on every plan; converting the tuples once keeps a plan near ruckig's own time.
        return np.array(self.q_min), np.array(self.q_max), np.array(self.v_max)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.q_min)

    def scaled(self, speed_fraction: float) -> JointLimits:
        """Limits for running at `speed_fraction` f ∈ (0, 1] of full speed.

        Why v·f, a·f², j·f³: slowing a trajectory q(t) down in time, q̃(t) = q(f t), gives
        q̃' = f q', q̃'' = f² q'', q̃''' = f³ q'''. Scaling the limits the same way makes the
        time-optimal plan under the scaled limits exactly the full-speed plan, stretched by 1/f.
        """
        if speed_fraction == 1.0:
            return self
        reason = speed_fraction_reason(speed_fraction)
        if reason:
            raise ConfigError("speed_fraction", reason)
        f = float(speed_fraction)
        return replace(self.gentler(f), v_max=tuple(v * f for v in self.v_max))

    def gentler(self, fraction: float) -> JointLimits:
        """The same speed limits, with a·f² and j·f³: moves from any speed the arm may have,
        accelerating as a move at `fraction` f of full speed would."""
        f = float(fraction)
        if not 0.0 < f <= 1.0:
            raise ConfigError("fraction", f"{f} not in (0, 1]")
        return replace(self, a_max=tuple(a * f**2 for a in self.a_max),
                       j_max=tuple(j * f**3 for j in self.j_max))  # fmt: skip

    def check(self, q, qd=None, name: str = "q", qd_name: str = "qd") -> str | None:
        """A one-line reason if `q` (or `qd`) is malformed or outside the limits, else None.

        The reason names the joint, e.g. "q[3]=2.1 beyond limit [-3.07, -0.07]"; `name` and
        `qd_name` let callers say which argument was wrong (q_goal, q_points[2], ...).
        """
        reason = _check_vector(q, self.n, name)
        if reason is not None:
            return reason
        a = np.asarray(q, dtype=float)
        lo, hi, _ = self._arrays
        inside = bool(np.all((a >= lo) & (a <= hi)))
        if inside:  # the common case, vectorised; the loop below only names the culprit
            return None if qd is None else self.check_velocity(qd, qd_name)
        for i, (x, lo, hi) in enumerate(zip(np.ravel(q), self.q_min, self.q_max)):
            if not lo <= x <= hi:
                return f"{name}[{i}]={x:.4g} beyond limit [{lo:.4g}, {hi:.4g}]"
        return None if qd is None else self.check_velocity(qd, qd_name)

    def check_velocity(self, qd, name: str = "qd") -> str | None:
        """A one-line reason if `qd` is malformed or some |qd_i| > v_max_i, else None."""
        reason = _check_vector(qd, self.n, name)
        if reason is None and not np.all(np.abs(np.asarray(qd, dtype=float)) <= self._arrays[2]):
            for i, (x, v) in enumerate(zip(np.ravel(qd), self.v_max)):
                if abs(x) > v:
                    return f"{name}[{i}]={x:.4g} beyond velocity limit ±{v:.4g}"
        return reason


@dataclass(frozen=True)
class InertiaBudget:
    """A joint whose acceleration limit follows the pose (`motion/torque.py: PoseLimits`): per
    move, `torque_fraction` of its τ_max over the largest inertia it turns with `payload_kg` in
    the hand, at most `a_max_cap`. The rest of the torque is for the coupling and velocity terms
    and the servo's corrections."""

    joint: int
    torque_fraction: float
    a_max_cap: float
    payload_kg: float

    def __post_init__(self):
        if not 0.0 < self.torque_fraction <= 1.0:
            raise ConfigError("torque_fraction", f"{self.torque_fraction} not in (0, 1]")
        if not self.a_max_cap > 0.0:
            raise ConfigError("a_max_cap", f"{self.a_max_cap} must be > 0")


def speed_fraction_reason(speed_fraction) -> str | None:
    """Why `speed_fraction` is not a number in (0, 1], or None if it is."""
    try:
        f = float(speed_fraction)
    except (TypeError, ValueError):
        return f"speed_fraction={speed_fraction!r} is not a number"
    return None if 0.0 < f <= 1.0 else f"speed_fraction={f} not in (0, 1]"


def _check_vector(x, n: int, name: str) -> str | None:
    """Shape (n,) and every entry finite; NaN and inf are named as such."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return f"{name} is not a vector of numbers"
    if a.shape != (n,):
        return f"{name} has shape {a.shape}, expected ({n},)"
    if np.isfinite(a).all():
        return None
    for i, v in enumerate(a):
        if math.isnan(v):
            return f"{name} contains NaN at [{i}]"
        if math.isinf(v):
            return f"{name} contains inf at [{i}]"
    return None


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


TWO_PI = 2.0 * math.pi

# UR5e. Position: the controller allows ±360° on every joint; Menagerie's model limits the elbow
# to ±180° (it would hit the upper arm beyond), so we do too. Speed: UR5e datasheet, base and
# shoulder and elbow 180 °/s, wrists 180 °/s. Torque: UR5e datasheet, size-3 joints (base,
# shoulder, elbow) 150 N·m, size-1 joints (wrists) 28 N·m. Acceleration and jerk: UR publishes
# none; its joints are limited by torque, and what a torque gives depends on the pose and on the
# joint. Ours are set per joint by inverse dynamics (`motion/torque.py`, tests/test_torque.py):
# full-speed moves between pick poses over the conveyor, 0.5 kg in the hand. The shoulder holds
# the arm's weight and needs up to 0.8 of its 150 N·m at 25 rad/s² (0.88 in moves out over a
# bin), and the elbow's acceleration loads it too: both stay at 25. The base holds no weight,
# but its inertia grows with the reach: over the belt it needs 0.55 of its torque at 30 rad/s²,
# and in the moves of a place, the arm out over a bin 0.85 m away, it asked for 0.69 at 25
# rad/s², so 0.82 at 30 (at 40, 1.16 and clipped: docs/design/motion.md). The wrists turn little
# more than their motors' rotors (0.1 kg·m² of armature): at 80 rad/s² they need at most 0.36
# of their 28 N·m. Each jerk limit is the acceleration's × 20 /s (500 rad/s³ to 25 rad/s²).
UR5E_ACCELERATION = (30.0, 25.0, 25.0, 80.0, 80.0, 80.0)
UR5E = JointLimits(
    robot="ur5e",
    q_min=(-TWO_PI, -TWO_PI, -math.pi, -TWO_PI, -TWO_PI, -TWO_PI),
    q_max=(TWO_PI, TWO_PI, math.pi, TWO_PI, TWO_PI, TWO_PI),
    v_max=_deg(180, 180, 180, 180, 180, 180),
    a_max=UR5E_ACCELERATION,
    j_max=tuple(20.0 * a for a in UR5E_ACCELERATION),
    tau_max=(150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
)

# The UR5e's base turns 1.0–3.2 kg·m² with the arm over the belt and 4.2 at full reach over a
# bin, holding the heaviest item (a 0.49 kg glass bottle): its box limit above is what full reach
# allows, and a move that stays nearer may ask for more, up to 0.85 of the 150 N·m.
UR5E_BASE_BUDGET = InertiaBudget(joint=0, torque_fraction=0.85, a_max_cap=60.0, payload_kg=0.5)

# Franka Emika Panda: Franka Control Interface documentation, "Robot and interface
# specifications" (joint space limits for q, q̇, q̈, q⃛ and τ).
PANDA = JointLimits(
    robot="panda",
    q_min=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
    q_max=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    v_max=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
    a_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
    j_max=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),
    tau_max=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
)

# KUKA LBR iiwa 14 R820 datasheet: axis ranges, speeds and maximum torques. KUKA publishes no
# acceleration or jerk limits: 5 rad/s² and 50 rad/s³ on every joint are our conservative choice.
IIWA14 = JointLimits(
    robot="iiwa14",
    q_min=_deg(-170, -120, -170, -120, -170, -120, -175),
    q_max=_deg(170, 120, 170, 120, 170, 120, 175),
    v_max=_deg(85, 85, 100, 75, 130, 135, 135),
    a_max=(5.0,) * 7,
    j_max=(50.0,) * 7,
    tau_max=(320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0),
)

LIMITS = {"ur5e": UR5E, "panda": PANDA, "iiwa14": IIWA14}
INERTIA_BUDGETS = {"ur5e": UR5E_BASE_BUDGET}
