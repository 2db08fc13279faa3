"""The stage every station stands on: a textured room with lights, floor bins, jittered cameras,
and the arm put at its home pose. Domain randomisation of looks and camera mounts happens here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from wastesort.motion.control import ArmState, JointServo
from wastesort.motion.gripper import Gripper
from wastesort.motion.ik import ArmIK, arm_model
from wastesort.motion.limits import INERTIA_BUDGETS, LIMITS, JointLimits
from wastesort.motion.torque import PoseLimits
from wastesort.world.layouts import BinPlacement, CameraSettings
from wastesort.world.parts import BinSite, add_bin, add_camera, add_floor, add_lights
from wastesort.world.robots import ArmUnit
from wastesort.world.scene import Scene
from wastesort.world.taxonomy import parse_bin
from wastesort.world.textures import FLOOR_STYLES, add_texture_material, floor_image


def add_room(
    spec: mujoco.MjSpec,
    size: float,
    randomize: bool,
    rng: np.random.Generator,
    style: str = "random",
) -> str:
    """Floor and lights; returns the floor style used. Without `randomize` the looks are fixed."""
    look = rng if randomize else np.random.default_rng(0)
    if style == "random":
        style = FLOOR_STYLES[look.integers(len(FLOOR_STYLES))] if randomize else "tiles"
    add_texture_material(spec, "floor", floor_image(style, look), (0.5, 0.5))
    add_floor(spec, size, "floor")
    add_lights(spec, rng if randomize else None)
    sky = (
        (0.55, 0.7, 0.9)
        if not randomize
        else tuple(look.uniform(0.45, 0.8) * np.array([0.8, 0.9, 1]))
    )
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=list(sky),
        rgb2=[0.95, 0.95, 0.95],
        width=256,
        height=256,
    )
    return style


def add_floor_bin(spec: mujoco.MjSpec, name: str, b: BinPlacement, p_face_W=(0.0, 0.0)) -> BinSite:
    """A bin standing on the floor, turned to face p_face_W (the arm) unless its yaw is given."""
    return add_bin(spec.worldbody, name, parse_bin(b.bin), (b.x, b.y, 0.0), b.size, b.yaw(p_face_W))


def add_station_camera(
    parent: mujoco.MjsBody,
    name: str,
    p_eye,
    p_target,
    settings: CameraSettings,
    rng: np.random.Generator | None,
) -> str:
    """A camera at p_eye looking at p_target; with `rng`, both move by the configured jitter.

    Moving the target by d·tan(jitter) turns the view by about `jitter_deg`, d being the viewing
    distance, which keeps one knob per quantity a user can measure on a real mount.
    """
    p_eye = np.asarray(p_eye, float)
    p_target = np.asarray(p_target, float)
    if rng is not None:
        dist = np.linalg.norm(p_target - p_eye)
        turn = dist * np.tan(np.radians(settings.jitter_deg)) / np.sqrt(3)
        p_eye = p_eye + rng.normal(0.0, settings.jitter_m / np.sqrt(3), 3)
        p_target = p_target + rng.normal(0.0, turn, 3)
    add_camera(parent, name, p_eye, p_target, settings.fovy_deg)
    return name


def parking_pose(i: int, room: float) -> tuple[np.ndarray, np.ndarray]:
    """A grid in the air beyond the room, where no camera looks, 0.4 m apart so no two touch:
    where a station keeps the items of its pool, gravity compensated, out of contact."""
    row, col = divmod(i, 20)
    p = np.array([room + 5.0 + 0.4 * col, 0.4 * row, 1.0])
    return p, np.array([1.0, 0, 0, 0])


def park(scene: Scene, pool: list[int], item: int, room: float) -> None:
    """Return an item to a station's pool (`pool`, next first): floating out of view, gravity
    compensated, so a parked item has no contacts and costs the solver nothing. An item already
    in the pool stays there once: the conveyor's catch-bin drain and the books may both return
    an item dropped into the bin, and twice in the pool it would be fed twice, one item in two
    lots at once."""
    if item in pool:
        return
    scene.set_item_pose(item, parking_pose(item, room)[0])
    scene.model.body_gravcomp[scene.item_body[item]] = 1.0
    pool.append(item)


def home_arm(scene: Scene, arm: ArmUnit, q_ready: tuple[float, ...] | None = None) -> None:
    """Joints at `q_ready`, or at the Menagerie home keyframe; torques come from the drive."""
    d = scene.data
    q_ready = arm.home if q_ready is None else q_ready
    for j, q in zip(arm.joints, q_ready):
        d.joint(j).qpos[0] = q
    mujoco.mj_forward(scene.model, d)


@dataclass
class ArmDrive:
    """What drives a station's arm every step: a joint servo (computed torque) holding or tracking
    a trajectory, the gripper, and IK on an arm-only copy of the same model."""

    unit: ArmUnit
    state: ArmState
    servo: JointServo
    gripper: Gripper
    ik: ArmIK
    pose_limits: PoseLimits | None = None  # where a joint's acceleration follows the pose
    enabled: bool = True  # off while another controller (the whole-body one) writes the torques
    # Where the arm is mounted, as built (a mobile base moves it: there, the base's state says).
    p_W_base: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def limits_for(self, q_start, q_goal) -> JointLimits:
        """The limits to plan a move from q_start to q_goal under."""
        if self.pose_limits is None:
            return self.servo.limits
        return self.pose_limits.for_move(q_start, q_goal)

    def step(self, data: mujoco.MjData) -> None:
        if self.enabled:
            self.servo.apply(data)
        self.gripper.update(data)


def drive_arm(
    scene: Scene,
    unit: ArmUnit,
    q_ready: tuple[float, ...],
    attach,
    mount_pos,
    mount_quat=(1, 0, 0, 0),
    carried=None,
) -> ArmDrive:
    """Put the arm at `q_ready` with its gripper open, and a servo holding it there. `carried`
    adds, to a body in the arm's mounting frame, the fixed parts the arm moves among (the bins
    on a mobile base's back), so that its plans are checked against them."""
    home_arm(scene, unit, q_ready)
    limits = LIMITS[unit.robot]
    state = ArmState(scene.model, unit)
    gripper = Gripper(scene.model, unit)
    gripper.open(scene.data)
    ik_model, ik_unit = arm_model(attach, mount_pos, mount_quat, carried)
    servo = JointServo(state, limits, np.asarray(q_ready, float))
    budget = INERTIA_BUDGETS.get(unit.robot)
    pose_limits = None
    if budget is not None:  # the arm-only model: the station's free items are not the arm's
        pose_limits = PoseLimits(ik_model, ArmState(ik_model, ik_unit), limits, budget)
    ik = ArmIK(ik_model, ik_unit, limits)
    return ArmDrive(unit, state, servo, gripper, ik, pose_limits,
                    p_W_base=np.asarray(mount_pos, float))  # fmt: skip


def start_state(drive, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈) a new plan for the arm starts from: the servo's running plan at this instant
    (the arm braking after a throw, say), or the measured joints at rest once it holds still,
    held inside their position limits: the whole-body controller can press a joint onto its
    stop and MuJoCo's soft limit lets it a hair past (q[1] 1.763 against 1.7628, seed 9300),
    which the planner refuses as a start, leaving the arm out where the head camera sees it."""
    planned = drive.servo.planned(data.time)
    if planned is not None:
        return planned
    lim = drive.servo.limits
    q = np.clip(drive.state.q(data), lim.q_min, lim.q_max)
    return q, np.zeros_like(q), np.zeros_like(q)


def run_for(station, seconds: float) -> None:
    """Step `station` for `seconds` of simulated time."""
    run_until(station, lambda: False, seconds)


def run_until(station, done, most_s: float) -> float:
    """Step `station` until `done()` holds or `most_s` has passed; returns the time stepped."""
    dt = station.scene.model.opt.timestep
    for k in range(round(most_s / dt)):
        if done():
            return k * dt
        station.step()
    return round(most_s / dt) * dt


def settle(station, speed_m_s: float = 0.005, most_s: float = 4.0, check_s: float = 0.1) -> float:
    """Step until every item moves slower than `speed_m_s` (a lying can may roll for seconds
    after it lands), or `most_s` has passed; returns the simulated time spent."""
    sc = station.scene
    t0 = sc.data.time
    while sc.data.time - t0 < most_s:
        run_for(station, check_s)
        if all(sc.item_speed(i) < speed_m_s for i in range(len(sc.items))):
            break
    return sc.data.time - t0
