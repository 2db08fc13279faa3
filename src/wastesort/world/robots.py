"""Robots from MuJoCo Menagerie, composed with `mujoco.MjSpec.attach` into arm + gripper units.

No robot file lives in this repository: models resolve through the `mujoco-menagerie` package,
from `MENAGERIE_ROOT` when set (offline) or from its local cache. We never trigger a download at
run time; a missing model is a one-line `RobotModelMissing` saying how to get it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import mujoco_menagerie

from wastesort.errors import RobotModelMissing

UR5E = ("universal_robots_ur5e", "ur5e")
PANDA = ("franka_emika_panda", "panda")
IIWA14 = ("kuka_iiwa_14", "iiwa14")
ROBOTIQ_2F85 = ("robotiq_2f85", "2f85")


def load_spec(robot: tuple[str, str]) -> mujoco.MjSpec:
    """The Menagerie MJCF of `robot` = (registry name, entry point) as an editable spec."""
    name, entry = robot
    how = (
        f"set MENAGERIE_ROOT to a MuJoCo Menagerie checkout containing {name}/ "
        "or run `wastesort fetch-robots` (an install step of `make run`) once while online"
    )
    try:
        info = mujoco_menagerie.get(name)
        cache = mujoco_menagerie.Cache()
        if cache.root is None and not cache.is_cached(info):
            raise RobotModelMissing(f"robot model {name!r} not available offline: {how}")
        path = info.xml(entry, cache)
    except mujoco_menagerie.MenagerieError as e:
        root = os.environ.get("MENAGERIE_ROOT", "")
        raise RobotModelMissing(
            f"robot model {name!r} ({e}; MENAGERIE_ROOT={root!r}): {how}"
        ) from None
    if not path.is_file():
        raise RobotModelMissing(f"robot model file {path} missing: {how}")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else "parse error"
        raise RobotModelMissing(f"robot model file {path} does not load: {first}") from None


@dataclass(frozen=True)
class ArmUnit:
    """Names of the parts of an arm + gripper once attached under `prefix` in a world spec."""

    prefix: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    gripper_actuator: str
    tcp_site: str  # between the fingertips: the point a grasp pose refers to
    home: tuple[float, ...]
    robot: str  # key of the robot's datasheet limits: ur5e | iiwa14 | panda


def match_world_options(world: mujoco.MjSpec, child: mujoco.MjSpec) -> None:
    """Make `child` agree with `world` so that attach keeps the world's solver options silently.

    Attach keeps the parent's options; the Robotiq needs an elliptic cone and impratio 10 to hold
    items without slip, so stations set those on the world and every attached part inherits them.
    """
    child.option.cone = world.option.cone
    child.option.impratio = world.option.impratio
    child.option.integrator = world.option.integrator
    child.option.timestep = world.option.timestep


def use_torque_motors(
    arm: mujoco.MjSpec,
    joints: tuple[str, ...],
    actuators: tuple[str, ...],
    tau_max: tuple[float, ...],
) -> None:
    """Replace Menagerie's position servos on `joints` by direct torque motors (ctrl = τ in N·m,
    clipped at the datasheet's `tau_max`), so our controllers, not MuJoCo gains, move the arm."""
    for a in actuators:
        arm.delete(arm.actuator(a))
    for j, a, tau in zip(joints, actuators, tau_max):
        arm.add_actuator(
            name=a,
            target=j,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[1.0] + [0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_NONE,
            ctrlrange=[-tau, tau],
            ctrllimited=True,
        )


def _attach_arm(
    world: mujoco.MjSpec,
    frame: mujoco.MjsFrame,
    robot: tuple[str, str],
    base: str,
    prefix: str,
    joints: tuple[str, ...],
    actuators: tuple[str, ...],
    tau_max: tuple[float, ...] | None = None,
    name: str = "",
) -> ArmUnit:
    """Attach Menagerie `robot` at `frame`, with a Robotiq 2F-85 on its `attachment_site`;
    with `tau_max`, its joints are torque-driven."""
    arm = load_spec(robot)
    match_world_options(world, arm)
    if tau_max is not None:
        use_torque_motors(arm, joints, actuators, tau_max)
    gripper = load_spec(ROBOTIQ_2F85)
    match_world_options(world, gripper)
    arm.site("attachment_site").attach_body(gripper.body("base_mount"), "gripper/", "")
    home = tuple(list(arm.key("home").qpos)[: len(joints)])
    frame.attach_body(arm.body(base), prefix, "")
    return ArmUnit(
        prefix,
        tuple(prefix + j for j in joints),
        tuple(prefix + a for a in actuators),
        prefix + "gripper/fingers_actuator",
        prefix + "gripper/pinch",
        home,
        name,
    )


def attach_ur5e_robotiq(
    world: mujoco.MjSpec,
    frame: mujoco.MjsFrame,
    prefix: str = "ur5e/",
    tau_max: tuple[float, ...] | None = None,
) -> ArmUnit:
    """UR5e with a Robotiq 2F-85 on its flange, mounted at `frame`."""
    links = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
    joints = tuple(f"{n}_joint" for n in links)
    return _attach_arm(world, frame, UR5E, "base", prefix, joints, links, tau_max, "ur5e")


def attach_iiwa_robotiq(
    world: mujoco.MjSpec,
    frame: mujoco.MjsFrame,
    prefix: str = "iiwa/",
    tau_max: tuple[float, ...] | None = None,
) -> ArmUnit:
    """KUKA iiwa 14 with a Robotiq 2F-85 (Menagerie has no Schunk WSG 50, DrakeSort's gripper)."""
    joints = tuple(f"joint{i}" for i in range(1, 8))
    actuators = tuple(f"actuator{i}" for i in range(1, 8))
    return _attach_arm(world, frame, IIWA14, "base", prefix, joints, actuators, tau_max, "iiwa14")


PANDA_HAND_KP = 1000.0  # N/m on the finger tendon


def attach_panda(
    world: mujoco.MjSpec,
    frame: mujoco.MjsFrame,
    prefix: str = "panda/",
    tau_max: tuple[float, ...] | None = None,
) -> ArmUnit:
    """Franka Panda with its own hand; a TCP site is added between the fingertips."""
    arm = load_spec(PANDA)
    match_world_options(world, arm)
    names = tuple(f"joint{i}" for i in range(1, 8)), tuple(f"actuator{i}" for i in range(1, 8))
    if tau_max is not None:
        use_torque_motors(arm, *names, tau_max)
    # Menagerie's hand servo (100 N/m on the finger tendon) squeezes only kp × opening, about
    # 2.5 N across a 5 cm item, whatever it is told; the Franka Hand holds 70 N continuously. A
    # stiffer servo, the same positions for the same commands, lets the grip law reach its force.
    hand = arm.actuator("actuator8")
    k = PANDA_HAND_KP / -hand.biasprm[1]
    hand.gainprm[0] *= k
    hand.biasprm[1] *= k
    hand.biasprm[2] *= k
    # The Franka hand's fingertip centre sits 0.1034 m along the hand's z axis (Franka datasheet).
    arm.body("hand").add_site(name="tcp", pos=[0, 0, 0.1034], size=[0.005] * 3, group=4)
    home = tuple(list(arm.key("home").qpos)[:7])
    frame.attach_body(arm.body("link0"), prefix, "")
    joints = tuple(f"{prefix}joint{i}" for i in range(1, 8))
    acts = tuple(f"{prefix}actuator{i}" for i in range(1, 8))
    return ArmUnit(prefix, joints, acts, prefix + "actuator8", prefix + "tcp", home, "panda")
